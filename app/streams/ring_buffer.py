"""A fixed-size, thread-safe ring buffer of multichannel samples with timestamps.

One writer (the acquisition worker) and any number of readers. Every sample ever written has
a sequence number (``0, 1, 2, ...``); :attr:`RingBuffer.n_written` is the counter of new
samples, and :meth:`RingBuffer.read_since` hands a reader everything after the last number it
saw, saying how many it missed if the buffer wrapped around in between.
"""

from __future__ import annotations

import threading

import numpy as np


class RingBuffer:
    """Last ``capacity`` samples of an ``n_channels`` stream.

    Parameters
    ----------
    n_channels : int
        Channels per sample.
    capacity : int
        Samples kept (older ones are overwritten).
    dtype : numpy dtype
        Sample type (``float32`` for EEG).
    """

    def __init__(self, n_channels: int, capacity: int, dtype: np.dtype | type = np.float32) -> None:
        if capacity < 1 or n_channels < 1:
            raise ValueError("a ring buffer needs at least one channel and one sample")
        self.n_channels = int(n_channels)
        self.capacity = int(capacity)
        self._data = np.zeros((self.capacity, self.n_channels), dtype=dtype)
        self._ts = np.zeros(self.capacity, dtype=np.float64)
        self._n = 0
        self._lock = threading.Lock()
        self.changed = threading.Condition(self._lock)

    @property
    def n_written(self) -> int:
        """Total number of samples ever written (the new-sample counter)."""
        return self._n

    def __len__(self) -> int:
        return min(self._n, self.capacity)

    def write(self, data: np.ndarray, timestamps: np.ndarray) -> None:
        """Append samples.

        Parameters
        ----------
        data : ndarray, shape (n_samples, n_channels)
        timestamps : ndarray, shape (n_samples,)
        """
        n = len(timestamps)
        if n == 0:
            return
        if data.shape != (n, self.n_channels):
            raise ValueError(f"expected ({n}, {self.n_channels}) samples, got {data.shape}")
        if n > self.capacity:  # only the newest fit
            data, timestamps = data[-self.capacity :], timestamps[-self.capacity :]
            skipped = n - self.capacity
        else:
            skipped = 0
        m = len(timestamps)
        with self._lock:
            start = (self._n + skipped) % self.capacity
            first = min(m, self.capacity - start)
            self._data[start : start + first] = data[:first]
            self._ts[start : start + first] = timestamps[:first]
            if first < m:
                self._data[: m - first] = data[first:]
                self._ts[: m - first] = timestamps[first:]
            self._n += n
            self.changed.notify_all()

    def _copy(self, begin: int, end: int) -> tuple[np.ndarray, np.ndarray]:
        """Samples with sequence numbers [begin, end) (caller holds the lock)."""
        n = end - begin
        if n <= 0:
            return np.zeros((self.n_channels, 0), self._data.dtype), np.zeros(0)
        idx = np.arange(begin, end) % self.capacity
        return self._data[idx].T.copy(), self._ts[idx].copy()

    def read_last(self, n: int | None = None) -> tuple[np.ndarray, np.ndarray]:
        """The newest ``n`` samples (all kept ones when ``None``).

        Returns
        -------
        data : ndarray, shape (n_channels, n)
        timestamps : ndarray, shape (n,)
        """
        with self._lock:
            n_keep = len(self) if n is None else min(int(n), len(self))
            return self._copy(self._n - n_keep, self._n)

    def read_since(self, count: int) -> tuple[np.ndarray, np.ndarray, int, int]:
        """Samples written after the first ``count`` ones.

        Returns
        -------
        data : ndarray, shape (n_channels, n)
        timestamps : ndarray, shape (n,)
        count : int
            New value of the counter to pass next time.
        missed : int
            Samples overwritten before this reader got them (0 when it keeps up).
        """
        with self._lock:
            oldest = self._n - len(self)
            begin = max(int(count), oldest)
            data, ts = self._copy(begin, self._n)
            return data, ts, self._n, begin - int(count)

    def wait_for(self, count: int, timeout: float) -> bool:
        """Block until :attr:`n_written` reaches ``count``; False on timeout."""
        with self.changed:
            return self.changed.wait_for(lambda: self._n >= count, timeout)
