"""The ``errp-irl`` command line.

Sub-commands live in :mod:`app.commands`, one module each. User errors (bad file, argument,
stream, model) end with one line on stderr and a non-zero exit, never a traceback.
"""

from __future__ import annotations

import argparse
import importlib
import importlib.util
import sys
from collections.abc import Sequence

from agent.errors import AgentInputError
from app.errors import UserError
from decoder.errors import DecoderInputError

#: Sub-commands in the order ``--help`` lists them.
COMMANDS = (
    "demo",
    "session",
    "simulate",
    "synth",
    "replay",
    "record",
    "export-bids",
    "calibrate",
    "evaluate",
)

USER_ERRORS = (UserError, AgentInputError, DecoderInputError, FileNotFoundError)


def build_parser() -> argparse.ArgumentParser:
    """Build the argument parser with every available sub-command."""
    parser = argparse.ArgumentParser(
        prog="errp-irl",
        description="Closed-loop ErrP-driven inverse reinforcement learning.",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMANDS:
        module_name = f"app.commands.{name.replace('-', '_')}"
        if importlib.util.find_spec(module_name) is None:
            continue
        module = importlib.import_module(module_name)
        p = sub.add_parser(name, help=module.HELP, description=module.HELP)
        module.add_arguments(p)
        p.set_defaults(_run=module.run)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; return the exit status."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if getattr(args, "_run", None) is None:
        parser.print_help()
        return 2
    try:
        return int(args._run(args) or 0)
    except USER_ERRORS as exc:
        message = exc.strerror if isinstance(exc, FileNotFoundError) and exc.strerror else str(exc)
        if isinstance(exc, FileNotFoundError) and exc.filename:
            message = f"file not found: {exc.filename}"
        print(f"errp-irl {args.command}: error: {message}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"errp-irl {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
