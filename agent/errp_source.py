"""The ErrP-source interface: where the agent's ErrP feature comes from.

Two kinds of implementation exist and the IRL code cannot tell them apart:

* simulated oracles in :mod:`agent.errp_models` (the seed report's distance and trajectory
  models, with accuracy / sensitivity / specificity), and
* the live decoder in ``app`` (a move is shown to a person, sent as an LSL marker, its EEG
  epoch is decoded and P(error) comes back on the ``ErrP`` stream, matched by move id).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable


@dataclass(frozen=True, slots=True)
class Move:
    """One executed agent move.

    Parameters
    ----------
    move_id : int
        Unique id of the move within a session; markers and decoder outputs carry it.
    state : int
        Index of the state the move starts from (see :class:`agent.gridworld.GridWorld`).
    action : int
        Action index in the order left, right, up, down, final.
    next_state : int
        Index of the state the move ends in.
    """

    move_id: int
    state: int
    action: int
    next_state: int


@runtime_checkable
class ErrPSource(Protocol):
    """Anything that can say how likely a move was perceived as an error."""

    def p_error(self, move: Move) -> float | None:
        """Return P(error) in [0, 1] for an executed move.

        Oracles return 0.0 or 1.0 (after their simulated decoding noise); the live decoder
        returns the classifier's probability. ``None`` means the move could not be decoded
        (stream gap, rejected epoch, timeout): callers must handle it explicitly.
        """
        ...
