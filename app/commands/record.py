"""``errp-irl record``: record the streams of a session to a crash-safe XDF file."""

from __future__ import annotations

import argparse

HELP = "record LSL streams (EEG, markers, ErrP, agent events) to a crash-safe XDF file"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the command's options."""
    parser.add_argument("output", help="file to write (*.xdf)")
    parser.add_argument(
        "--stream", action="append", default=[], metavar="NAME", help="record this stream"
    )
    parser.add_argument(
        "--match",
        default=None,
        metavar="REGEX",
        help="record streams whose name matches (default '^errp-irl' when no --stream/--type)",
    )
    parser.add_argument("--source-id", action="append", default=[], help="record this source")
    parser.add_argument("--type", action="append", default=[], help="only streams of this type")
    parser.add_argument("--duration", type=float, default=None, help="stop after S seconds")
    parser.add_argument("--wait", type=float, default=10.0, help="seconds to wait for a stream")
    parser.add_argument("--overwrite", action="store_true", help="replace an existing file")


def run(args: argparse.Namespace) -> int:
    """Record until ``--duration``, Ctrl-C or SIGTERM (then exit 130 / 143, file complete)."""
    import sys
    import time
    from pathlib import Path

    from app.errors import UserError
    from app.recording.recorder import Recorder

    out = Path(args.output)
    if (out.exists() or out.is_symlink()) and not args.overwrite:
        raise UserError(f"{out} exists: choose another name or pass --overwrite")
    if out.is_symlink():
        # --overwrite replaces the link itself; what it points at is never written
        out.unlink()
    if args.duration is not None and not args.duration > 0:
        raise UserError(f"--duration must be > 0 seconds, got {args.duration}")
    if not args.wait > 0:
        raise UserError(f"--wait must be > 0 seconds, got {args.wait}")
    pattern = args.match
    if pattern is None and not (args.stream or args.source_id or args.type):
        pattern = "^errp-irl"
    recorder = Recorder(
        out, names=args.stream, pattern=pattern, source_ids=args.source_id, types=args.type
    )
    recorder.start()
    start = time.monotonic()
    try:
        if not recorder.wait_for_streams(1, args.wait):
            raise UserError(
                f"no matching LSL stream appeared within {args.wait:g} s: start the session "
                "or synth first, or fix --stream/--match"
            )
        print(f"recording to {out} (Ctrl-C stops)", file=sys.stderr, flush=True)
        shown = 0
        while args.duration is None or time.monotonic() - start < args.duration:
            recorder.check()
            while shown < len(recorder.streams):
                shown += 1
                rec = recorder.streams[shown]
                print(f"  + {rec.name} ({rec.type}, {rec.n_channels} ch)", file=sys.stderr)
            time.sleep(0.1)
    finally:
        # Footers written, file closed, also on Ctrl-C / SIGTERM (app.signals raises those).
        try:
            recorder.stop()
        finally:
            parts = [f"{r.name}: {r.n_samples}" for r in recorder.streams.values()]
            print(f"wrote {out} ({', '.join(parts) or 'no samples'})", file=sys.stderr)
    return 0
