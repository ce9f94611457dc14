"""The real-time runner: drives :class:`~app.session.core.SessionCore` from LSL streams.

One thread (the caller's, or :meth:`SessionRunner.start_thread`) ticks the core on the
session timeline, waits on the ErrP inlet between events (woken by each decision's arrival,
so latency is not a polling period), forwards the synthetic subject's truth markers and the
EEG stream's health, and writes every event to the agent log.
"""

from __future__ import annotations

import contextlib
import json
import logging
import threading
import time
from pathlib import Path
from typing import IO, Any

import numpy as np
import pylsl

from app.clock import StreamClock
from app.markers import ERROR_LABEL, MARKER_TYPE
from app.session.core import SessionCore
from app.session.decoding import DecoderService, EEGFeed
from app.session.feeds import BlockCapture
from app.session.live_source import LiveErrPSource, SyncedInlet
from app.session.state import SessionSnapshot

logger = logging.getLogger(__name__)

#: Agent events also published on the ``{prefix}-agent`` stream (and so recorded).
_PUBLISHED = ("iteration", "status", "stop", "decoder-start")


class EventLog:
    """JSON-lines agent log, flushed per line so a crash loses nothing already logged."""

    def __init__(self, path: Path | None, source: LiveErrPSource | None = None) -> None:
        self._file: IO[str] | None = path.open("w", encoding="utf-8") if path else None
        self._source = source
        self._lock = threading.Lock()
        self.lines = 0

    def __call__(self, event: dict[str, Any]) -> None:
        line = json.dumps(event, separators=(",", ":"), default=_jsonable)
        # Moves and decisions come from the runner, decoder-start from the decoder thread.
        with self._lock:
            if self._file is not None:
                self._file.write(line + "\n")
                self._file.flush()
            self.lines += 1
            if self._source is not None and event.get("event") in _PUBLISHED:
                self._source.publish_event(event)
        if event.get("event") == "status":
            # Said where a headless run's operator sees it, too (the window shows it anyway).
            level = logging.WARNING if event.get("status") == "stream-lost" else logging.INFO
            logger.log(level, "session %s: %s", event.get("status"), event.get("message"))

    def close(self) -> None:
        with self._lock:
            if self._file is not None:
                self._file.close()
                self._file = None


def _jsonable(value: Any) -> Any:
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    return str(value)


def open_truth_inlet(name: str, timeout: float) -> SyncedInlet | None:
    """The synthetic subject's truth stream, or ``None`` (a person has none)."""
    found = [
        s
        for s in pylsl.resolve_byprop("name", name, minimum=1, timeout=timeout)
        if s.type() == MARKER_TYPE
    ]
    if not found:
        return None
    return SyncedInlet(found[0], timeout)


