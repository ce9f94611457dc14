"""``errp-irl session``: a live session with a real (or separately started) EEG source."""

from __future__ import annotations

import argparse

from app.commands import shared

HELP = (
    "run a closed-loop session on a live EEG stream: --mode calibration (scripted block, "
    "optionally --calibrate), online (IRL from decoded ErrPs) or replay (offline comparison)"
)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--config", default=None, help="TOML config (docs/session.example.toml)")
    parser.add_argument(
        "--mode", choices=("calibration", "online", "replay"), default=None, help="what to run"
    )
    parser.add_argument(
        "--out",
        default=None,
        help="session folder (config: out, default runs/session-{time}); never overwritten",
    )
    parser.add_argument(
        "--overwrite", action="store_true", help="replace a --out folder that holds files"
    )
    parser.add_argument("--model", default=None, help="decoder model file (.skops)")
    parser.add_argument("--eeg-stream", default=None, help="name of the EEG LSL stream")
    shared.add_eeg_type_argument(parser, default=None, help_default="config: streams.eeg_type, EEG")
    parser.add_argument(
        "--truth-stream", default=None, help="ground-truth marker stream (synthetic subject)"
    )
    parser.add_argument("--prefix", default=None, help="prefix of the session's stream names")
    parser.add_argument("--trajectory", type=int, default=None, help="demonstrated trajectory")
    parser.add_argument(
        "--moves",
        type=int,
        default=None,
        help="calibration: number of moves; online without --model: 0 starts the decoder "
        "untrained (it learns in the session)",
    )
    parser.add_argument(
        "--calibration-errors",
        type=int,
        default=None,
        help="calibration: number of scripted wrong moves (default 25, at most half the moves)",
    )
    parser.add_argument("--interval", type=float, default=None, help="seconds between moves")
    parser.add_argument(
        "--speed", type=shared.speed, default=None, help="timeline speed (synth only)"
    )
    parser.add_argument(
        "--clock-origin",
        type=float,
        default=None,
        help="LSL time the accelerated timeline starts at (the synth's --clock-origin)",
    )
    parser.add_argument("--max-iterations", type=int, default=None, help="online: IRL limit")
    parser.add_argument("--seed", type=int, default=None, help="seed of the script / agent")
    parser.add_argument("--headless", action="store_true", help="no window")
    parser.add_argument(
        "--calibrate",
        action="store_true",
        help="calibration: train a decoder on the block right after it (OUT/model.skops)",
    )
    parser.add_argument("--recording", default=None, help="replay: the session's recording.xdf")
    shared.add_participant_arguments(parser)
    parser.add_argument(
        "--ignore-check",
        action="store_const",
        const=True,
        default=None,
        help="calibrate even when the montage check at the start fails",
    )


def run(args: argparse.Namespace) -> int | dict:
    # Progress lines (IRL iterations, stream loss, calibration) are set up by app.cli (-v/-q).

    import numpy as np

    from app.config import load_config, override
    from app.errors import UserError
    from app.session.folder import SessionFolder, expand
    from app.streams.clock import StreamClock

    config = load_config(args.config)
    config = (
        override(
            config,
            mode=args.mode,
            out=args.out,
            seed=args.seed,
            decoder_model=args.model,
            streams_eeg=args.eeg_stream,
            streams_eeg_type=args.eeg_type,
            streams_truth=args.truth_stream,
            streams_prefix=args.prefix,
            task_trajectory=args.trajectory,
            task_calibration_moves=args.moves,
            task_calibration_errors=args.calibration_errors,
            pacing_move_interval=args.interval,
            pacing_speed=args.speed,
            pacing_clock_origin=args.clock_origin,
            irl_max_iterations=args.max_iterations,
            display_screen=args.participant_screen,
            display_participant=args.participant,
            check_ignore=args.ignore_check,
        )
        if args.mode != "replay"
        else override(config, out=args.out, decoder_model=args.model)
    )
    if config.mode == "calibration" and config.task.calibration_moves == 0:
        raise UserError(
            "a calibration session of --moves 0 records nothing: give the block's moves, or "
            "run --mode online --moves 0 (the decoder learns in the session)"
        )
    out = expand(config.out)
    if args.mode != "replay":
        SessionFolder(out, overwrite=args.overwrite)  # refused before anything starts

    if args.mode == "replay":
        from app.session.replay import replay_session

        if not args.recording:
            raise UserError("replay needs --recording FILE.xdf (a session's recording.xdf)")
        if not config.decoder.model:
            raise UserError("replay needs --model FILE.skops (the model the session ran with)")
        report = replay_session(
            args.recording,
            config.decoder.model,
            eeg_stream=args.eeg_stream,
            out=out / "replay.json",
        )
        print(
            f"replayed {report['moves']} moves, compared {report['compared']} decisions: "
            f"median |Δp| {report['median_abs_difference']}, max {report['max_abs_difference']}, "
            f"{len(report['different'])} beyond {report['tolerance']}, "
            f"{len(report['threshold_disagreements'])} called differently at the threshold"
        )
        print(f"report: {out / 'replay.json'}")
        return report

    from app.session.live import run_session
    from app.session.ports import SessionOutlets
    from app.session.summary import headline

    model = None
    if config.decoder.model:
        from decoder.persistence import load_model

        model = load_model(config.decoder.model)
    elif config.mode == "online" and config.task.calibration_moves != 0:
        raise UserError(
            "an online session needs a decoder model: pass --model FILE.skops (or --moves 0: "
            "the decoder starts untrained and learns in the session)"
        )
    gui = not args.headless and config.gui
    drive = participant = None
    if gui:
        import functools

        from app.gui.qt_loop import drive_in_window, interactive_display

        shared.check_display()
        participant = shared.open_participant_window(config)
        # Nobody can press Start on an offscreen window.
        drive = functools.partial(
            drive_in_window, wait_for_start=interactive_display(), participant=participant
        )
    origin = config.pacing.clock_origin or None
    if config.pacing.speed != 1.0 and origin is None:
        raise UserError(
            "an accelerated session (--speed) must share the EEG source's timeline: "
            "pass the same --clock-origin to both"
        )
    clock = StreamClock(config.pacing.speed, origin)
    result = run_session(
        config,
        mode=config.mode,
        out=out,
        clock=clock,
        outlets=SessionOutlets.from_config(config.streams),
        model=model,
        truth_stream=config.streams.truth or None,
        drive=drive,
        rng=np.random.default_rng(config.seed),
        participant=participant,
        overwrite=args.overwrite,
    )
    if participant is not None:
        participant.close_for_good()
    s = result.summary.to_dict()
    print(headline(s))
    if config.mode == "calibration" and args.calibrate:
        from app.session.calibration import calibrate_block

        labels = "truth" if config.streams.truth else "scripted"
        model_path, report = calibrate_block(
            result,
            config.streams.eeg,
            out,
            labels=labels,
            settings=config.decoder,
        )
        print(
            f"decoder: {model_path} (CV AUC {report.get('auc', float('nan')):.3f}, "
            f"{report.get('classifier')})"
        )
        if report.get("warning"):
            print(f"warning: {report['warning']}")
    print(f"session folder: {out}")
    return s
