"""The ``errp-irl`` command line.

Sub-commands live in :mod:`app.commands`, one module each. User errors (bad file, argument,
stream, model, a full disk, also when raised in a worker thread) end with one line on stderr
and exit status 2, never a traceback. SIGINT and SIGTERM follow :mod:`app.signals`: the
command stops within 2 s, its files complete, exit status 130 / 143.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import importlib.util
import json
import logging
import math
import os
import sys
from collections.abc import Sequence
from pathlib import Path

from app import lsl_config, optional_imports, signals
from app.errors import USER_ERRORS, UserError
from app.outputs import private_files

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


class BadArgument(Exception):
    """A command line argparse refuses, as the one line :func:`main` prints."""


class _Parser(argparse.ArgumentParser):
    """An argument parser whose refusal is one line: what is wrong, and where the options are.

    argparse would print the whole usage first (a dozen lines for ``demo``) and exit from
    inside the parser; :func:`main` prints the line and returns 2 instead.
    """

    def error(self, message: str):  # type: ignore[override]
        raise BadArgument(f"{self.prog}: error: {message} (see {self.prog} --help)")


def _common_options() -> argparse.ArgumentParser:
    """``-v``/``-q``/``--json``, accepted by every sub-command."""
    common = _Parser(add_help=False)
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


def command_named(argv: Sequence[str]) -> str | None:
    """The sub-command ``argv`` names (``None``: none, or not one of :data:`COMMANDS`)."""
    tokens = iter(argv)
    for token in tokens:
        if token in ("--lsl-scope", "--lsl-session-id"):
            next(tokens, None)  # the option's value
        elif token == "--" or not token.startswith("-"):
            name = next(tokens, None) if token == "--" else token
            return name if name in COMMANDS else None
    return None


def build_parser(command: str | None = None) -> argparse.ArgumentParser:
    """Build the argument parser: every sub-command's options, or only ``command``'s.

    Every sub-command is listed either way; with ``command`` the others are left without
    their options, whose set-up can import a lot (``simulate`` reads its choices from the
    ``agent`` package), so a command starts, and refuses a bad argument, without it.
    """
    parser = _Parser(
        prog="errp-irl",
        description="closed-loop ErrP-driven inverse reinforcement learning",
    )
    parser.add_argument("--version", action="version", version=f"errp-irl {_version()}")
    lsl = parser.add_argument_group(
        "LSL network (docs/security.md; also [lsl] in a session config)"
    )
    lsl.add_argument(
        "--lsl-scope",
        choices=lsl_config.SCOPES,
        default=None,
        help="who discovers our streams: machine keeps a rig to this computer (liblsl: site)",
    )
    lsl.add_argument(
        "--lsl-session-id",
        default=None,
        metavar="ID",
        help="liblsl SessionID: only processes with the same id see each other (one per rig)",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    parser.set_defaults(_run=None)  # no command given; each command's parser sets its own
    common = _common_options()
    for name in COMMANDS:
        module_name = f"app.commands.{name.replace('-', '_')}"
        if importlib.util.find_spec(module_name) is None:
            continue
        module = importlib.import_module(module_name)
        p = sub.add_parser(name, help=module.HELP, description=module.HELP, parents=[common])
        if command is None or name == command:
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


def check_finite_flags(args: argparse.Namespace) -> None:
    """Refuse an infinite or NaN number in any flag (``--speed inf`` would hang or push NaN).

    Flags that mean "no limit" take ``none`` (parsed to ``None``), never ``inf``.
    """
    for dest, value in vars(args).items():
        values = value if isinstance(value, list | tuple) else [value]
        for v in values:
            if isinstance(v, float) and not math.isfinite(v):
                flag = dest.replace("_", "-")
                raise UserError(f"--{flag} must be a finite number, got {v}")


def configure_lsl(args: argparse.Namespace) -> None:
    """Apply ``--lsl-scope``/``--lsl-session-id``, else a session config's ``[lsl]`` table.

    Runs before the command touches liblsl (which reads its config once). A ``--config`` is
    loaded (and so validated) here already: a bad value ends the command before it starts.
    """
    scope, session_id = args.lsl_scope or "", args.lsl_session_id or ""
    config_file = getattr(args, "config", None)
    if config_file and not (scope and session_id):
        from app.config import load_config

        lsl = load_config(config_file).lsl
        scope, session_id = scope or lsl.scope, session_id or lsl.session_id
    lsl_config.apply(scope, session_id)


def _os_error_line(exc: OSError) -> str:
    if isinstance(exc, FileNotFoundError) and exc.filename:
        return f"file not found: {exc.filename}"
    where = f": {exc.filename}" if exc.filename else ""
    return f"{exc.strerror or exc}{where}"


@contextlib.contextmanager
def _one_line_warnings(prog: str):
    """A library's warning reaches the console as one line (``errp-irl X: warning: ...``),
    without the file, line number and source line Python prints by default."""
    import warnings

    def one_line(message, category, filename, lineno, line=None) -> str:
        return f"{prog}: warning: {message}\n"

    previous, warnings.formatwarning = warnings.formatwarning, one_line
    try:
        yield
    finally:
        warnings.formatwarning = previous


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; return the exit status.

    Without ``argv`` (the ``errp-irl`` program: ``sys.argv``), a stop by signal ends the
    process as soon as the command has cleaned up (:func:`app.signals.end_process`); with
    ``argv`` (in-process callers) it returns the status like any other ending.
    """
    as_program = argv is None
    optional_imports.install()  # before a command imports pyRiemann or skops
    quiet_liblsl()  # before any command touches liblsl, which reads its config once
    for stream in (sys.stdout, sys.stderr):
        # A terminal that cannot show a character (PYTHONIOENCODING=ascii, a non-ASCII path)
        # gets an escape, not a UnicodeEncodeError in the middle of a message.
        reconfigure = getattr(stream, "reconfigure", None)
        if reconfigure is not None:
            reconfigure(errors="backslashreplace")
    parser = build_parser(command_named(sys.argv[1:] if argv is None else argv))
    try:
        args, extra = parser.parse_known_args(argv)
        if extra:  # said by the sub-command, whose options the user got wrong
            sub = f"errp-irl {args.command}" if args.command else "errp-irl"
            raise BadArgument(
                f"{sub}: error: unrecognized arguments: {' '.join(extra)} (see {sub} --help)"
            )
    except BadArgument as exc:
        print(exc, file=sys.stderr)
        return 2
    if args._run is None:
        parser.print_help()
        return 2
    configure_logging(args.verbose, args.quiet)
    prog = f"errp-irl {args.command}"
    with signals.policy(prog), private_files(), _one_line_warnings(prog):
        try:
            check_finite_flags(args)
            configure_lsl(args)
            if not args.json:
                return _exit_status(args._run(args))
            # Everything a command prints is prose: stderr. Its result dict is the JSON.
            with contextlib.redirect_stdout(sys.stderr):
                result = args._run(args)
            code = _exit_status(result)
            _print_json(result[1] if isinstance(result, tuple) else result, code)
            return code
        except USER_ERRORS as exc:
            message = str(exc)
        except OSError as exc:  # a full disk, a read-only folder: the user can fix it
            message = _os_error_line(exc)
        except signals.Interrupted as exc:
            signals.reap_children()
            print(f"{prog}: stopped by {exc.name}", file=sys.stderr)
            if as_program:
                signals.end_process(exc.exit_status)
            return exc.exit_status
        except KeyboardInterrupt:  # raised by code outside the policy (a library's handler)
            signals.reap_children()
            print(f"{prog}: interrupted", file=sys.stderr)
            return 130
    print(f"{prog}: error: {message}", file=sys.stderr)
    return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