class SessionRunner:
    """Runs a session core in real time (on the possibly accelerated timeline).

    Parameters
    ----------
    core : SessionCore
        The session logic; its ``send_move`` should be ``source.send``.
    source : LiveErrPSource
        Moves out, decisions in.
    clock : StreamClock
        Session timeline.
    decoder : DecoderService, optional
        The in-process decoder (its errors are re-raised here). ``None`` when the decoder
        runs elsewhere or not at all (a first calibration block).
    feed : EEGFeed, optional
        The EEG stream: its loss pauses the agent; it feeds the scope and the health line.
        Defaults to the decoder's feed.
    truth : SyncedInlet, optional
        The synthetic subject's ground-truth markers.
    capture : BlockCapture, optional
        Keeps the block's EEG in memory (calibration on it right after the block).
    scope_channels : list of str
        Channels shown in the GUI's scope.
    """

    def __init__(
        self,
        core: SessionCore,
        source: LiveErrPSource,
        clock: StreamClock,
        *,
        decoder: DecoderService | None = None,
        feed: EEGFeed | None = None,
        truth: SyncedInlet | None = None,
        capture: BlockCapture | None = None,
        scope_channels: tuple[str, ...] = ("Fz", "FCz", "Cz", "CPz", "Pz", "Oz"),
        scope_seconds: float = 5.0,
    ) -> None:
        self.core = core
        self.source = source
        self.clock = clock
        self.decoder = decoder
        self.truth = truth
        self.capture = capture
        self.scope_seconds = scope_seconds
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.error: BaseException | None = None
        self.wall_started: float | None = None
        self.wall_finished: float | None = None
        if feed is None and decoder is not None:
            feed = decoder.feed
        self.feed = feed
        names = list(feed.ch_names) if feed is not None else []
        self._scope_rows = [names.index(c) for c in scope_channels if c in names][:6]
        self._scope_labels = [names[i] for i in self._scope_rows]

    # -- control (any thread) ----------------------------------------------------------------
    def pause(self, paused: bool) -> None:
        self.core.pause(self.clock.now(), paused)

    def request_stop(self) -> None:
        """Stop showing moves; the run ends when pending decisions are in."""
        self.core.stop(self.clock.now())

    def abort(self) -> None:
        """End the run at once."""
        self._stop.set()

    # -- the loop ----------------------------------------------------------------------------
    def run(self, max_timeline_seconds: float | None = None) -> None:
        """Run until the session finishes (blocking)."""
        self.wall_started = time.perf_counter()
        core = self.core
        core.start(self.clock.now())
        deadline = (
            self.clock.now() + max_timeline_seconds if max_timeline_seconds is not None else None
        )
        try:
            while not core.finished:
                if self._stop.is_set():
                    core.abort(self.clock.now(), "stopped")
                    break
                now = self.clock.now()
                if deadline is not None and now > deadline:
                    core.abort(now, "session time limit")
                    break
                if self.decoder is not None:
                    self.decoder.check()
                if self.feed is not None:
                    core.set_stream_state(
                        now, self.feed.connected, f"EEG stream {self.feed.name!r} lost"
                    )
                core.tick(now)
                self._forward_truth()
                if self.capture is not None:
                    self.capture.step()
                wait = core.next_event_time() - self.clock.now()
                wall = min(max(self.clock.to_wall_seconds(wait), 0.0), 0.02)
                for d in self.source.wait(wall):
                    reason = self.decoder.reason_for(d.move_id) if self.decoder else None
                    core.deliver(d.move_id, d.p_error, d.arrival, reason)
            # Ground truth of the last moves may still be in flight.
            end = time.perf_counter() + 0.2
            while time.perf_counter() < end:
                if not self._forward_truth():
                    time.sleep(0.01)
        except BaseException as exc:
            self.error = exc
            core.abort(self.clock.now(), "failed")
            core.status = "failed"
            core.message = f"session failed: {exc}"
            raise
        finally:
            self.wall_finished = time.perf_counter()

    def _forward_truth(self) -> int:
        if self.truth is None:
            return 0
        labels, stamps = self.truth.pull_chunk()
        for label, t in zip(labels, stamps, strict=True):
            self.core.add_truth(float(t), label[0] == ERROR_LABEL)
        return len(labels)

    def start_thread(self, max_timeline_seconds: float | None = None) -> threading.Thread:
        """Run in a background thread (the GUI keeps the main thread)."""

        def target() -> None:
            # An error is kept in self.error, shown by the GUI and re-raised by join().
            with contextlib.suppress(BaseException):
                self.run(max_timeline_seconds)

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
        """Whether the background thread is still running the session."""
        return self._thread is not None and self._thread.is_alive()

    @property
    def wall_seconds(self) -> float | None:
        if self.wall_started is None or self.wall_finished is None:
            return None
        return self.wall_finished - self.wall_started

    # -- the view ----------------------------------------------------------------------------
    def snapshot(self) -> SessionSnapshot:
        """What the GUI draws (cheap: a copy of the core's state and the scope's last seconds)."""
        feed = self.feed
        if feed is None:
            return self.core.snapshot()
        ts, data = feed.recent(self.scope_seconds)
        eeg = np.zeros((0, 0))
        if ts.size and self._scope_rows:
            step = max(1, int(feed.sfreq // 128))  # ~128 Hz is plenty for a scope
            ts = ts[::step]
            eeg = data[self._scope_rows, ::step]
            eeg = eeg - np.median(eeg, axis=1, keepdims=True)
        else:
            ts = np.zeros(0)
        health = feed.health()
        return self.core.snapshot(
            eeg_times=ts, eeg=eeg, eeg_labels=self._scope_labels, health=health
        )
