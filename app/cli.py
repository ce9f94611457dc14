"""The ``errp-irl`` command line.

Sub-commands live in :mod:`app.commands`, one module each. User errors (bad file, argument,
stream, model) end with one line on stderr and a non-zero exit, never a traceback.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import importlib.util
import json
import logging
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
    "check",
    "check-display",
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


def _version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("errp-irl")
    except PackageNotFoundError:  # running from a source tree that is not installed
        return "unknown"


def _common_options() -> argparse.ArgumentParser:
    """``-v``/``-q``/``--json``, accepted by every sub-command."""
    common = argparse.ArgumentParser(add_help=False)
    talk = common.add_mutually_exclusive_group()
    talk.add_argument(
        "-v", "--verbose", action="count", default=0, help="more progress lines (-vv: debug)"
    )
    talk.add_argument(
        "-q", "--quiet", action="store_true", help="only warnings and errors on stderr"
    )
    common.add_argument(
        "--json",
        action="store_true",
        help="machine-readable result on stdout (one JSON document); prose goes to stderr",
    )
    return common


def build_parser() -> argparse.ArgumentParser:
    """Build the argument parser with every available sub-command."""
    parser = argparse.ArgumentParser(
        prog="errp-irl",
        description="Closed-loop ErrP-driven inverse reinforcement learning.",
    )
    parser.add_argument("--version", action="version", version=f"errp-irl {_version()}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    common = _common_options()
    for name in COMMANDS:
        module_name = f"app.commands.{name.replace('-', '_')}"
        if importlib.util.find_spec(module_name) is None:
            continue
        module = importlib.import_module(module_name)
        p = sub.add_parser(name, help=module.HELP, description=module.HELP, parents=[common])
        module.add_arguments(p)
        p.set_defaults(_run=module.run)
    return parser


def configure_logging(verbose: int = 0, quiet: bool = False) -> None:
    """Progress lines of ``app`` and ``decoder`` on stderr, at the level -v/-q ask for.

    Default: INFO (a line per IRL iteration, per calibration step); ``-q``: warnings only;
    ``-v``: INFO for every library logger too; ``-vv``: DEBUG.
    """
    level = logging.WARNING if quiet else logging.DEBUG if verbose >= 2 else logging.INFO
    root = logging.getLogger()
    if not root.handlers:
        handler = logging.StreamHandler(sys.stderr)
        handler.setFormatter(logging.Formatter("%(asctime)s %(message)s", "%H:%M:%S"))
        root.addHandler(handler)
    root.setLevel(logging.INFO if verbose >= 1 and not quiet else logging.WARNING)
    for name in ("app", "decoder", "agent"):
        logging.getLogger(name).setLevel(level)


def _exit_status(result: object) -> int:
    """A command returns its exit status, its result dict (success), or both as a pair."""
    if isinstance(result, tuple):
        return int(result[0])
    return result if isinstance(result, int) else 0


def _print_json(result: object, code: int) -> None:
    doc = result if isinstance(result, dict) else {"exit_status": code}
    print(json.dumps(doc, indent=1, default=str), file=sys.stdout, flush=True)


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; return the exit status."""
    quiet_liblsl()  # before any command touches liblsl, which reads its config once
    parser = build_parser()
    args = parser.parse_args(argv)
    if getattr(args, "_run", None) is None:
        parser.print_help()
        return 2
    configure_logging(args.verbose, args.quiet)
    try:
        if not args.json:
            return _exit_status(args._run(args))
        # Everything a command prints is prose: stderr. Its result dict is the JSON.
        with contextlib.redirect_stdout(sys.stderr):
            result = args._run(args)
        code = _exit_status(result)
        _print_json(result[1] if isinstance(result, tuple) else result, code)
        return code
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
