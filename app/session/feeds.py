"""EEG feeds for the decoder: new samples, recent history and stream health.

:class:`ReceiverFeed` adapts the acquisition thread of :mod:`app.acquisition`
(ring buffer, gap/loss detection, auto-resume) to what :class:`~app.session.decoding.
DecoderService` and the GUI need. The feed keeps its own read position in the receiver's
sample counter, so nothing is read twice and nothing is skipped.
"""

from __future__ import annotations

import numpy as np

from app.clock import StreamClock
from app.session.state import StreamHealth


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
        self._read = int(receiver.n_samples)

    def read_new(self) -> tuple[np.ndarray, np.ndarray]:
        """Samples since the previous call (µV, channels as rows) and their timestamps."""
        data, ts, self._read = self.receiver.get_since(self._read)
        return data, ts

    def wait(self, timeout: float) -> bool:
        """Block until samples newer than the last read arrive (``timeout`` wall seconds)."""
        buffer = self.receiver.buffer
        return buffer is not None and buffer.wait_for(self._read + 1, timeout)

    @property
    def connected(self) -> bool:
        return bool(self.receiver.connected)

    def check(self) -> None:
        """Re-raise an error of the acquisition worker."""
        self.receiver.check()

    def recent(self, seconds: float) -> tuple[np.ndarray, np.ndarray]:
        data, ts = self.receiver.get_data(seconds)
        return ts, data

    def health(self) -> StreamHealth:
        lat = self.receiver.latency()
        return StreamHealth(
            name=self.name,
            connected=self.connected,
            nominal_rate=self.sfreq,
            measured_rate=float(self.receiver.measured_rate()),
            gaps=len(self.receiver.gaps),
            lost_samples=int(self.receiver.n_missing),
            latency_ms_p50=None if lat is None else lat[0] * 1000.0,
            latency_ms_p99=None if lat is None else lat[1] * 1000.0,
        )


class BlockCapture:
    """Every EEG sample of a session block, kept in memory for calibrating on it at once.

    Reads through its own :class:`ReceiverFeed`, so it never takes samples from the decoder.
    """

    def __init__(self, feed: ReceiverFeed) -> None:
        self.feed = feed
        self._data: list[np.ndarray] = []
        self._ts: list[np.ndarray] = []

    def step(self) -> int:
        data, ts = self.feed.read_new()
        if ts.size:
            self._data.append(np.asarray(data, dtype=np.float64))
            self._ts.append(np.asarray(ts, dtype=np.float64))
        return int(ts.size)

    @property
    def n_samples(self) -> int:
        return sum(t.size for t in self._ts)

    def to_raw(self, events: list[tuple[float, str]]):
        """An MNE ``Raw`` (volts) of the block with ``events`` ``(timestamp, label)`` annotated.

        Marker times are mapped through the sample timestamps, so a gap in the stream does
        not shift the markers after it.
        """
        import mne

        from app.errors import UserError

        self.step()
        if not self._ts:
            raise UserError(f"no EEG sample was received from {self.feed.name!r}")
        data = np.concatenate(self._data, axis=1)
        ts = np.concatenate(self._ts)
        info = mne.create_info(list(self.feed.ch_names), self.feed.sfreq, "eeg")
        raw = mne.io.RawArray(data * 1e-6, info, verbose="error")
        inside = [(t, d) for t, d in events if ts[0] <= t <= ts[-1]]
        if inside:
            index = np.arange(ts.size, dtype=np.float64)
            onsets = [np.interp(t, ts, index) / self.feed.sfreq for t, _ in inside]
            raw.set_annotations(
                mne.Annotations(onsets, np.zeros(len(inside)), [d for _, d in inside])
            )
        return raw
