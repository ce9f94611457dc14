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

from app.streams.markers import MoveMarker, format_break, format_placement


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
        Index into :data:`agent.gridworld.ACTIONS`.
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

    #: Where the display shows the agent now (``None``: nowhere yet).
    agent_cell: tuple[int, int] | None
    #: Changes shown without a presented frame (window hidden or minimised): not frame-locked.
    missed: int

    def use_clock(self, now: Callable[[], float]) -> None:
        """Read presentation times from this clock (the session timeline)."""
        ...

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

    agent_cell = None
    missed = 0  # nothing to present, nothing missed

    def __init__(self, now: Callable[[], float]) -> None:
        self._now = now

    def use_clock(self, now: Callable[[], float]) -> None:
        self._now = now

    def show_move(self, move: DisplayMove) -> float:
        return self._now()

    def show_pause(self, paused: bool) -> float:
        return self._now()


class ParticipantLink:
    """The session's side of the participant display: display first, marker second.

    :meth:`present` is what the session loop calls to show a move: it returns the move's
    marker time, ``presented + offset_ms / 1000``, where ``presented`` is what the port reports
    for the move's first frame; the core paces the move's epoch window from that stamp.
    :meth:`update` (every step) puts the agent on the next rollout's first cell once the
    last epoch window has closed (a placement: drawn distinctly, never decoded) and shows the
    break screen while the operator pauses; both are marked on the moves stream.

    Parameters
    ----------
    port : ParticipantPort
        The participant display (:class:`NoDisplay` without one).
    publish : callable
        ``publish(text, timestamp)`` pushes a placement or break marker on the moves stream
        (the loop publishes the moves themselves).
    coords : callable
        ``coords(state) -> (x, y)`` of the gridworld.
    next_state : callable
        ``next_state(state, action) -> state`` of the gridworld.
    offset_ms : float
        The setup's static display offset (light on screen minus frame swap).
    start : (x, y), optional
        Where the display shows the agent before the first move.
    """

    def __init__(
        self,
        port: ParticipantPort,
        publish: Callable[[str, float], None],
        coords: Callable[[int], tuple[int, int]],
        next_state: Callable[[int, int], int],
        offset_ms: float = 0.0,
        start: tuple[int, int] | None = None,
    ) -> None:
        self.port = port
        self._publish = publish
        self._coords = coords
        self._next_state = next_state
        self.offset = float(offset_ms) / 1000.0
        self.shown_at: tuple[int, int] | None = start
        #: ``(move_id, presented, marker timestamp)`` per move, for the summary and tests.
        self.presented: list[tuple[int, float, float]] = []
        self.placements = 0
        self.breaks: list[tuple[bool, float]] = []
        self.paused = False

    def present(self, marker: MoveMarker) -> float:
        """Show ``marker``'s move; return its marker time (first frame + offset)."""
        if self.shown_at is not None and self.shown_at != (marker.x, marker.y):
            self.place(marker.state)  # nobody said: the participant must not have to guess
        if self.paused:
            self.pause(False)
        nx, ny = self._coords(self._next_state(marker.state, marker.action))
        move = DisplayMove(marker.move_id, marker.x, marker.y, nx, ny, marker.action)
        presented = float(self.port.show_move(move))
        stamp = presented + self.offset
        self.presented.append((marker.move_id, presented, stamp))
        self.shown_at = (nx, ny)
        return stamp

    def update(self, core, now: float) -> None:
        """Between moves: placements and breaks, never inside an open epoch window.

        ``core`` is the :class:`~app.session.core.SessionCore` (``status``, ``quiet(now)``,
        ``upcoming_state()``).
        """
        if not core.quiet(now):
            return
        want_pause = core.status == "paused"
        if want_pause != self.paused and (want_pause or core.status == "running"):
            self.pause(want_pause)
        if not self.paused:
            state = core.upcoming_state()
            if state is not None:
                self.place(state)

    def place(self, state: int) -> float | None:
        """Put the agent on ``state`` (a rollout's start) if it is not there already."""
        x, y = self._coords(state)
        if self.shown_at == (x, y):
            return None
        here = self.shown_at or (x, y)
        move = DisplayMove(-1, here[0], here[1], x, y, 4, placement=True)
        stamp = float(self.port.show_move(move)) + self.offset
        self._publish(format_placement(state, x, y), stamp)
        self.shown_at = (x, y)
        self.placements += 1
        return stamp

    def summary(self) -> dict:
        """What ``summary.json`` says about the display."""
        presented = [p for _, p, _ in self.presented]
        return {
            "frame_locked_moves": len(presented),
            "offset_ms": self.offset * 1000.0,
            "missed_frames": int(self.port.missed),
            "placements": self.placements,
            "breaks": sum(1 for paused, _ in self.breaks if paused),
        }

    def pause(self, paused: bool) -> float:
        """Show or end the break screen and mark it."""
        stamp = float(self.port.show_pause(paused)) + self.offset
        self._publish(format_break(paused), stamp)
        self.paused = paused
        self.breaks.append((paused, stamp))
        return stamp
