"""The session's logic, free of sleeps and of threads of its own: step it with timeline times.

The core decides when the next move is shown, matches decisions and ground truth to moves by
id, declares a move undecoded when its decision does not come in time (the one place that
decides "late"), closes IRL iterations, pauses while the EEG stream is lost and says how the
session ended. :class:`app.session.loop.SessionLoop` calls :meth:`SessionCore.tick` and
:meth:`SessionCore.deliver`; tests call them directly with made-up times.
"""

from __future__ import annotations

import math
import threading
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from agent.errp_source import Move
from agent.gridworld import GridWorld
from agent.settings import DEFAULT_THRESHOLD
from app.config import DecoderConfig, PacingConfig, SessionConfig
from app.session.planners import Planner
from app.session.state import (
    Ending,
    GridGeometry,
    Mode,
    MoveRecord,
    SessionSnapshot,
    Status,
    StreamHealth,
)
from app.streams.markers import MoveMarker
from decoder.epochs import EpochSettings
from decoder.reasons import Undecodable

#: Labels of scripted calibration moves on the labels stream.
SCRIPTED_ERROR = "scripted-error"
SCRIPTED_CORRECT = "scripted-correct"


@dataclass(frozen=True, slots=True)
class Pacing:
    """Timing of a session, in timeline seconds (defaults: those of the session config).

    Parameters
    ----------
    move_interval : float
        Time between two moves.
    window_end : float
        End of the decoder's epoch window after a move's marker (the model's ``tmax``).
    decision_timeout : float
        How long after ``window_end`` a decision may take before the move is declared
        undecodable.
    iteration_pause : float
        Pause between the last move of a rollout and the first of the next one.
    lead_in : float
        Time between the session's start and its first move (lets the causal filter settle
        and every listener, recorder included, catch up).
    expect_decisions : bool
        ``False`` when no decoder runs (a calibration block recorded for a first model):
        each move then ends at its window's end as undecoded with reason ``"no-decoder"``.

    The values are checked where they are read, :func:`app.config.validate`.
    """

    move_interval: float = PacingConfig.move_interval
    window_end: float = EpochSettings.tmax
    decision_timeout: float = DecoderConfig.decision_timeout
    iteration_pause: float = PacingConfig.iteration_pause
    lead_in: float = PacingConfig.lead_in
    expect_decisions: bool = True

    @classmethod
    def from_config(cls, config: SessionConfig, model: Any | None) -> Pacing:
        """The config's pacing with the model's epoch window (no model: the config's); the
        lead-in is at least the model's filter warm-up + :data:`LEAD_IN_MARGIN`."""
        if model is not None:
            window_end = float(model.epochs.tmax)
        else:  # the window a calibration on this block will cut
            window_end = config.decoder.calibration_settings()["epoch_settings"].tmax
        lead_in = config.pacing.lead_in
        if model is not None:
            # The first move's epoch window must start after the decoder's filter warm-up,
            # or that move is undecodable.
            from decoder.preprocessing import warmup_seconds

            warm = warmup_seconds(model.filter) - float(model.epochs.tmin)
            lead_in = max(lead_in, warm + LEAD_IN_MARGIN)
        return cls(
            move_interval=config.pacing.move_interval,
            window_end=window_end,
            decision_timeout=config.decoder.decision_timeout,
            iteration_pause=config.pacing.iteration_pause,
            lead_in=lead_in,
            expect_decisions=model is not None,
        )


#: Seconds the online lead-in keeps beyond the decoder's filter warm-up.
LEAD_IN_MARGIN = 0.5


@dataclass
class _Rollout:
    pairs: list[tuple[int, int]]
    index: int = 0
    move_ids: list[int] = field(default_factory=list)
    observed: int = 0  # moves handed to the planner, in rollout order


