"""``errp-irl replay``: stream a recording over LSL as if it were live."""

from __future__ import annotations

import argparse

from app.commands import shared

HELP = (
    "replay a recording (XDF, FIF, EDF/BDF/GDF, BrainVision, EEGLAB, muselsl/eeg-notebooks "
    "CSV) over LSL"
)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the command's options."""
    parser.add_argument("file", help="recording to replay")
    parser.add_argument(
        "--speed", type=shared.speed, default=1.0, help="playback speed (default 1)"
    )
    parser.add_argument("--loop", action="store_true", help="start over at the end")
    parser.add_argument("--name", default=None, help="prefix: streams become NAME-<original>")
    parser.add_argument(
        "--clock-origin",
        type=float,
        default=None,
        help="LSL time at which an accelerated timeline (--speed != 1) starts",
    )


def run(args: argparse.Namespace) -> int:
    """Replay until the end (or Ctrl-C with --loop)."""
    import sys

    from app.recording.player import Replayer, read_streams
    from app.streams.clock import StreamClock

    skipped: list[str] = []
    streams = read_streams(args.file, skipped)
    for name in skipped:
        print(f"  skipping {name!r}: no samples", file=sys.stderr)
    player = Replayer(
        streams,
        loop=args.loop,
        prefix=args.name,
        clock=StreamClock(args.speed, args.clock_origin),
    )
    player.open()
    for s in streams:
        rate = "irregular" if s.sfreq == 0 else f"{s.sfreq:g} Hz"
        print(
            f"  {player.out_name(s)} ({s.type}, {len(s.ch_names)} ch @ {rate}, "
            f"{s.n_samples} samples)",
            file=sys.stderr,
        )
    print(
        f"replaying {args.file} ({player.duration:.1f} s at speed {args.speed:g}"
        f"{', looping' if args.loop else ''})",
        file=sys.stderr,
        flush=True,
    )
    player.start()
    try:
        while not player.join(timeout=0.5):
            pass
    finally:  # also on Ctrl-C / SIGTERM (app.signals): outlets closed, counts said
        try:
            player.stop()
        finally:
            print(f"done: {sum(player.n_pushed)} samples pushed", file=sys.stderr)
    return 0
