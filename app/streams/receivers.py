"""LSL acquisition: one worker thread per inlet, a ring buffer, loss and gap detection.

Shape of the API (after mne-lsl's ``Stream``)::

    with StreamReceiver(name="errp-irl-synth", bufsize=10.0) as eeg:
        eeg.wait_for_samples(512, timeout=5.0)
        data, ts = eeg.get_data(winsize=1.0)        # (n_channels, n) µV, (n,) seconds
        data, ts = eeg.read_new()                   # everything since the last read_new()
        eeg.check()                                 # re-raise a worker error here
        for event in eeg.events():                  # "lost", "resumed", "gap", "stalled"...
            ...

* Timestamps are corrected to the local clock and dejittered by liblsl (``proc_clocksync |
  proc_dejitter | proc_monotonize``).
* Dropped samples: when an index channel is named (``index_channel="sample_index"``) every
  jump of the counter is a gap with its exact size; otherwise a timestamp step larger than
  ``gap_factor`` sample periods is.
* A jump of the source's time base (its clock set back or forward while samples keep
  coming) ends the acquisition with one line (:class:`TimeBaseJump`): liblsl's monotonic
  order holds the stamps of a backward jump still, its dejittering bends a forward jump into
  stamps ahead of this clock, and markers stamped on this clock would match no EEG (every
  decision timing out) or the wrong EEG.
* Stream loss: the inlet is opened without liblsl's silent recovery, so the worker sees
  the loss at once, tells the caller (status, event, ``on_event`` callback), re-resolves the
  stream by source_id/name until it comes back, and marks the gap between the last sample
  before and the first after.
* An exception in the worker ends it, is kept, and is re-raised by :meth:`check`,
  :meth:`get_data`, :meth:`read_new` and :meth:`disconnect` — never swallowed.

:class:`MarkerReceiver` has the same life cycle for string streams (markers).
"""

from __future__ import annotations

import queue
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import pylsl

from app.errors import UserError
from app.streams.clock import StreamClock
from app.streams.info import StreamDescription
from app.streams.inlet import CLOCKSYNC, Inlet, InletEvent
from app.streams.ring_buffer import RingBuffer
from app.streams.worker import Worker

#: Seconds a source's time base may move against its samples before it is a clock jump: stamps
#: standing still for this long of samples (a backward jump, held by liblsl's monotonic
#: order), or this far ahead of the local clock (a forward jump). Dejittered stamps never
#: stand still and are never ahead by more than jitter and chunking (tens of ms); an ErrP
#: epoch misplaced by this much would miss its peak.
TIME_JUMP_SECONDS = 0.25

#: Values of :attr:`StreamReceiver.status`.
STATUSES = ("disconnected", "connected", "stalled", "lost", "stopped", "failed")


@dataclass(frozen=True, slots=True)
class Gap:
    """Missing samples between two received ones.

    Attributes
    ----------
    start, stop : float
        Timestamps of the last sample before and the first sample after the gap.
    n_missing : int
        Samples missing (exact with an index channel, estimated from time otherwise).
    reason : str
        ``"dropped"`` (samples missing inside a connection) or ``"stream lost"``.
    """

    start: float
    stop: float
    n_missing: int
    reason: str


class TimeBaseJump(UserError):
    """The source's time stamps jumped (its clock was set back or forward): no EEG after it
    lines up with the markers any more."""


@dataclass(frozen=True, slots=True)
class StreamEvent:
    """Something the caller should know about, stamped with the local LSL clock."""

    time: float
    kind: str  # "connected", "lost", "resumed", "stalled", "gap", "failed", "stopped"
    message: str
    gap: Gap | None = None


