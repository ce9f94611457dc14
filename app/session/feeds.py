"""EEG feeds for the decoder: new samples, recent history and stream health.

:class:`ReceiverFeed` adapts the acquisition thread of :mod:`app.acquisition`
(ring buffer, gap/loss detection, auto-resume) to what :class:`~app.session.decoding.
DecoderService` and the GUI need. The feed keeps its own read position in the receiver's
sample counter, so nothing is read twice and nothing is skipped.
"""

from __future__ import annotations

import threading
from collections import deque

import numpy as np

from app.clock import StreamClock
from app.session.state import StreamHealth


class _Stats:
    """Measured rate and delivery latency over the last few seconds of the timeline."""

    def __init__(self, window: float = 2.0) -> None:
        self.window = window
        self._arrivals: deque[tuple[float, int, float]] = deque()
        self._lock = threading.Lock()

    def add(self, now: float, n: int, last_ts: float) -> None:
        with self._lock:
            self._arrivals.append((now, n, (now - last_ts) * 1000.0))
            while self._arrivals and self._arrivals[0][0] < now - self.window:
                self._arrivals.popleft()

    def rate(self, now: float) -> float:
        with self._lock:
            recent = [a for a in self._arrivals if a[0] >= now - self.window]
        if len(recent) < 2:
            return 0.0
        span = recent[-1][0] - recent[0][0]
        return sum(n for _, n, _ in recent[1:]) / span if span > 0 else 0.0

    def latency(self) -> tuple[float | None, float | None]:
        with self._lock:
            lat = [latency for _, _, latency in self._arrivals]
        if not lat:
            return None, None
        return float(np.percentile(lat, 50)), float(np.percentile(lat, 99))


class ReceiverFeed:
    """EEG feed over an :class:`app.acquisition.StreamReceiver`.

    Parameters
    ----------
    receiver : app.acquisition.StreamReceiver
        A started receiver of the EEG stream.
    clock : StreamClock
        Session timeline (for the measured rate and latency).
    """

    def __init__(self, receiver: object, clock: StreamClock) -> None:
        self.receiver = receiver
        self.clock = clock
        self.name = str(receiver.name)
        self.ch_names = list(receiver.ch_names)
        self.sfreq = float(receiver.sfreq)
        self._read = int(receiver.n_received)
        self._stats = _Stats()

    def read_new(self) -> tuple[np.ndarray, np.ndarray]:
        data, ts, end = self.receiver.get_since(self._read)
        self._read = end
        if ts.size:
            self._stats.add(self.clock.now(), int(ts.size), float(ts[-1]))
        return data, ts

    @property
    def connected(self) -> bool:
        return bool(self.receiver.connected)

    def recent(self, seconds: float) -> tuple[np.ndarray, np.ndarray]:
        data, ts = self.receiver.get_data(seconds)
        return ts, data

    def health(self) -> StreamHealth:
        p50, p99 = self._stats.latency()
        return StreamHealth(
            name=self.name,
            connected=self.connected,
            nominal_rate=self.sfreq,
            measured_rate=self._stats.rate(self.clock.now()),
            gaps=int(getattr(self.receiver, "n_gaps", 0)),
            lost_samples=int(getattr(self.receiver, "n_lost", 0)),
            latency_ms_p50=p50,
            latency_ms_p99=p99,
        )
