"""The real-time runner: steps a :class:`~app.session.loop.SessionLoop` on the session clock.

One thread (the caller's, or :meth:`SessionRunner.start_thread` when the GUI keeps the main
thread) repeats: check every worker (acquisition, recorder, subject) and surface its error,
step the loop at ``clock.now()``, then wait for the next EEG chunk or the core's next event
(at most 20 ms of wall clock). The session has ONE stop path, :meth:`SessionRunner.stop`
(``reason``), callable from any thread or a signal handler; every ending — converged, budget,
stopped, interrupted, failed, recording-failed — leaves
the core finished with its ``ending`` (the core owns it), so the caller can write
``summary.json`` saying how it ended.
"""

from __future__ import annotations

import contextlib
import logging
import threading
import time
from collections.abc import Sequence
from typing import Any

import numpy as np

from app import signals
from app.errors import UserError
from app.session.loop import SessionLoop
from app.session.ports import RealTimeEEG
from app.session.state import Ending, SessionSnapshot
from app.streams.clock import StreamClock

logger = logging.getLogger(__name__)

#: What a session does when its recording fails: end at once, or pause until stopped.
RECORDING_FAILURE = ("stop", "pause")


class RecordingFailed(UserError):
    """The session's recorder died (disk full, unwritable file...): one line for the user."""