class SessionCore:
    """Closed-loop session logic, stepped by one thread (the loop's), never sleeping.

    ``lock`` guards its state against a view reading it from another thread (the GUI's
    snapshot, Pause); it is let go while a move is shown, because showing a move may wait
    for the participant window's frame, drawn by the thread that may be waiting for it.

    Parameters
    ----------
    world : GridWorld
        The gridworld.
    planner : Planner
        Where moves come from (calibration script or online IRL).
    pacing : Pacing
        Timing.
    send_move : callable, optional
        ``send_move(marker) -> float`` shows the move (sends its marker) and returns the
        marker's timestamp on the timeline (:meth:`bind` sets it later).
    mode : str
        ``"calibration"`` or ``"online"`` (also the markers' ``phase``).
    demonstration : list of (state, action)
        Demonstrated pairs (drawn by the GUI).
    log : callable, optional
        ``log(event_dict)`` receives every event (moves, decisions, iterations, status).
    first_move_id : int
        Id of the first move (a later session of the same run continues the numbering).
    send_label : callable, optional
        ``send_label(text, timestamp)`` publishes a scripted move's label
        (``"scripted-error"`` / ``"scripted-correct"``) at its marker's timestamp, so a
        person's calibration recording carries its class labels.
    max_moves : int, optional
        Stop (as with :meth:`stop`: pending decisions still come in) after this many moves.
    threshold : float
        The decoder's threshold on P(error) (drawn by the GUI).
    """

    def __init__(
        self,
        world: GridWorld,
        planner: Planner,
        pacing: Pacing,
        send_move: Callable[[MoveMarker], float] | None = None,
        *,
        mode: Mode = Mode.ONLINE,
        demonstration: list[tuple[int, int]] | None = None,
        log: Callable[[dict[str, Any]], None] | None = None,
        first_move_id: int = 0,
        send_label: Callable[[str, float], None] | None = None,
        max_moves: int | None = None,
        threshold: float = DEFAULT_THRESHOLD,
    ) -> None:
        self.world = world
        self.planner = planner
        self.pacing = pacing
        self.mode = mode
        self._send = send_move
        self._send_label = send_label
        self.max_moves = max_moves
        self.threshold = float(threshold)
        self._log = log or (lambda event: None)
        self.demonstration = list(demonstration or [])
        self.moves: dict[int, MoveRecord] = {}
        self.iterations: list[dict[str, Any]] = []
        self.irl_t: list[float] = []
        self.status = Status.IDLE
        self.message = ""
        self.lock = threading.RLock()
        self._rollout: _Rollout | None = None
        self._next_move_time = math.inf
        self._user_paused = False
        self._stream_ok = True
        self._stopping = False
        self._stop_reason = Ending.STOPPED
        self._next_id = int(first_move_id)
        self._iteration = 0
        self._agent_xy: tuple[int, int] | None = None
        self._pending_truth: dict[int, bool] = {}
        self.ending: Ending | None = None
        self._now = 0.0
        self.started_at: float | None = None
        self.finished_at: float | None = None
        self.pauses: list[dict[str, Any]] = []
        self._last_window_end = -math.inf
        #: The montage check's verdict at the start (``""``: none ran).
        self.montage_check = ""
        #: Called with the core and the time when an IRL iteration closed, before the next
        #: rollout is
        #: planned (co-adaptation: :mod:`app.session.coadaptation`); a returned record is
        #: logged as a ``refit`` event and kept in :attr:`refits`.
        self.after_iteration: Callable[[SessionCore, float], dict[str, Any] | None] | None = None
        self.refits: list[dict[str, Any]] = []

    def bind(
        self,
        send_move: Callable[[MoveMarker], float],
        send_label: Callable[[str, float], None] | None = None,
    ) -> None:
        """Say where moves (and scripted labels) go: the session loop's outlets."""
        self._send = send_move
        if send_label is not None:
            self._send_label = send_label

    def release(self) -> None:
        """Drop the callables into the loop, outlets and log (after the session ended), so a
        finished core kept for its records does not keep the session's LSL outlets alive."""
        with self.lock:
            self._send = None
            self._send_label = None
            self._log = lambda event: None

    # -- control -----------------------------------------------------------------------------
    def start(self, now: float) -> None:
        """Begin the session: the first move is shown at ``now``."""
        with self.lock:
            if self.status != Status.IDLE:
                return
            self.started_at = now
            self._set_status(now, Status.RUNNING, f"{self.mode} session started")
            self._next_move_time = now + self.pacing.lead_in

    def pause(self, now: float, paused: bool = True) -> None:
        """Pause (or resume) showing moves at the user's request."""
        with self.lock:
            self._user_paused = paused
            if self.status in (Status.FINISHED, Status.FAILED, Status.IDLE):
                return
            if paused:
                self._set_status(now, Status.PAUSED, "paused by the user")
            elif self._stream_ok:
                self._resume(now, "resumed by the user")

    def stop(self, now: float, reason: Ending = Ending.STOPPED) -> None:
        """Stop showing moves; pending moves still get their decision or time out."""
        with self.lock:
            if not self._stopping:
                self._stopping = True
                self._stop_reason = reason
                self._log({"event": "stop", "time": now, "reason": reason})

    def abort(self, now: float, reason: Ending = Ending.STOPPED) -> None:
        """End now as ``reason``: moves still waiting for a decision are counted as undecoded
        with it."""
        with self.lock:
            for rec in self.moves.values():
                if not rec.resolved:
                    self._resolve(rec, None, reason, now)
            self._finish(now, f"session ended ({reason})", reason)

    def end_as(self, now: float, ending: Ending, failure: str | None = None) -> None:
        """End as ``ending`` for a cause outside the core (an error in a worker, a signal, the
        recording): with :meth:`abort` the only way ``ending`` is set from outside.

        ``failure``: what went wrong; the status becomes ``failed`` with it as the message.
        """
        with self.lock:
            self.abort(now, ending)
            self.ending = ending
            if failure is not None:
                self.status = Status.FAILED
                self.message = failure

    @property
    def finished(self) -> bool:
        return self.status in (Status.FINISHED, Status.FAILED)

    @property
    def next_move_id(self) -> int:
        """Id the next move would get."""
        return self._next_id

    # -- inputs ------------------------------------------------------------------------------
    def set_stream_state(self, now: float, ok: bool, message: str = "") -> None:
        """Tell the core whether the EEG stream is flowing; a lost stream pauses the agent."""
        with self.lock:
            if ok == self._stream_ok:
                return
            self._stream_ok = ok
            if self.finished or self.status == Status.IDLE:
                return
            if not ok:
                self.pauses.append({"lost_at": now, "resumed_at": None, "message": message})
                self._set_status(
                    now, Status.STREAM_LOST, f"{message or 'EEG stream lost'}: agent paused"
                )
            else:
                if self.pauses and self.pauses[-1]["resumed_at"] is None:
                    self.pauses[-1]["resumed_at"] = now
                if self._user_paused:
                    self._set_status(
                        now, Status.PAUSED, "EEG stream back; still paused by the user"
                    )
                else:
                    self._resume(now, "EEG stream back: agent resumed")

    def deliver(
        self, move_id: int, p_error: float | None, arrival_time: float, reason: str | None = None
    ) -> bool:
        """A decision reached the agent. Returns ``False`` for an unknown or repeated id."""
        with self.lock:
            rec = self.moves.get(int(move_id))
            if rec is None or rec.resolved:
                self._log({"event": "stray-decision", "move": int(move_id), "time": arrival_time})
                return False
            if p_error is not None and not math.isfinite(p_error):
                p_error = None
            if p_error is None:
                reason = reason or (
                    Undecodable.STREAM_LOST if not self._stream_ok else Undecodable.UNDECODABLE
                )
            self._resolve(rec, p_error, reason, arrival_time)
            return True

    def add_truth(self, move_id: int, is_error: bool) -> None:
        """Ground truth from the synthetic subject for move ``move_id`` (matched by id)."""
        with self.lock:
            rec = self.moves.get(int(move_id))
            if rec is not None:
                rec.truth = bool(is_error)
            else:
                self._pending_truth[int(move_id)] = bool(is_error)  # its move is not shown yet

    # -- the clock ---------------------------------------------------------------------------
    def tick(self, now: float) -> None:
        """Advance to timeline time ``now``: time out late decisions, show due moves."""
        with self.lock:
            self._now = now
            if self.finished or self.status == Status.IDLE:
                return
            for rec in self.moves.values():
                if rec.resolved:
                    continue
                if not self.pacing.expect_decisions and now >= rec.window_end:
                    self._resolve(rec, None, Undecodable.NO_DECODER, now)
                elif now >= rec.deadline:
                    reason = Undecodable.STREAM_LOST if not self._stream_ok else Undecodable.TIMEOUT
                    self._resolve(rec, None, reason, now)
            if self._stopping:
                if all(r.resolved for r in self.moves.values()):
                    reason = self._stop_reason
                    self._finish(now, f"session ended ({reason})", reason)
                return
            if self.status != Status.RUNNING:
                return
            if self._rollout is not None and self._rollout.index >= len(self._rollout.pairs):
                if not all(self.moves[i].resolved for i in self._rollout.move_ids):
                    return  # the iteration closes when its last decision arrives
                self._close_iteration(now)
            if self._rollout is None:
                pairs = self.planner.next_rollout()
                for record in self.planner.iterations_without_moves():
                    self._log_iteration(now, record)
                if pairs is None:
                    self._finish(now, self._finish_message(), self._natural_ending())
                    return
                self._iteration += 1
                self._rollout = _Rollout(pairs)
                self._place(now, pairs)
                self._next_move_time = max(self._next_move_time, now)
            if now >= self._next_move_time and self._rollout.index < len(self._rollout.pairs):
                self._show_next(now)

    def upcoming_state(self) -> int | None:
        """State the next move starts from (``None``: no rollout under way or none left).

        The participant display puts the agent there before the move (a placement).
        """
        with self.lock:
            ro = self._rollout
            if ro is None or ro.index >= len(ro.pairs):
                return None
            return int(ro.pairs[ro.index][0])

    def quiet(self, now: float) -> bool:
        """No shown move's epoch window is open at ``now`` (the display may change freely)."""
        return now >= self._last_window_end

    def next_event_time(self) -> float:
        """Earliest timeline time at which :meth:`tick` has something to do."""
        with self.lock:
            due = "deadline" if self.pacing.expect_decisions else "window_end"
            times = [getattr(r, due) for r in self.moves.values() if not r.resolved]
            if self.status == Status.RUNNING and not self._stopping:
                times.append(self._next_move_time)
            return min(times) if times else math.inf

    def pending_window_ends(self) -> list[float]:
        """Window ends of the moves still waiting for a decision (when one can come)."""
        with self.lock:
            return [r.window_end for r in self.moves.values() if not r.resolved]

    # -- internals ---------------------------------------------------------------------------
    def _place(self, now: float, pairs: list[tuple[int, int]]) -> None:
        """Put the agent on the rollout's first cell when the planner says it starts there.

        A placement is not a move: no id, no marker, nothing to decode (the online learner
        may start a rollout anywhere on its planned path, see :mod:`agent.online`).
        """
        start = self.planner.start_state
        if start is None or not pairs or self.world.coords(pairs[0][0]) == self._agent_xy:
            return
        self._agent_xy = self.world.coords(pairs[0][0])
        x, y = self._agent_xy
        self._log({"event": "placement", "iteration": self._iteration, "time": now, "x": x, "y": y})

    def _show_next(self, now: float) -> None:
        ro = self._rollout
        assert ro is not None
        state, action = ro.pairs[ro.index]
        ro.index += 1
        next_state = int(self.world.next_state[state, action])
        x, y = self.world.coords(state)
        move_id = self._next_id
        self._next_id += 1
        marker = MoveMarker(move_id, state, action, x, y, phase=self.mode)
        # Showing a move may wait for its frame on the participant's screen (the GUI thread),
        # which may itself be waiting for this lock (a snapshot, Pause): not while holding it.
        self.lock.release()
        try:
            t0 = float(self._send(marker))
        finally:
            self.lock.acquire()
        rec = MoveRecord(
            move_id=move_id,
            iteration=self._iteration,
            state=state,
            action=action,
            next_state=next_state,
            x=x,
            y=y,
            marker_time=t0,
            window_end=t0 + self.pacing.window_end,
            deadline=t0 + self.pacing.window_end + self.pacing.decision_timeout,
            phase=self.mode,
        )
        rec.scripted_error = self.planner.scripted_error(state, action)
        if rec.scripted_error is not None and self._send_label is not None:
            label = SCRIPTED_ERROR if rec.scripted_error else SCRIPTED_CORRECT
            self._send_label(label, t0)
        self.moves[move_id] = rec
        self._last_window_end = rec.window_end
        ro.move_ids.append(move_id)
        self._agent_xy = self.world.coords(next_state)
        last = ro.index >= len(ro.pairs)
        self._next_move_time = t0 + self.pacing.move_interval
        if last:
            self._next_move_time += self.pacing.iteration_pause
        if move_id in self._pending_truth:
            rec.truth = self._pending_truth.pop(move_id)
        if self.max_moves is not None and len(self.moves) >= self.max_moves:
            self._stopping = True
        self._log(
            {
                "event": "move",
                "move": move_id,
                "iteration": self._iteration,
                "time": t0,
                "state": state,
                "action": action,
                "next_state": next_state,
                "x": x,
                "y": y,
                "phase": self.mode,
                "scripted_error": rec.scripted_error,
            }
        )

    def _resolve(self, rec: MoveRecord, p: float | None, reason: str | None, now: float) -> None:
        rec.p_error = p
        rec.reason = None if p is not None else (reason or Undecodable.UNDECODABLE)
        rec.arrival_time = now
        self._observe_in_order()
        self._log(
            {
                "event": "decision",
                "move": rec.move_id,
                "time": now,
                "p_error": p,
                "reason": rec.reason,
                "latency_ms": rec.latency_ms,
            }
        )

    def _observe_in_order(self) -> None:
        # The agent is told about its rollout's moves in the order they were shown, even
        # when a timeout resolves an earlier move after a later one was decided.
        ro = self._rollout
        if ro is None:
            return
        while ro.observed < len(ro.move_ids):
            rec = self.moves[ro.move_ids[ro.observed]]
            if not rec.resolved:
                break
            self.planner.observe(rec.state, rec.action, rec.p_error)
            ro.observed += 1

    def _close_iteration(self, now: float) -> None:
        record = self.planner.end_iteration()
        self._rollout = None
        if record is None:
            return
        self._log_iteration(now, record)
        if self.after_iteration is not None:
            # A refit takes a second or more: a view's snapshot (the GUI) must not wait for
            # it. Only this thread changes the core, and no rollout is under way.
            self.lock.release()
            try:
                refit = self.after_iteration(self, now)
            finally:
                self.lock.acquire()
            if refit is not None:
                self.refits.append(refit)
                self._log({"event": "refit", "time": now, **refit})

    def _log_iteration(self, now: float, record: dict[str, Any]) -> None:
        """Log one of the learner's iterations (with or without watched moves)."""
        record = {"event": "iteration", "time": now, **record}
        self.iterations.append(record)
        t = record.get("t")
        if t is not None:
            self.irl_t.append(float(t))
        self._log(record)
        sens, spec = record.get("sensitivity"), record.get("specificity")
        belief = "" if sens is None else f"; decoder estimate {sens:.2f}/{spec:.2f} (sens/spec)"
        self.message = f"IRL iteration {len(self.iterations)}: t = {t}{belief}"

    def _finish_message(self) -> str:
        if self.mode == Mode.CALIBRATION:
            n = len(self.moves)
            return f"calibration block done: {n} move{'' if n == 1 else 's'}"
        if self.planner.converged:
            return f"IRL converged after {len(self.iterations)} iterations"
        why = self.planner.stop_reason
        why = f" ({why})" if why else ""
        return f"IRL stopped{why} after {len(self.iterations)} iterations without converging"

    def _natural_ending(self) -> Ending:
        if self.planner.converged:
            return Ending.CONVERGED
        default = Ending.CALIBRATION_DONE if self.mode == Mode.CALIBRATION else None
        return self.planner.stop_reason or default or Ending.NOT_CONVERGED

    def _finish(self, now: float, message: str, ending: Ending) -> None:
        if self.finished:
            return
        self.ending = ending
        self.finished_at = now
        self._set_status(now, Status.FINISHED, message)

    def _resume(self, now: float, message: str) -> None:
        self._set_status(now, Status.RUNNING, message)
        self._next_move_time = max(self._next_move_time, now + self.pacing.move_interval)

    def _set_status(self, now: float, status: Status, message: str) -> None:
        self.status = status
        self.message = message
        self._log({"event": "status", "time": now, "status": status, "message": message})

    # -- views -------------------------------------------------------------------------------
    def records(self) -> list[MoveRecord]:
        """Copies of every move record, in id order."""
        with self.lock:
            return [replace(r) for r in self.moves.values()]

    def as_moves(self) -> list[Move]:
        """Executed moves in the agent package's terms."""
        with self.lock:
            return [Move(r.move_id, r.state, r.action, r.next_state) for r in self.moves.values()]

    def snapshot(
        self,
        *,
        eeg_times: np.ndarray | None = None,
        eeg: np.ndarray | None = None,
        eeg_labels: list[str] | None = None,
        health: StreamHealth | None = None,
    ) -> SessionSnapshot:
        """An immutable view for the GUI."""
        w = self.world
        with self.lock:
            moves = [replace(r) for r in self.moves.values()]
            lat = [r.latency_ms for r in self.moves.values() if r.latency_ms is not None]
            demo = [w.coords(s) for s, _ in self.demonstration]
            return SessionSnapshot(
                mode=self.mode,
                status=self.status,
                message=self.message,
                time=self._now,
                grid=GridGeometry.of(w),
                demonstration=demo,
                agent=self._agent_xy,
                moves=moves,
                irl_t=list(self.irl_t),
                irl_converged=self.planner.converged,
                eeg_times=np.zeros(0) if eeg_times is None else eeg_times,
                eeg=np.zeros((0, 0)) if eeg is None else eeg,
                eeg_labels=list(eeg_labels or []),
                health=health or StreamHealth(),
                decision_latency_ms=lat,
                threshold=self.threshold,
                montage_check=self.montage_check,
                pair_posteriors=self.planner.posteriors(),
            )
