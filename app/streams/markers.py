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

ACTIONS = ("left", "right", "up", "down", "final")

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


def parse_move(text: str) -> MoveMarker | None:
    """Parse a move marker; return ``None`` if ``text`` is not one."""
    try:
        d = json.loads(text)
        return MoveMarker(
            move_id=int(d["move"]),
            state=int(d["state"]),
            action=ACTIONS.index(d["action"]),
            x=int(d["x"]),
            y=int(d["y"]),
            phase=str(d.get("phase", "online")),
        )
    except (ValueError, KeyError, TypeError):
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