class SessionRunner:
    """Runs a session loop in real time (on the possibly accelerated timeline).

    Parameters
    ----------
    loop : SessionLoop
        The closed loop.
    clock : StreamClock
        Session timeline.
    eeg : RealTimeEEG, optional
        The loop's EEG source as the runner needs it: waited on between steps, shown in the
        scope (``None``: no EEG, the runner sleeps).
    workers : sequence of (str, object)
        ``(kind, obj)`` whose ``obj.check()`` is called every step; an error ends the
        session as ``"recording-failed"`` when ``kind == "recording"``, else ``"failed"``.
    max_timeline_seconds : float, optional
        End the session (``"time-limit"``) after this long.
    scope_channels : sequence of str
        Channels shown in the GUI's scope.
    """

    def __init__(
        self,
        loop: SessionLoop,
        clock: StreamClock,
        eeg: RealTimeEEG | None = None,
        *,
        workers: Sequence[tuple[str, Any]] = (),
        max_timeline_seconds: float | None = None,
        scope_channels: Sequence[str] = ("Fz", "FCz", "Cz", "CPz", "Pz", "Oz"),
        scope_seconds: float = 5.0,
        on_recording_failure: str = "stop",
    ) -> None:
        if on_recording_failure not in RECORDING_FAILURE:
            raise UserError(f"on_recording_failure must be one of {', '.join(RECORDING_FAILURE)}")
        self.on_recording_failure = on_recording_failure
        self.recording_error: str | None = None
        self.failed_at_move: int | None = None  # the last move shown when the recording failed
        self.loop = loop
        self.core = loop.core
        self.clock = clock
        self.workers = list(workers)
        self.max_timeline_seconds = max_timeline_seconds
        self.scope_seconds = scope_seconds
        self.error: BaseException | None = None
        self.wall_started: float | None = None
        self.wall_finished: float | None = None
        self._stop_request: tuple[str, bool] | None = None
        self._thread: threading.Thread | None = None
        self._active = False
        self.eeg = eeg
        names = list(eeg.ch_names) if eeg is not None else []
        self._scope_rows = [names.index(c) for c in scope_channels if c in names][:6]
        self._scope_labels = [names[i] for i in self._scope_rows]

    # -- the one stop path (any thread, a signal handler) -------------------------------
    def stop(self, reason: Ending = Ending.STOPPED, *, drain: bool | None = None) -> None:
        """End the session for ``reason`` (``"stopped"``, ``"interrupted"``...).

        ``drain`` (default: only for ``"stopped"``) lets the decisions of moves already
        shown come in (≤ window end + decision timeout); otherwise they are counted as
        undecoded with ``reason`` at the next step, within one step (≤ 20 ms wall).
        """
        if drain is None:
            drain = reason == Ending.STOPPED
        if self._stop_request is None or not drain:
            self._stop_request = (reason, drain)

    def pause(self, paused: bool) -> None:
        self.core.pause(self.clock.now(), paused)

    # -- the loop ----------------------------------------------------------------------
    def run(self) -> None:
        """Run until the session ends (blocking); re-raises what ended it abnormally."""
        self.wall_started = time.perf_counter()
        core, loop, clock = self.core, self.loop, self.clock
        self._active = True
        core.start(clock.now())
        deadline = None
        if self.max_timeline_seconds is not None:
            deadline = clock.now() + self.max_timeline_seconds
        try:
            while not core.finished:
                now = clock.now()
                request = self._stop_request
                if request is not None:
                    reason, drain = request
                    if drain:
                        core.stop(now, reason)
                    else:
                        core.abort(now, reason)
                        break
                if deadline is not None and now > deadline:
                    core.abort(now, Ending.TIME_LIMIT)
                    break
                if signals.requested() is not None and self._stop_request is None:
                    self.stop(Ending.INTERRUPTED)  # Ctrl-C / SIGTERM: app.signals (deferred)
                    continue
                self._check_workers()
                loop.step(now)
                wait = loop.next_event_time() - clock.now()
                wall = min(max(clock.to_wall_seconds(wait), 0.0), 0.02)
                if self.eeg is not None:
                    self.eeg.wait(wall)
                else:
                    time.sleep(wall)
            if self.recording_error is not None:  # paused on it, then stopped
                core.end_as(clock.now(), Ending.RECORDING_FAILED)
        except KeyboardInterrupt as exc:
            self._end_abnormally(Ending.INTERRUPTED, exc)
            raise
        except RecordingFailed as exc:
            self._end_abnormally(Ending.RECORDING_FAILED, exc)
            raise
        except BaseException as exc:
            self._end_abnormally(Ending.FAILED, exc)
            raise
        finally:
            self._active = False
            self.wall_finished = time.perf_counter()

    def _check_workers(self) -> None:
        for kind, worker in self.workers:
            if kind == "recording" and self.recording_error is not None:
                continue  # failed already: the session is paused on it
            try:
                worker.check()
            except Exception as exc:
                if kind != "recording":
                    raise
                self._recording_failed(exc)

    def _recording_failed(self, exc: Exception) -> None:
        """Stop (or pause, by config) at once, saying at which move it happened."""
        records = self.core.records()
        self.failed_at_move = records[-1].move_id if records else None
        at = f"at move {self.failed_at_move}" if records else "before the first move"
        self.recording_error = (
            f"recording failed {at}: {exc} — the recording so far stays readable; free disk "
            "space or record elsewhere (--out)"
        )
        if self.on_recording_failure == "stop":
            raise RecordingFailed(self.recording_error) from exc
        now = self.clock.now()
        self.core.pause(now, True)
        self.core.message = f"{self.recording_error}; session paused: stop it when ready"
        logger.warning("session paused: %s", self.recording_error)

    def _end_abnormally(self, ending: Ending, exc: BaseException) -> None:
        self.error = exc
        failure = None if ending == Ending.INTERRUPTED else f"session {ending}: {exc}"
        self.core.end_as(self.clock.now(), ending, failure)

    @property
    def ending(self) -> Ending | None:
        """How the session ended (the core's word; ``None`` while it runs)."""
        return self.core.ending

    def start_thread(self) -> threading.Thread:
        """Run in a background thread (the GUI keeps the main thread)."""

        def target() -> None:
            # An error is kept in self.error, shown by the GUI and re-raised by join().
            with contextlib.suppress(BaseException):
                self.run()

        self._active = True
        self._thread = threading.Thread(target=target, name="errp-session", daemon=True)
        self._thread.start()
        return self._thread

    def join(self, timeout: float | None = None) -> None:
        if self._thread is not None:
            self._thread.join(timeout)
        if self.error is not None:
            raise self.error

    @property
    def running(self) -> bool:
        """Whether the session is running (in this thread or a background one)."""
        if self._thread is not None:
            return self._thread.is_alive()
        return self._active

    @property
    def wall_seconds(self) -> float | None:
        if self.wall_started is None or self.wall_finished is None:
            return None
        return self.wall_finished - self.wall_started

    # -- the view ----------------------------------------------------------------------
    def snapshot(self) -> SessionSnapshot:
        """What the GUI draws (cheap: a copy of the core's state and the scope's last seconds)."""
        eeg = self.eeg
        if eeg is None:
            return self.core.snapshot()
        ts, data = eeg.recent(self.scope_seconds)
        scope = np.zeros((0, 0))
        if ts.size and self._scope_rows:
            step = max(1, int(eeg.sfreq // 128))  # ~128 Hz is plenty for a scope
            ts = ts[::step]
            scope = data[self._scope_rows, ::step]
            scope = scope - np.median(scope, axis=1, keepdims=True)
        else:
            ts = np.zeros(0)
        return self.core.snapshot(
            eeg_times=ts, eeg=scope, eeg_labels=self._scope_labels, health=eeg.health()
        )
