"""``errp-irl demo``: the closed loop on the built-in synthetic subject, no hardware, no files."""

from __future__ import annotations

import argparse

HELP = (
    "Closed-loop demo on the synthetic subject: scripted calibration block, decoder "
    "calibration, then online IRL on trajectory 1 (GUI, or --headless)."
)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--headless", action="store_true", help="no window (CI, servers)")
    parser.add_argument(
        "--fast",
        action="store_true",
        help="run the whole loop on a timeline 4x faster than real time (same waveforms)",
    )
    parser.add_argument("--speed", type=float, default=None, help="explicit timeline speed")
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
    parser.add_argument(
        "--calibration-moves", type=int, default=None, help="moves of the calibration block (80)"
    )
    parser.add_argument("--channels", type=int, default=32, help="synthetic cap size (16-64)")
    parser.add_argument(
        "--snr",
        type=float,
        default=2.0,
        help="synthetic ErrP strength (default 2: an easy subject; 1 = the synth's typical one)",
    )
    parser.add_argument("--prefix", default=None, help="stream name prefix (default errp-irl-demo)")
    parser.add_argument(
        "--screenshot",
        default=None,
        help="save the console as PNG at the end (the participant's window: NAME-participant.png)",
    )
    from app.commands.session import add_participant_arguments

    add_participant_arguments(parser)


def check_display() -> None:
    """Refuse to open a window where there is no display (instead of Qt aborting)."""
    import os
    import sys

    from app.errors import UserError

    if os.environ.get("QT_QPA_PLATFORM"):
        return
    if sys.platform.startswith("linux") and not (
        os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")
    ):
        raise UserError(
            "no display for the session window: add --headless, or set QT_QPA_PLATFORM=offscreen"
        )


def run(args: argparse.Namespace) -> int | dict:
    # Progress lines (IRL iterations, stream loss, calibration) are set up by app.cli (-v/-q).
    import time
    from pathlib import Path

    from app.config import load_config, override
    from app.errors import UserError
    from app.session.demo import FAST_SPEED, run_demo
    from app.session.folder import SessionFolder, expand
    from app.session.summary import headline

    config = load_config(args.config)
    if args.config is None:
        # A short block and short pauses between rollouts keep --fast under two minutes.
        config = override(
            config,
            task_calibration_moves=80,
            pacing_iteration_pause=0.75,
            streams_prefix="errp-irl-demo",
        )
    config = override(
        config,
        seed=args.seed,
        task_trajectory=args.trajectory,
        task_calibration_moves=args.calibration_moves,
        streams_prefix=args.prefix,
        display_screen=args.participant_screen,
        display_participant=args.participant,
    )
    speed = args.speed if args.speed is not None else (FAST_SPEED if args.fast else 1.0)
    if not speed > 0:
        raise UserError(f"--speed must be > 0, got {speed}")
    from app.streams.clock import StreamClock

    StreamClock(speed)  # refuses a speed out of range before anything starts
    if not 16 <= args.channels <= 64:
        raise UserError(f"--channels must be between 16 and 64, got {args.channels}")
    if not args.headless:
        check_display()
    t0 = time.perf_counter()
    out = expand(args.out)
    SessionFolder(out, overwrite=args.overwrite)  # refused before anything starts
    view = None
    if not args.headless:
        from app.commands.session import open_participant_window
        from app.gui.qt_loop import DemoWindow

        view = DemoWindow(
            Path(args.screenshot) if args.screenshot else None, open_participant_window(config)
        )
    summary = run_demo(
        config,
        out=out,
        speed=speed,
        view=view,
        n_channels=args.channels,
        snr=args.snr,
        overwrite=args.overwrite,
    )
    cal = summary["calibration"]
    print(
        f"calibration: {cal['moves']} moves ({cal['truth_errors']} errors), "
        f"CV AUC {cal['cv_auc']:.3f} ({cal['classifier']})"
    )
    print(headline(summary))
    print(f"demo folder: {out} (summary.json); {time.perf_counter() - t0:.0f} s wall")
    return summary