class _InletWorker:
    """An :class:`~app.streams.inlet.Inlet` pulled by a :class:`~app.streams.worker.Worker`;
    subclasses store what they pull."""

    numeric = True

    def __init__(
        self,
        name: str | None,
        stype: str | None,
        source_id: str | None,
        timeout: float,
        stall_timeout: float,
        on_event: Callable[[StreamEvent], None] | None,
        clock: StreamClock | None,
    ) -> None:
        self.query = {"name": name, "stype": stype, "source_id": source_id}
        self.timeout = timeout
        self.stall_timeout = stall_timeout
        self.on_event = on_event
        self.clock = clock or StreamClock()
        self.dejitter = False
        self.info: StreamDescription | None = None
        self.status = "disconnected"
        self.inlet: Inlet | None = None
        self._worker: Worker | None = None
        self._events: queue.SimpleQueue[StreamEvent] = queue.SimpleQueue()
        self.connected_event = threading.Event()
        self._last_data = 0.0

    # -- life cycle --------------------------------------------------------------------
    def connect(self):
        """Resolve the stream (UserError when absent), open it, start the worker."""
        if self._worker is not None:
            raise RuntimeError("already connected")
        flags = CLOCKSYNC | (pylsl.proc_dejitter if self.dejitter else 0)
        inlet = Inlet(
            **self.query,
            timeout=self.timeout,
            max_buflen=30,
            processing=flags,
            on_event=self._on_inlet_event,
        )
        inlet.open()
        try:
            assert inlet.description is not None
            self.info = inlet.description
            self._setup(self.info)
        except BaseException:
            inlet.close()
            raise
        self.inlet = inlet
        self._set_status("connected", f"connected to {self.info.name!r}")
        self._last_data = time.monotonic()
        self._worker = Worker(
            f"acquisition of {self.info.name!r}", self._step, on_error=self._failed
        ).start()
        return self

    def disconnect(self) -> None:
        """Stop the worker, close the inlet, re-raise a worker error."""
        if self._worker is not None:
            self._worker.stop()
        if self.inlet is not None:
            self.inlet.close()
        if self.status != "failed":
            self._set_status("stopped", "acquisition stopped")
        self.check()

    def __enter__(self):
        return self.connect()

    def __exit__(self, *exc: object) -> None:
        self.disconnect()

    @property
    def connected(self) -> bool:
        """True while samples can flow (connected or merely stalled)."""
        return self.status in ("connected", "stalled")

    @property
    def name(self) -> str:
        """Name of the resolved stream."""
        return self.info.name if self.info is not None else str(self.query["name"])

    @property
    def n_losses(self) -> int:
        """How often the stream was lost."""
        return self.inlet.n_losses if self.inlet is not None else 0

    def check(self) -> None:
        """Re-raise in the caller the exception that ended the worker, if any."""
        if self._worker is not None:
            self._worker.check()

    def events(self) -> list[StreamEvent]:
        """Drain the events that happened since the last call."""
        out = []
        while True:
            try:
                out.append(self._events.get_nowait())
            except queue.Empty:
                return out

    # -- internals ---------------------------------------------------------------------
    def _set_status(self, status: str, message: str, gap: Gap | None = None, kind=None) -> None:
        self.status = status
        if status in ("connected", "stalled"):
            self.connected_event.set()
        else:
            self.connected_event.clear()
        self._emit(StreamEvent(pylsl.local_clock(), kind or status, message, gap))

    def _emit(self, event: StreamEvent) -> None:
        self._events.put(event)
        if self.on_event is not None:
            self.on_event(event)

    def _on_inlet_event(self, event: InletEvent) -> None:
        if event.kind == "lost":
            self._set_status("lost", event.message)
        elif event.kind == "resumed":
            self._on_resume()
            self._last_data = time.monotonic()
            self._set_status("connected", event.message, kind="resumed")

    def _failed(self, exc: BaseException) -> None:
        self._set_status("failed", f"acquisition worker failed: {exc}")

    def _step(self) -> None:
        assert self.inlet is not None
        got = self._pull(self.inlet)
        now = time.monotonic()
        if got:
            self._last_data = now
            if self.status == "stalled":
                self._set_status("connected", "samples flow again")
        elif self.status == "connected" and now - self._last_data > self.stall_timeout:
            self._set_status(
                "stalled", f"no sample from {self.name!r} for {self.stall_timeout:g} s"
            )

    # subclass hooks
    def _setup(self, info: StreamDescription) -> None:
        raise NotImplementedError

    def _pull(self, inlet: Inlet) -> int:
        raise NotImplementedError

    def _on_resume(self) -> None:
        pass


