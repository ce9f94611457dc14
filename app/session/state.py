"""The session-state snapshot: everything a view (GUI, log line) shows, as plain data.

The session owns the truth; a view only ever sees an immutable snapshot taken under the
session's lock, so drawing never blocks acquisition or decoding.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import StrEnum

import numpy as np

from agent.gridworld import GridWorld
from agent.settings import DEFAULT_THRESHOLD, StopReason
from app.config import Mode


class Status(StrEnum):
    """A session's status, in the order a session usually goes through them."""

    IDLE = "idle"
    RUNNING = "running"
    PAUSED = "paused"
    STREAM_LOST = "stream-lost"
    FINISHED = "finished"
    FAILED = "failed"


class Ending(StrEnum):
    """How a session ended (``summary.json``'s ``ending``); set once, by the session core."""

    CONVERGED = "converged"  # the IRL agent converged
    NOT_CONVERGED = "not-converged"  # the iteration budget ran out first
    STALLED = "stalled"  # the agent stopped learning
    BUDGET = "budget"  # the agent's watched-moves budget ran out
    DECODER_AT_CHANCE = "decoder-at-chance"  # the agent's own estimate: no evidence in it
    CALIBRATION_DONE = "calibration-done"  # the scripted block is complete
    STOPPED = "stopped"  # the user (Stop, window closed) or --max-moves
    TIME_LIMIT = "time-limit"  # the session's timeline limit
    INTERRUPTED = "interrupted"  # Ctrl-C / SIGTERM
    FAILED = "failed"  # an error in the session or one of its workers
    RECORDING_FAILED = "recording-failed"  # the recorder failed (disk full...)
    CALIBRATION_FAILED = "calibration-failed"  # the block could not train a usable decoder
    REPLAYED = "replayed"  # a replay went through its recording


#: The online learner's stop reasons as endings.
IRL_ENDINGS = {
    StopReason.CONVERGED: Ending.CONVERGED,
    StopReason.STALLED: Ending.STALLED,
    StopReason.BUDGET: Ending.BUDGET,
    StopReason.ITERATIONS: Ending.NOT_CONVERGED,
    StopReason.CHANCE: Ending.DECODER_AT_CHANCE,
}


@dataclass(frozen=True, slots=True)
class GridGeometry:
    """Where the grid's cells are, in the gridworld's own coordinates.

    Parameters
    ----------
    x_min, y_min : int
        Coordinates of the bottom-left cell.
    width, height : int
        Number of cells along x and y.
    start, goal : tuple of int
        ``(x, y)`` of the start and goal cells.
    """

    x_min: int = GridWorld.x_min
    y_min: int = GridWorld.y_min
    width: int = GridWorld.width
    height: int = GridWorld.height
    start: tuple[int, int] = GridWorld.start
    goal: tuple[int, int] = GridWorld.goal

    @classmethod
    def of(cls, world: GridWorld) -> GridGeometry:
        """The geometry of ``world``."""
        return cls(world.x_min, world.y_min, world.width, world.height, world.start, world.goal)


@dataclass(slots=True)
class MoveRecord:
    """Everything known about one executed move (the session core's record, and — as a copy
    in a snapshot — what a view shows).

    ``p_error`` is ``None`` until decided, and stays ``None`` for an undecoded move (``reason``
    then says why). ``truth`` is the synthetic subject's label (``True`` = perceived as error)
    when known; ``scripted_error`` the calibration script's.
    """

    move_id: int
    iteration: int
    state: int
    action: int
    next_state: int
    x: int
    y: int
    marker_time: float
    window_end: float
    deadline: float
    phase: str
    p_error: float | None = None
    reason: str | None = None
    arrival_time: float | None = None
    truth: bool | None = None
    scripted_error: bool | None = None

    @property
    def resolved(self) -> bool:
        return self.p_error is not None or self.reason is not None

    @property
    def latency_ms(self) -> float | None:
        """Window end → decision at the agent, in timeline ms (decided moves only)."""
        if self.p_error is None or self.arrival_time is None:
            return None
        return (self.arrival_time - self.window_end) * 1000.0


