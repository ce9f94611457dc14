"""``errp-irl check``: is the EEG stream fit for a session? A pass/fail table per channel."""

from __future__ import annotations

import argparse

from app.commands.shared import add_eeg_type_argument

HELP = "check an EEG stream before a session: flat/railed/noisy channels, line noise, rate, units"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Register the arguments."""
    parser.add_argument("--eeg-stream", required=True, metavar="NAME", help="LSL stream name")
    add_eeg_type_argument(parser, default="EEG", help_default="EEG")
    parser.add_argument("--seconds", type=float, default=10.0, help="how long to record (10)")
    parser.add_argument(
        "--line-freq", type=float, default=None, help="mains (50 or 60 Hz; default: from data)"
    )
    parser.add_argument("--timeout", type=float, default=10.0, help="seconds to find the stream")


def run(args: argparse.Namespace) -> int | tuple[int, dict]:
    """Record, judge, print the table; exit 1 when the check fails."""
    from app.analysis.signal_check import check_stream

    result = check_stream(
        args.eeg_stream,
        args.seconds,
        timeout=args.timeout,
        line_freq=args.line_freq,
        stype=args.eeg_type,
    )
    print(result.table())
    return (0 if result.passed else 1), result.to_dict()
