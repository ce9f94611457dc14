"""``errp-irl synth``: stream a synthetic EEG subject with ErrPs over LSL."""

from __future__ import annotations

import argparse

from app.commands import shared

HELP = "stream a synthetic EEG subject (with ErrPs) over LSL"

#: Cap size and rate of the synthetic subject (the recorded subject has its recordings').
SYNTH_CHANNELS, SYNTH_SRATE, SYNTH_SNR = 32, 512.0, 1.0


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the command's options."""
    parser.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    parser.add_argument(
        "--name", default="errp-irl-synth", help="EEG stream name (default errp-irl-synth)"
    )
    parser.add_argument("--source-id", default=None, help="LSL source_id (default NAME-eeg)")
    parser.add_argument("--duration", type=float, default=None, help="stop after S seconds")
    parser.add_argument(
        "--channels", type=int, default=None, help=f"16 to 64 (default {SYNTH_CHANNELS})"
    )
    parser.add_argument("--srate", type=float, default=None, help=f"Hz (default {SYNTH_SRATE:g})")
    parser.add_argument(
        "--snr", type=float, default=None, help=f"ErrP amplitude factor (default {SYNTH_SNR:g})"
    )
    parser.add_argument(
        "--errp-uv",
        type=float,
        nargs=2,
        default=None,
        metavar=("NEG", "POS"),
        help="ErrP amplitudes at FCz before --snr (default 10 12 µV)",
    )
    parser.add_argument(
        "--errp-jitter-ms", type=float, default=None, help="ErrP latency jitter SD (default 25)"
    )
    parser.add_argument(
        "--errp-variability",
        type=float,
        default=None,
        help="trial-to-trial ErrP amplitude SD as a fraction (default 0.3)",
    )
    parser.add_argument(
        "--clock-speed",
        type=shared.speed,
        default=1.0,
        help="timeline speed (>1: faster than real time)",
    )
    parser.add_argument(
        "--clock-origin",
        type=float,
        default=None,
        help="LSL time at which the accelerated timeline starts (share it with the session)",
    )
    parser.add_argument(
        "--open-loop",
        action="store_true",
        help="script own moves (calibration protocol) instead of listening to the agent",
    )
    parser.add_argument("--moves-stream", default="errp-irl-moves", help="agent's moves stream")
    parser.add_argument("--trajectory", type=int, default=1, help="demonstrated trajectory id")
    parser.add_argument(
        "--trajectories",
        default=None,
        metavar="FILE",
        help="trajectories file the --trajectory id is read from (default: the packaged one)",
    )
    parser.add_argument("--error-rate", type=float, default=0.2, help="open loop error rate")
    parser.add_argument("--index-channel", action="store_true", help="add a sample counter")
    from app.commands.shared import add_recorded_subject_arguments

    add_recorded_subject_arguments(parser)


def run(args: argparse.Namespace) -> int:
    """Stream until ``--duration`` or Ctrl-C."""
    import sys

    import numpy as np

    from app.commands.shared import recorded_subject
    from app.errors import UserError

    synthetic_only = {
        "--channels": args.channels,
        "--srate": args.srate,
        "--snr": args.snr,
        "--errp-uv": args.errp_uv,
        "--errp-jitter-ms": args.errp_jitter_ms,
        "--errp-variability": args.errp_variability,
    }
    if args.subject_recordings:
        given = [flag for flag, value in synthetic_only.items() if value is not None]
        if given:
            raise UserError(
                f"{', '.join(given)}: the synthetic subject's; the recordings set the recorded "
                "subject's EEG (drop them, or drop --subject-recordings)"
            )
    if args.duration is not None and not args.duration > 0:
        raise UserError(f"--duration must be > 0 seconds, got {args.duration}")
    from app.synth.limits import MAX_SFREQ

    args.srate = SYNTH_SRATE if args.srate is None else args.srate
    # Checked before the signal code (and SciPy) is imported: a bad rate is refused at once.
    if not args.subject_recordings and not 100.0 < args.srate <= MAX_SFREQ:
        raise UserError(
            f"--srate must be above 100 Hz (twice the line noise) and at most {MAX_SFREQ:g} Hz, "
            f"got {args.srate:g}"
        )
    from app.streams.clock import StreamClock
    from app.synth.subject import SyntheticSubject

    person = recorded_subject(
        args,
        args.seed,
        trajectory=None if args.open_loop else args.trajectory,
        trajectories_file=args.trajectories,
    )
    args.channels = SYNTH_CHANNELS if args.channels is None else args.channels
    args.snr = SYNTH_SNR if args.snr is None else args.snr
    signal: dict[str, float] = {"snr": args.snr}
    if args.errp_uv is not None:
        signal["errp_neg_amplitude"], signal["errp_pos_amplitude"] = args.errp_uv
    if args.errp_jitter_ms is not None:
        signal["errp_latency_jitter"] = args.errp_jitter_ms / 1000.0
    if args.errp_variability is not None:
        signal["errp_amplitude_variability"] = args.errp_variability
    subject = SyntheticSubject(
        np.random.default_rng(args.seed),
        name=args.name,
        n_channels=args.channels,
        sfreq=args.srate,
        clock=StreamClock(args.clock_speed, args.clock_origin),
        open_loop=args.open_loop,
        moves_stream=args.moves_stream,
        trajectory=args.trajectory,
        trajectories_file=args.trajectories,
        error_rate=args.error_rate,
        duration=args.duration,
        source_id=args.source_id,
        index_channel=args.index_channel,
        person=person,
        **signal,
    )
    mode = "open loop" if args.open_loop else f"closed loop on {args.moves_stream!r}"
    kind = "" if person is None else "recorded subject, "
    n_eeg = len(subject.ch_names) - int(args.index_channel)
    print(
        f"streaming {args.name!r} ({kind}{n_eeg} ch @ {subject.sfreq:g} Hz, {mode}) "
        f"and {subject.truth_name!r}; Ctrl-C stops",
        file=sys.stderr,
        flush=True,
    )
    subject.start()
    try:
        while not subject.join(timeout=0.5):
            pass
    finally:  # also on Ctrl-C / SIGTERM (app.signals): outlets closed, counts said
        try:
            subject.stop()
        finally:
            print(f"pushed {subject.n_pushed} samples, {len(subject.truth)} moves", file=sys.stderr)
    return 0