class StreamReceiver(_InletWorker):
    """Acquire a numeric LSL stream (EEG) into a ring buffer, in a worker thread.

    Parameters
    ----------
    name, stype, source_id : str | None
        Which stream (any combination; ``stype`` defaults to ``"EEG"``).
    bufsize : float
        Seconds kept in the ring buffer (at the nominal rate; 10 s of 1 kHz when the rate
        is irregular).
    timeout : float
        Seconds to wait for the stream at :meth:`connect` before a :class:`UserError`.
    stall_timeout : float
        Seconds without samples before the status becomes ``"stalled"``.
    index_channel : str | None
        Label of a sample-counter channel: gaps are then counted exactly.
    gap_factor : float
        Without an index channel, a timestamp step above this many sample periods is a gap.
    dejitter : bool
        Let liblsl smooth the timestamps of a regular stream (``proc_dejitter``). Its
        smoothing spreads a jump over many samples, so with dejittering a dropped-sample
        gap is only seen through an index channel; turn it off for sources that stamp
        every sample exactly.
    on_event : callable | None
        Called from the worker thread with every :class:`StreamEvent` (keep it short).
    clock : StreamClock | None
        Timeline the source stamps with, for latency figures (real time by default).
    """

    def __init__(
        self,
        name: str | None = None,
        stype: str | None = "EEG",
        source_id: str | None = None,
        *,
        bufsize: float = 10.0,
        timeout: float = 5.0,
        stall_timeout: float = 1.0,
        index_channel: str | None = None,
        gap_factor: float = 3.0,
        dejitter: bool = True,
        on_event: Callable[[StreamEvent], None] | None = None,
        clock: StreamClock | None = None,
    ) -> None:
        super().__init__(name, stype, source_id, timeout, stall_timeout, on_event, clock)
        self.dejitter = dejitter
        if not bufsize > 0:
            raise UserError(f"ring buffer length must be > 0 seconds, got {bufsize}")
        self.bufsize = float(bufsize)
        self.index_channel = index_channel
        self.gap_factor = gap_factor
        self.gaps: list[Gap] = []
        self.n_missing = 0
        self.buffer: RingBuffer | None = None
        self.ch_names: list[str] = []
        self.units: list[str] = []
        self.ch_types: list[str] = []
        self.sfreq = 0.0
        self._read_count = 0
        self._last_ts: float | None = None
        self._last_index: float | None = None
        self._index_col: int | None = None
        self._gap_pending = False
        self._latency = np.full(2048, np.nan)
        self._n_latency = 0
        self._rate_window: list[tuple[float, int]] = []
        self._still = 0  # samples in a row whose stamp did not advance

    def _setup(self, info: StreamDescription) -> None:
        if info.channel_format == "string":
            raise UserError(f"{info.name!r} is a string stream: use MarkerReceiver for markers")
        if info.n_channels == 0:
            raise UserError(f"{info.name!r} has no channels: is it the amplifier's EEG stream?")
        self.ch_names = list(info.ch_names)
        self.units = list(info.units)
        self.ch_types = list(info.ch_types)
        self.sfreq = float(info.sfreq)
        rate = self.sfreq if self.sfreq > 0 else 1000.0
        self.buffer = RingBuffer(len(self.ch_names), max(1, round(self.bufsize * rate)))
        self._chunk = max(32, int(rate * 0.1))
        if self.index_channel is not None:
            if self.index_channel not in self.ch_names:
                raise UserError(f"index channel {self.index_channel!r} is not in {info.name!r}")
            self._index_col = self.ch_names.index(self.index_channel)

    @property
    def n_channels(self) -> int:
        """Channels of the stream."""
        return len(self.ch_names)

    @property
    def n_new_samples(self) -> int:
        """Samples received since the last :meth:`read_new`."""
        return (self.buffer.n_written if self.buffer else 0) - self._read_count

    @property
    def n_samples(self) -> int:
        """Samples received since :meth:`connect` (the new-sample counter)."""
        return self.buffer.n_written if self.buffer else 0

    def _pull(self, inlet: Inlet) -> int:
        data, ts = inlet.pull(timeout=0.05, max_samples=self._chunk, min_samples=1)
        n = len(ts)
        if n == 0:
            return 0
        arrived = self.clock.now()
        self._check_time_base(ts, arrived)
        self._detect_gaps(data, ts)
        assert self.buffer is not None
        self.buffer.write(data, ts)
        self._latency[self._n_latency % len(self._latency)] = arrived - ts[-1]
        self._n_latency += 1
        return n

    def _check_time_base(self, ts: np.ndarray, arrived: float) -> None:
        """Raise :class:`TimeBaseJump` when the stamps stand still or run ahead of the clock."""
        if not self.sfreq > 0:
            return
        ahead = float(ts[-1]) - arrived
        if ahead > TIME_JUMP_SECONDS:
            raise TimeBaseJump(
                f"the time stamps of {self.name!r} jumped forward: its samples are stamped "
                f"{ahead:.1f} s ahead of this computer's clock (the source's clock was set "
                "forward?); the EEG no longer lines up with the moves: restart the source "
                "and the session"
            )
        prev = None if self._gap_pending else self._last_ts  # a new connection: a new base
        stamps = ts if prev is None else np.concatenate([[prev], ts])
        if prev is None:
            self._still = 0
        moved = np.flatnonzero(np.diff(stamps) > 0.5 / self.sfreq)
        if moved.size:
            self._still = stamps.size - 2 - int(moved[-1])
        else:
            self._still += stamps.size - 1
        if self._still > TIME_JUMP_SECONDS * self.sfreq:
            raise TimeBaseJump(
                f"the time stamps of {self.name!r} jumped back: {self._still / self.sfreq:.1f} s "
                "of its samples came without their time stamps advancing (the source's clock "
                "was set back?); the EEG no longer lines up with the moves: restart the source "
                "and the session"
            )

    def _detect_gaps(self, data: np.ndarray, ts: np.ndarray) -> None:
        prev_ts = self._last_ts
        if self._gap_pending and prev_ts is not None:
            # across a loss the source may have restarted its counter: measure the gap in
            # time, and compare counters only within the new connection
            missing = round((ts[0] - prev_ts) * self.sfreq) - 1 if self.sfreq else 0
            self._add_gap(Gap(float(prev_ts), float(ts[0]), max(missing, 0), "stream lost"))
            self._last_index = None
            prev_ts = None
        self._gap_pending = False
        if self._index_col is not None:
            idx = data[:, self._index_col].astype(np.float64)
            seq = idx if self._last_index is None else np.concatenate([[self._last_index], idx])
            stamps = ts if prev_ts is None else np.concatenate([[prev_ts], ts])
            steps = np.diff(seq)
            for k in np.flatnonzero(steps != 1):
                missing = int(steps[k] - 1)
                if missing > 0:
                    self._add_gap(Gap(float(stamps[k]), float(stamps[k + 1]), missing, "dropped"))
            self._last_index = float(idx[-1])
        elif self.sfreq > 0:
            stamps = ts if prev_ts is None else np.concatenate([[prev_ts], ts])
            dt = np.diff(stamps) * self.sfreq
            for k in np.flatnonzero(dt > self.gap_factor):
                gap = Gap(float(stamps[k]), float(stamps[k + 1]), round(dt[k]) - 1, "dropped")
                self._add_gap(gap)
        self._last_ts = float(ts[-1])

    def _add_gap(self, gap: Gap) -> None:
        self.gaps.append(gap)
        self.n_missing += gap.n_missing
        self._emit(
            StreamEvent(
                pylsl.local_clock(),
                "gap",
                f"{gap.n_missing} samples missing in {self.name!r} ({gap.reason}) "
                f"between t={gap.start:.3f} and t={gap.stop:.3f}",
                gap,
            )
        )

    def _on_resume(self) -> None:
        self._gap_pending = True

    # -- reading -----------------------------------------------------------------------
    def get_data(self, winsize: float | None = None) -> tuple[np.ndarray, np.ndarray]:
        """The newest ``winsize`` seconds (everything buffered when ``None``).

        Returns
        -------
        data : ndarray, shape (n_channels, n_samples)
            In the stream's units (µV for this project's EEG).
        timestamps : ndarray, shape (n_samples,)
            Local-clock seconds, clock-corrected and dejittered.
        """
        self.check()
        if self.buffer is None:
            raise RuntimeError("connect() the receiver first")
        n = None if winsize is None else round(winsize * (self.sfreq or 1000.0))
        return self.buffer.read_last(n)

    def get_since(self, count: int) -> tuple[np.ndarray, np.ndarray, int]:
        """Samples received after the first ``count`` ones: ``(data, timestamps, count)``.

        Pass the returned count next time. Samples that the ring buffer overwrote before
        they were read are skipped (make ``bufsize`` larger than the read period).
        """
        self.check()
        if self.buffer is None:
            raise RuntimeError("connect() the receiver first")
        data, ts, new_count, _ = self.buffer.read_since(count)
        return data, ts, new_count

    def read_new(self) -> tuple[np.ndarray, np.ndarray]:
        """Samples since the previous call: ``(data (n_channels, n), timestamps (n,))``."""
        data, ts, self._read_count = self.get_since(self._read_count)
        return data, ts

    def wait_for_samples(self, n: int, timeout: float) -> bool:
        """Block until ``n`` samples were received since connect; False on timeout."""
        if self.buffer is None:
            raise RuntimeError("connect() the receiver first")
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            self.check()
            if self.buffer.wait_for(n, min(0.1, max(0.0, deadline - time.monotonic()))):
                return True
        return self.buffer.n_written >= n

    def latency(self) -> tuple[float, float] | None:
        """Median and 99th percentile (seconds) of sample age when it reached the buffer.

        Measured per chunk for its newest sample, over the last 2048 chunks; ``None`` before
        the first chunk.
        """
        lat = self._latency[~np.isnan(self._latency)]
        if lat.size == 0:
            return None
        return float(np.median(lat)), float(np.percentile(lat, 99))

    def measured_rate(self, seconds: float = 2.0) -> float:
        """Effective sampling rate over the newest ``seconds`` of timestamps."""
        if self.buffer is None:
            return 0.0
        _, ts = self.buffer.read_last(int(seconds * (self.sfreq or 1000.0)))
        if len(ts) < 2 or ts[-1] <= ts[0]:
            return 0.0
        return (len(ts) - 1) / (ts[-1] - ts[0])


