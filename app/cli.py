"""The ``errp-irl`` command line.

Sub-commands live in :mod:`app.commands`, one module each. User errors (bad file, argument,
stream, model) end with one line on stderr and a non-zero exit, never a traceback.
"""

from __future__ import annotations

import argparse
import importlib
import importlib.util
import os
import sys
from collections.abc import Sequence
from pathlib import Path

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


def quiet_liblsl() -> None:
    """Keep liblsl's INFO lines off the terminal unless the user configured liblsl.

    liblsl reads one config file: ``$LSLAPICFG``, else ``./lsl_api.cfg``,
    ``~/lsl_api/lsl_api.cfg`` or ``/etc/lsl_api/lsl_api.cfg``. A researcher's own file (e.g.
    with ``KnownPeers`` for a multi-host setup) always wins; ours only sets the log level.
    """
    own = [Path("lsl_api.cfg"), Path.home() / "lsl_api" / "lsl_api.cfg"]
    own.append(Path("/etc/lsl_api/lsl_api.cfg"))
    if "LSLAPICFG" in os.environ or any(p.is_file() for p in own):
        return
    os.environ["LSLAPICFG"] = str(Path(__file__).with_name("lsl_api.cfg"))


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
    quiet_liblsl()  # before any command touches liblsl, which reads its config once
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
