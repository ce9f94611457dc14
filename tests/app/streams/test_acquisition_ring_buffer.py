"""The ring buffer alone: wrap-around, counters, readers that fall behind."""

from __future__ import annotations

import threading

import numpy as np
import pytest

from app.streams.ring_buffer import RingBuffer


def _chunk(start: int, n: int, n_ch: int = 3) -> tuple[np.ndarray, np.ndarray]:
    idx = np.arange(start, start + n, dtype=np.float32)
    return np.repeat(idx[:, None], n_ch, axis=1), idx.astype(float) / 100


def test_wraps_and_keeps_newest():
    buf = RingBuffer(3, 10)
    for start, n in [(0, 4), (4, 4), (8, 5)]:
        buf.write(*_chunk(start, n))
    assert buf.n_written == 13 and len(buf) == 10
    data, ts = buf.read_last()
    np.testing.assert_array_equal(data[0], np.arange(3, 13))
    np.testing.assert_allclose(ts, np.arange(3, 13) / 100)
    data, _ = buf.read_last(2)
    np.testing.assert_array_equal(data[:, -1], [12, 12, 12])


def test_chunk_larger_than_capacity():
    buf = RingBuffer(3, 5)
    buf.write(*_chunk(0, 12))
    data, _ = buf.read_last()
    np.testing.assert_array_equal(data[1], np.arange(7, 12))
    buf.write(*_chunk(12, 2))
    np.testing.assert_array_equal(buf.read_last()[0][2], np.arange(9, 14))


def test_read_since_reports_missed_samples():
    buf = RingBuffer(3, 8)
    buf.write(*_chunk(0, 5))
    data, _, count, missed = buf.read_since(0)
    assert (data.shape, count, missed) == ((3, 5), 5, 0)
    buf.write(*_chunk(5, 10))  # reader falls behind by 2
    data, _, count, missed = buf.read_since(count)
    np.testing.assert_array_equal(data[0], np.arange(7, 15))
    assert (count, missed) == (15, 2)
    data, _, count, missed = buf.read_since(count)
    assert data.shape == (3, 0) and count == 15 and missed == 0


def test_shape_checked_and_wait():
    buf = RingBuffer(3, 8)
    with pytest.raises(ValueError, match="expected"):
        buf.write(np.zeros((2, 4), np.float32), np.zeros(2))
    assert not buf.wait_for(1, timeout=0.01)
    t = threading.Timer(0.05, buf.write, _chunk(0, 2))
    t.start()
    assert buf.wait_for(2, timeout=5.0)
    t.join()