class MarkerReceiver(_InletWorker):
    """Acquire a string stream (markers) in a worker thread; same life cycle as
    :class:`StreamReceiver`.

    Markers are kept in arrival order as ``(timestamp, text)``; :meth:`read_new` returns
    those since the previous call, :meth:`get_since` those after a count.
    """

    def __init__(
        self,
        name: str | None = None,
        stype: str | None = "Markers",
        source_id: str | None = None,
        *,
        timeout: float = 5.0,
        on_event: Callable[[StreamEvent], None] | None = None,
        clock: StreamClock | None = None,
        max_markers: int = 100_000,
    ) -> None:
        # markers are irregular: silence is normal, so never "stalled"
        super().__init__(name, stype, source_id, timeout, np.inf, on_event, clock)
        self.max_markers = max_markers
        self._markers: list[tuple[float, str]] = []
        self._n_dropped = 0
        self._lock = threading.Condition()
        self._read_count = 0

    def _setup(self, info: StreamDescription) -> None:
        if info.channel_format != "string":
            raise UserError(f"{info.name!r} is numeric: use StreamReceiver for it")

    def _pull(self, inlet: Inlet) -> int:
        texts, ts = inlet.pull(timeout=0.05, max_samples=256, min_samples=1)
        if not len(ts):
            return 0
        with self._lock:
            self._markers.extend((float(t), str(s[0])) for s, t in zip(texts, ts, strict=True))
            excess = len(self._markers) - self.max_markers
            if excess > 0:
                del self._markers[:excess]
                self._n_dropped += excess
            self._lock.notify_all()
        return len(ts)

    @property
    def n_markers(self) -> int:
        """Markers received since :meth:`connect`."""
        return self._n_dropped + len(self._markers)

    def get_since(self, count: int) -> tuple[list[tuple[float, str]], int]:
        """Markers after the first ``count`` ones, and the new count."""
        self.check()
        with self._lock:
            begin = max(0, int(count) - self._n_dropped)
            return list(self._markers[begin:]), self.n_markers

    def read_new(self) -> list[tuple[float, str]]:
        """Markers since the previous call, as ``(timestamp, text)``."""
        out, self._read_count = self.get_since(self._read_count)
        return out

    def wait_for_markers(self, n: int, timeout: float) -> bool:
        """Block until ``n`` markers were received since connect; False on timeout."""
        deadline = time.monotonic() + timeout
        with self._lock:
            while self.n_markers < n:
                self.check()
                left = deadline - time.monotonic()
                if left <= 0:
                    return False
                self._lock.wait(min(0.1, left))
        return True