@dataclass(frozen=True, slots=True)
class StreamHealth:
    """Health of the EEG stream as the acquisition reports it."""

    name: str = ""
    connected: bool = False
    nominal_rate: float = 0.0
    measured_rate: float = 0.0
    gaps: int = 0
    lost_samples: int = 0
    latency_ms_p50: float | None = None
    latency_ms_p99: float | None = None


@dataclass(frozen=True)
class SessionSnapshot:
    """Immutable view of a session at one instant.

    Parameters
    ----------
    mode : Mode
    status : Status
    message : str
        Last human-readable event (``"EEG stream lost: agent paused"``...).
    time : float
        Session timeline time of the snapshot.
    grid : GridGeometry
        Grid geometry.
    demonstration : list of (x, y)
        Cells of the demonstrated trajectory, in order.
    agent : (x, y) or None
        Where the agent currently is.
    moves : list of MoveRecord
        Every executed move, oldest first (copies).
    irl_t : list of float
        IRL margin ``t`` per finished iteration.
    irl_converged : bool
        Whether the IRL agent has converged.
    eeg_times : ndarray, shape (n_times,)
        Timeline time of the scope samples (most recent last).
    eeg : ndarray, shape (n_channels, n_times)
        Scope samples in µV (a few channels, decimated for display).
    eeg_labels : list of str
        Channel labels of ``eeg``'s rows.
    health : StreamHealth
        EEG stream health.
    decision_latency_ms : list of float
        Window end → decision reaching the agent, per decided move (timeline ms).
    threshold : float
        The decoder's threshold on P(error).
    montage_check : str
        The montage check's verdict at the session's start (``""``: none ran).
    pair_posteriors : dict
        The online agent's posterior P(error | all decodings) per visited ``(x, y, action)``
        (empty for scripted moves).
    """

    mode: Mode = Mode.ONLINE
    status: Status = Status.IDLE
    message: str = ""
    time: float = 0.0
    grid: GridGeometry = field(default_factory=GridGeometry)
    demonstration: list[tuple[int, int]] = field(default_factory=list)
    agent: tuple[int, int] | None = None
    moves: list[MoveRecord] = field(default_factory=list)
    irl_t: list[float] = field(default_factory=list)
    irl_converged: bool = False
    eeg_times: np.ndarray = field(default_factory=lambda: np.zeros(0))
    eeg: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    eeg_labels: list[str] = field(default_factory=list)
    health: StreamHealth = field(default_factory=StreamHealth)
    decision_latency_ms: list[float] = field(default_factory=list)
    threshold: float = DEFAULT_THRESHOLD
    montage_check: str = ""
    pair_posteriors: dict = field(default_factory=dict)

    @property
    def decoded(self) -> int:
        """Number of moves with a decoded P(error)."""
        return sum(m.p_error is not None for m in self.moves)

    @property
    def undecoded(self) -> int:
        """Number of moves that could not be decoded."""
        return sum(m.p_error is None and m.reason is not None for m in self.moves)

    def latest_by_state_action(self) -> dict[tuple[int, int, int], float | None]:
        """Latest decision per visited ``(x, y, action)`` (``None`` if undecided)."""
        out: dict[tuple[int, int, int], float | None] = {}
        for m in self.moves:
            key = (m.x, m.y, m.action)
            if m.p_error is not None or key not in out:
                out[key] = m.p_error
        return out

    def evidence_by_state_action(self) -> dict[tuple[int, int, int], float | None]:
        """What the grid shows per visited ``(x, y, action)``: the agent's posterior
        P(error | all decodings) where it has one, else the latest decision."""
        out = self.latest_by_state_action()
        out.update(self.pair_posteriors)
        return out
