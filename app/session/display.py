"""What the session tells the participant's display, and what the display answers.

The session never imports the GUI. It talks to whatever shows the participant the task
through a :class:`ParticipantPort`: ``show_move(move)`` returns the timeline time at which
the first frame showing the move was presented, and the session stamps the move's marker
with that time plus the setup's static display offset (``display.offset_ms``, measured once
with a photodiode by ``errp-irl check-display``). :class:`NoDisplay` is the port of a session
without a participant window: it answers "now", which is what every marker was stamped with
before there was a participant display.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol

from app.markers import MoveMarker


@dataclass(frozen=True, slots=True)
class DisplayMove:
    """One change of what the participant sees.

    Parameters
    ----------
    move_id : int
        The move's id (``-1`` for a placement, which is not a move).
    x, y : int
        Cell the agent leaves.
    next_x, next_y : int
        Cell the agent is in once the move is shown.
    action : int
        Index into :data:`app.markers.ACTIONS`.
    placement : bool
        The agent is *put* at ``(next_x, next_y)`` (a rollout starting elsewhere): drawn
        distinctly and never decoded.
    """

    move_id: int
    x: int
    y: int
    next_x: int
    next_y: int
    action: int
    placement: bool = False


class ParticipantPort(Protocol):
    """What the session needs from a participant display (any thread may call it)."""

    def show_move(self, move: DisplayMove) -> float:
        """Show ``move``; return the timeline time its first frame was presented."""
        ...

    def show_pause(self, paused: bool) -> float:
        """Show (or take down) the break screen; return the frame's presentation time."""
        ...


class NoDisplay:
    """The port of a session without a participant window: every change is "now".

    Parameters
    ----------
    now : callable
        The session timeline's clock.
    """

    def __init__(self, now: Callable[[], float]) -> None:
        self._now = now

    def show_move(self, move: DisplayMove) -> float:
        return self._now()

    def show_pause(self, paused: bool) -> float:
        return self._now()


class FrameLockedSender:
    """``send_move`` for :class:`~app.session.core.SessionCore`: display first, marker second.

    The marker of a move is stamped ``presented + offset_ms / 1000``, where ``presented`` is
    what the display port reports for the move's first frame. The core paces the move's epoch
    window from the returned stamp.

    Parameters
    ----------
    port : ParticipantPort
        The participant display.
    publish : callable
        ``publish(marker, timestamp)`` pushes the marker (the moves outlet).
    next_cell : callable
        ``next_cell(state, action) -> (x, y)``: where the agent is after the move.
    offset_ms : float
        The setup's static display offset (light on screen minus frame swap).
    """

    def __init__(
        self,
        port: ParticipantPort,
        publish: Callable[[MoveMarker, float], None],
        next_cell: Callable[[int, int], tuple[int, int]],
        offset_ms: float = 0.0,
    ) -> None:
        self.port = port
        self._publish = publish
        self._next_cell = next_cell
        self.offset = float(offset_ms) / 1000.0
        #: ``(move_id, presented, marker timestamp)`` per move, for the summary and tests.
        self.presented: list[tuple[int, float, float]] = []

    def __call__(self, marker: MoveMarker) -> float:
        nx, ny = self._next_cell(marker.state, marker.action)
        move = DisplayMove(marker.move_id, marker.x, marker.y, nx, ny, marker.action)
        presented = float(self.port.show_move(move))
        stamp = presented + self.offset
        self._publish(marker, stamp)
        self.presented.append((marker.move_id, presented, stamp))
        return stamp
