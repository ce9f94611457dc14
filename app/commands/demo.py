"""``errp-irl demo``: the closed loop on the built-in synthetic subject (no hardware, no files)
or on the recorded subject (``--subject-recordings``)."""

from __future__ import annotations

import argparse

from app.commands import shared

HELP = (
    "closed-loop demo on the synthetic subject: scripted calibration block, decoder "
    "calibration, then online IRL on trajectory 1 (GUI, or --headless)"
)


#: Stream name prefix of a demo run without ``--config``.
DEMO_PREFIX = "errp-irl-demo"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--headless", action="store_true", help="no window (CI, servers)")
    parser.add_argument(
        "--fast",
        action="store_true",
        help="run the whole loop on a timeline 4x faster than real time (same waveforms)",
    )
    parser.add_argument(
        "--speed", type=shared.speed, default=None, help="explicit timeline speed"
    )
    parser.add_argument(
        "--out",
        default="runs/demo-{time}",
        help="demo folder ({time}: the start time; default runs/demo-{time}); never overwritten",
    )
    parser.add_argument(
        "--overwrite", action="store_true", help="replace a --out folder that holds files"
    )
    parser.add_argument("--config", default=None, help="TOML config (docs/session.example.toml)")
    parser.add_argument("--seed", type=int, default=None, help="seed of subject, script, agent")
    parser.add_argument("--trajectory", type=int, default=None, help="trajectory to learn (1)")
    shared.add_synthetic_arguments(parser, several_snrs=False)
    shared.add_recorded_subject_arguments(parser)
    parser.add_argument(
        "--prefix", default=None, help=f"stream name prefix (default {DEMO_PREFIX})"
    )
    parser.add_argument(
        "--screenshot",
        default=None,
        help="save the console as PNG at the end (the participant's window: NAME-participant.png)",
    )
    shared.add_participant_arguments(parser)


def run(args: argparse.Namespace) -> int | dict:
    # Progress lines (IRL iterations, stream loss, calibration) are set up by app.cli (-v/-q).
    import time
    from pathlib import Path

    from app.config import SYNTHETIC, load_config, override, synthetic_defaults
    from app.errors import UserError
    from app.session.folder import SessionFolder, expand

    config = load_config(args.config)
    if args.config is None:
        config = override(synthetic_defaults(config), streams_prefix=DEMO_PREFIX)
    config = override(
        config,
        seed=args.seed,
        task_trajectory=args.trajectory,
        task_calibration_moves=args.calibration_moves,
        streams_prefix=args.prefix,
        display_screen=args.participant_screen,
        display_participant=args.participant,
    )
    channels = SYNTHETIC.channels if args.channels is None else args.channels
    if not 16 <= channels <= 64:
        raise UserError(f"--channels must be between 16 and 64, got {channels}")
    if args.subject_recordings and (args.snr is not None or args.channels is not None):
        raise UserError(
            "--snr and --channels are the synthetic subject's: the recordings set "
            "the recorded subject's EEG (drop them, or drop --subject-recordings)"
        )
    person = shared.recorded_subject(
        args,
        config.seed,
        trajectory=config.task.trajectory,
        trajectories_file=config.task.trajectories_file,
    )
    if not args.headless:
        shared.check_display()
    t0 = time.perf_counter()
    out = expand(args.out)
    SessionFolder(out, overwrite=args.overwrite)  # refused before anything starts
    # The session and the decoder (MNE, scikit-learn) load only once every flag passed.
    from app.session.demo import FAST_SPEED, run_demo
    from app.session.summary import headline

    speed = args.speed  # checked as it was read (shared.speed)
    if speed is None:
        speed = FAST_SPEED if args.fast else config.pacing.speed
    view = None
    if not args.headless:
        from app.gui.qt_loop import DemoWindow

        view = DemoWindow(
            Path(args.screenshot) if args.screenshot else None,
            shared.open_participant_window(config),
        )
    summary = run_demo(
        config,
        out=out,
        speed=speed,
        view=view,
        n_channels=channels,
        snr=SYNTHETIC.snr if args.snr is None else args.snr,
        overwrite=args.overwrite,
        person=person,
    )
    summary = summary.to_dict()
    cal = summary["calibration"]
    if cal["moves"]:
        print(
            f"calibration: {cal['moves']} moves ({cal['truth_errors']} errors), "
            f"CV AUC {cal['cv_auc']:.3f} ({cal['classifier']})"
        )
    else:
        adopted = [r for r in summary["decoder_refits"] if r["adopted"]]
        first = f"first fit after {adopted[0]['moves']} moves" if adopted else "never fitted"
        print(f"no calibration block: the decoder learnt in the session ({first})")
    print(headline(summary))
    print(f"demo folder: {out} (summary.json); {time.perf_counter() - t0:.0f} s wall")
    return summary
