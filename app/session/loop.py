"""One step of a closed-loop session, by method calls: no thread, no sleep, no LSL inside.

:meth:`SessionLoop.step` (``now`` on the session timeline)::

    EEG source ──read(now)──> decisions.push ──poll(now)──> core.deliver
                                                               │
    truth source ──poll()──> core.add_truth                    v
                                              core.tick(now) ──> next move ──> outlets
                                                                    │          (LSL, if any)
                                                                    ├─> decisions.show
                                                                    └─> watchers (the
                                                                        simulated subject)

Whoever owns the clock calls ``step``: :class:`app.session.runner.SessionRunner` on the real
(or accelerated) clock with LSL at the edges, :func:`run_offline` on a simulated clock at CPU
speed (``errp-irl simulate --task closed-loop``, the closed-loop tests), and the replay of a
recording (:mod:`app.session.replay`). They share this one code path by construction.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from app.session.ports import (
    DecisionPort,
    EEGSource,
    LoopCore,
    PortDecision,
    SessionOutlets,
    TruthSource,
)
from app.session.state import Ending
from app.streams.markers import MoveMarker


class SessionLoop:
    """Joins an EEG source, a decision port, the session core and the outlets.

    Parameters
    ----------
    core : LoopCore
        The session logic (or the replay's recorded moves).
    eeg : EEGSource, optional
        New EEG samples each step (``None``: no EEG, decisions come from elsewhere).
    decisions : DecisionPort
        Where P(error) comes from: the in-process decoder, a decoder in another process
        (its ``ErrP`` stream), or none (a first calibration block).
    outlets : SessionOutlets, optional
        The session's LSL outlets (moves, labels, ErrP, agent events); ``None`` offline.
    truth : TruthSource, optional
        Ground truth per move id (the synthetic subject).
    watchers : sequence of callable
        ``watcher(marker, timestamp)`` for each shown move (the in-process subject sees it).
    capture : callable, optional
        ``capture(data, timestamps)`` receives every EEG chunk (a calibration block kept in
        memory, :class:`app.session.capture.BlockCapture`).
    presenter : app.session.display.ParticipantLink, optional
        The participant display: a move's marker time is its first frame's presentation
        time plus the display offset; placements and breaks are shown between moves.
    """

    def __init__(
        self,
        core: LoopCore,
        *,
        eeg: EEGSource | None,
        decisions: DecisionPort,
        outlets: SessionOutlets | None = None,
        truth: TruthSource | None = None,
        watchers: Sequence[Callable[[MoveMarker, float], None]] = (),
        capture: Callable[[np.ndarray, np.ndarray], None] | None = None,
        presenter: Any | None = None,
    ) -> None:
        self.core = core
        self.eeg = eeg
        self.decisions = decisions
        self.outlets = outlets
        self.truth = truth
        self.watchers = list(watchers)
        self.capture = capture
        self.presenter = presenter
        self.now = -math.inf
        self.steps = 0
        self._held: list[PortDecision] = []  # decided before their window's end
        core.bind(self._show_move, self._show_label)

    def step(self, now: float) -> None:
        """Advance the closed loop to timeline time ``now``."""
        self.now = float(now)
        self.steps += 1
        core = self.core
        if self.eeg is not None:
            data, ts = self.eeg.read(now)
            if ts.size:
                self.decisions.push(data, ts)
                if self.capture is not None:
                    self.capture(data, ts)
            # A stalled source (no sample for a second: a frozen amplifier app) pauses the
            # agent like a lost one: a move shown then would be watched for nothing.
            message = f"EEG stream {self.eeg.name!r} {self.eeg.state}"
            core.set_stream_state(now, self.eeg.flowing, message)
        self._held += self.decisions.poll(now)
        due = [d for d in self._held if d.not_before <= now]
        self._held = [d for d in self._held if d.not_before > now]
        for d in due:
            if core.deliver(d.move_id, d.p_error, now, d.reason) and self.outlets is not None:
                self.outlets.publish_decision(d.move_id, d.p_error, now)
        if self.truth is not None:
            for move_id, is_error in self.truth.poll():
                core.add_truth(move_id, is_error)
                self.decisions.add_truth(move_id, is_error, now)  # the decoder's drift check
        core.tick(now)
        if self.presenter is not None:
            self.presenter.update(core, now)

    def next_event_time(self) -> float:
        """Timeline time of the next thing to do: a move due, a deadline, or the first sample
        after a pending window's end (a decision can be taken then)."""
        t = min([float(self.core.next_event_time()), *(d.not_before for d in self._held)])
        if self.eeg is not None:
            # A window's last sample is due one period after its end; while a decision is
            # still missing after that, look again every sample period.
            period = 1.0 / self.eeg.sfreq
            for end in self.core.pending_window_ends():
                t = min(t, max(end + period, self.now + period))
        return t

    # -- what the core shows -----------------------------------------------------------
    def _show_move(self, marker: MoveMarker, timestamp: float | None = None) -> float:
        # A move is shown at the step's time (a replay shows recorded moves at their time).
        t = self.now if timestamp is None else float(timestamp)
        if timestamp is None and self.presenter is not None:
            t = self.presenter.present(marker)  # its first frame's time + the display offset
        if self.outlets is not None:
            self.outlets.publish_move(marker, t)
        self.decisions.show(marker.move_id, t)
        for watch in self.watchers:
            watch(marker, t)
        return t

    def _show_label(self, text: str, timestamp: float) -> None:
        if self.outlets is not None:
            self.outlets.publish_label(text, timestamp)


def run_offline(
    loop: SessionLoop,
    *,
    start: float = 0.0,
    max_step: float = 0.5,
    max_timeline_seconds: float = 36_000.0,
) -> float:
    """Drive ``loop`` on a simulated clock until its core finishes; return the end time.

    The clock jumps from one event to the next (a move due, the sample that completes a
    window, a deadline), at most ``max_step`` timeline seconds at a time: a decision reaches
    the agent one sample period after its window's end, as fast as the samples allow, and a
    timeline hour of session runs in seconds. No waiting, no wall clock: the same seed gives
    the same run.
    """
    core = loop.core
    now = float(start)
    core.start(now)
    end = now + max_timeline_seconds
    while not core.finished:
        if now > end:
            core.abort(now, Ending.TIME_LIMIT)
            break
        loop.step(now)
        now = min(max(loop.next_event_time(), now + 1e-6), now + max_step)
    return now
