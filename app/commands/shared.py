"""Flags and steps several commands share (session, demo, check): parse and check only."""

from __future__ import annotations

import argparse
from typing import Any


def speed(text: str) -> float:
    """A ``--speed`` value, refused as the command line is read when out of range (before
    the command imports anything heavy)."""
    from app.errors import UserError
    from app.streams.speed import check_speed

    try:
        return check_speed(float(text))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    except UserError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def add_eeg_type_argument(parser: argparse.ArgumentParser, default, help_default: str) -> None:
    """``--eeg-type TYPE`` (session and check): the EEG stream's LSL type, any case."""
    parser.add_argument(
        "--eeg-type",
        default=default,
        metavar="TYPE",
        help=f"LSL type of the EEG stream, matched in any case ({help_default})",
    )


def add_participant_arguments(parser: argparse.ArgumentParser) -> None:
    """``--participant-screen N`` / ``--no-participant`` (session and demo)."""
    parser.add_argument(
        "--participant-screen",
        type=int,
        default=None,
        metavar="N",
        help="the participant's window fullscreen on screen N (default: windowed)",
    )
    parser.add_argument(
        "--no-participant",
        action="store_const",
        const=False,
        default=None,
        dest="participant",
        help="no participant window (the operator console only)",
    )


def open_participant_window(config):
    """The participant window of a GUI session (``None`` when ``display.participant`` is off)."""
    if not config.display.participant:
        return None
    from agent.gridworld import GridWorld
    from app.gui.participant import open_participant
    from app.gui.window import ensure_app
    from app.session.assembly import load_demonstration
    from app.session.state import GridGeometry

    ensure_app()
    w = GridWorld()
    grid = GridGeometry.of(w)
    cells = tuple(w.coords(s) for s, _ in load_demonstration(config, w).pairs)
    return open_participant(config.display, grid, cells)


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


def irl_settings(args: argparse.Namespace):
    """The IRL settings the flags give (unset flags: :mod:`agent.settings`' defaults)."""
    from agent.errors import AgentInputError
    from agent.settings import IRLSettings
    from app.errors import UserError

    given = {
        k: getattr(args, k)
        for k in (
            "algorithm",
            "gamma",
            "epsilon",
            "max_iterations",
            "max_rollout_moves",
            "watched_budget",
            "rate_probes",
        )
        if getattr(args, k, None) is not None
    }
    try:
        return IRLSettings(**given)
    except AgentInputError as exc:
        raise UserError(f"--{str(exc).replace('_', '-')}") from None


def add_synthetic_arguments(parser: Any, *, several_snrs: bool) -> None:
    """``--snr``, ``--channels``, ``--calibration-moves``: the built-in synthetic subject
    (demo, ``simulate --task closed-loop``; defaults :data:`app.config.SYNTHETIC`)."""
    from app.config import SYNTHETIC

    parser.add_argument(
        "--snr",
        type=float,
        action="append" if several_snrs else "store",
        default=None,
        help=f"synthetic subject's ErrP strength{', repeatable' if several_snrs else ''} "
        f"(default {SYNTHETIC.snr:g}: an easy subject; 1 = the synth's typical one)",
    )
    parser.add_argument(
        "--channels",
        type=int,
        default=None,
        help=f"synthetic cap size (16-64, default {SYNTHETIC.channels})",
    )
    parser.add_argument(
        "--calibration-moves",
        type=int,
        default=None,
        help=f"moves of the calibration block (default {SYNTHETIC.calibration_moves}; 0: none, "
        "the decoder learns in the session)",
    )


def add_recorded_subject_arguments(parser: Any) -> None:
    """``--subject-recordings FILE...``, ``--error-marker``, ``--correct-marker``: the recorded
    subject (``simulate --task closed-loop``, ``demo``, ``synth``)."""
    parser.add_argument(
        "--subject-recordings",
        nargs="+",
        metavar="FILE",
        default=None,
        help="the recorded subject: labelled recordings (continuous with markers, or epochs "
        "files) whose real epochs play the subject's responses instead of the synthetic ones",
    )
    parser.add_argument("--error-marker", default=None, help="with --subject-recordings")
    parser.add_argument("--correct-marker", default=None, help="with --subject-recordings")


def recorded_subject(
    args: argparse.Namespace,
    seed: int,
    *,
    trajectory: int | None,
    trajectories_file: str | None = None,
):
    """The :class:`~app.synth.recorded.RecordedSubject` the flags ask for (``None`` without
    ``--subject-recordings``); the two markers go with the recordings and only with them."""
    from app.errors import UserError

    if not args.subject_recordings:
        if args.error_marker is not None or args.correct_marker is not None:
            raise UserError(
                "--error-marker and --correct-marker go with --subject-recordings FILE..."
            )
        return None
    if args.error_marker is None or args.correct_marker is None:
        raise UserError(
            "--subject-recordings needs --error-marker M and --correct-marker M (the two "
            "classes' marker texts in the recordings)"
        )
    import numpy as np

    from app.synth.recorded import RecordedSubject
    from decoder.calibration import read_all

    raws = read_all(args.subject_recordings)
    return RecordedSubject(
        raws, args.error_marker, args.correct_marker, np.random.default_rng(seed),
        trajectory=trajectory, trajectories_file=trajectories_file,
    )  # fmt: skip
