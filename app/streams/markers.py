"""Stream names, types and marker formats shared by every live part.

Every agent move has an id. Its marker carries the id, state and action; the decoder's
output carries the same id; nothing is matched by arrival order.

Streams of a session (``prefix`` defaults to ``errp-irl``):

========================  ========  ====================================================
name                      type      content
========================  ========  ====================================================
``{subject}``             EEG       float32 EEG in microvolts (synthetic subject, replay
                                    or amplifier), channel labels/units/types in the
                                    description (LabRecorder/XDF convention).
``{prefix}-moves``        Markers   one JSON string per move: see :func:`format_move`;
                                    placements (:func:`format_placement`, never
                                    decoded) and breaks (:func:`format_break`).
``{subject}-truth``       Markers   synthetic subject only: two string channels
                                    ``[label, move_id]``, label ``"error"`` or
                                    ``"correct"``, stamped with the exact timestamp of
                                    the move it labels and matched to it by id (ground
                                    truth for online AUC; calibration labels
                                    ``--error-marker error --correct-marker correct``).
``{prefix}-errp``         ErrP      float64 ``[move_id, p_error]`` per decoded move,
                                    ``p_error`` NaN when the move could not be decoded.
``{prefix}-agent``        Markers   JSON agent events (IRL iterations, session state).
========================  ========  ====================================================
"""

from __future__ import annotations

import json
from dataclasses import dataclass

# The one definition of the action order lives with the gridworld; markers re-export it.
from agent.gridworld import ACTIONS, GridWorld

#: States of the session's gridworld (``agent.gridworld.GridWorld()``).
N_STATES = GridWorld.width * GridWorld.height

EEG_TYPE = "EEG"
MARKER_TYPE = "Markers"
ERRP_TYPE = "ErrP"

ERROR_LABEL = "error"
CORRECT_LABEL = "correct"

ERRP_CHANNELS = ("move_id", "p_error")
TRUTH_CHANNELS = ("label", "move_id")


@dataclass(frozen=True, slots=True)
class MoveMarker:
    """Content of one move marker."""

    move_id: int
    state: int
    action: int
    x: int
    y: int
    phase: str = "online"


def format_move(marker: MoveMarker) -> str:
    """Serialise a move marker as a compact JSON string.

    Example: ``{"move": 12, "state": 43, "x": 0, "y": 3, "action": "up", "phase": "online"}``.
    """
    return json.dumps(
        {
            "move": marker.move_id,
            "state": marker.state,
            "x": marker.x,
            "y": marker.y,
            "action": ACTIONS[marker.action],
            "phase": marker.phase,
        },
        separators=(",", ":"),
    )


class MarkerError(ValueError):
    """A move marker (a JSON object with a ``"move"`` key) whose fields are unusable."""


def read_move(text: str, n_states: int = N_STATES) -> MoveMarker | None:
    """Parse and range-check a move marker.

    Returns ``None`` when ``text`` is not a move marker at all (other JSON, a label), and
    raises :class:`MarkerError` (only that) when it is one with an unusable field: a move id,
    state or coordinate that is not a non-negative integer in range (``"move": 1e400``,
    ``"state": 100000``, ``"state": -5``), an unknown action.
    """
    try:
        d = json.loads(text)
    except (ValueError, TypeError, RecursionError):
        return None
    if not isinstance(d, dict) or "move" not in d:
        return None
    move_id = _integer(d, "move", 0, 2**53)
    state = _integer(d, "state", 0, n_states - 1)
    x = _integer(d, "x", -(2**31), 2**31)
    y = _integer(d, "y", -(2**31), 2**31)
    action = d.get("action")
    if action not in ACTIONS:
        raise MarkerError(f"move marker {move_id}: action {action!r} is not one of {ACTIONS}")
    phase = d.get("phase", "online")
    if not isinstance(phase, str):
        raise MarkerError(f"move marker {move_id}: phase must be a string, got {phase!r}")
    return MoveMarker(move_id, state, ACTIONS.index(action), x, y, phase)


def _integer(d: dict, key: str, low: int, high: int) -> int:
    value = d.get(key)
    # JSON numbers arrive as int, or float for 1e3 / 1e400 / 3.5; bool is an int in Python
    if isinstance(value, float) and value.is_integer():
        value = int(value)
    if isinstance(value, bool) or not isinstance(value, int) or not low <= value <= high:
        raise MarkerError(
            f"move marker field {key!r} must be an integer in [{low}, {high}], got {value!r}"
        )
    return value


def parse_move(text: str, n_states: int = N_STATES) -> MoveMarker | None:
    """Parse a move marker; ``None`` if ``text`` is not a usable one (never raises).

    For readers of other processes' streams and of recordings, where a junk marker is skipped:
    see :func:`read_move` to know why a marker was refused.
    """
    try:
        return read_move(text, n_states)
    except MarkerError:
        return None


def format_truth(error: bool, move_id: int) -> list[str]:
    """A truth-stream sample: ``[label, move_id]``."""
    return [ERROR_LABEL if error else CORRECT_LABEL, str(int(move_id))]


def parse_truth(sample: list[str]) -> tuple[int, bool] | None:
    """``(move_id, is_error)`` of a truth-stream sample; ``None`` if it is not one."""
    if len(sample) < 2 or sample[0] not in (ERROR_LABEL, CORRECT_LABEL):
        return None
    try:
        return int(sample[1]), sample[0] == ERROR_LABEL
    except ValueError:
        return None


def format_placement(state: int, x: int, y: int) -> str:
    """The agent was put on a cell without a move (a rollout starting there); not a move.

    Example: ``{"placement": 43, "x": 0, "y": 0}`` (no ``"move"`` key: never decoded).
    """
    return json.dumps({"placement": int(state), "x": int(x), "y": int(y)}, separators=(",", ":"))


def format_break(paused: bool) -> str:
    """A break starts (``{"event": "pause"}``) or ends (``{"event": "resume"}``)."""
    return json.dumps({"event": "pause" if paused else "resume"}, separators=(",", ":"))


def read_errp_samples(values: object, name: str = "ErrP") -> dict[int, float | None]:
    """``move_id -> P(error)`` (``None``: undecodable) of an ``ErrP`` stream's samples.

    Samples whose move id is not a non-negative integer (NaN, inf, 3.5) are skipped: they name
    no move. A stream without exactly the two channels of :data:`ERRP_CHANNELS` is no
    errp-irl decoder output: a :class:`ValueError` saying so (the callers make it a user
    error).
    """
    import numpy as np

    x = np.asarray(values, dtype=np.float64)
    if x.size == 0:
        return {}
    if x.ndim != 2 or x.shape[1] != len(ERRP_CHANNELS):
        n = x.shape[1] if x.ndim == 2 else 1
        raise ValueError(
            f"ErrP stream {name!r} has {n} channels, not {len(ERRP_CHANNELS)} "
            f"({', '.join(ERRP_CHANNELS)}): it is no errp-irl decoder output"
        )
    out: dict[int, float | None] = {}
    for move_id, p in x:
        if not (np.isfinite(move_id) and move_id >= 0 and float(move_id).is_integer()):
            continue
        out[int(move_id)] = float(p) if np.isfinite(p) else None
    return out
