"""The acquisition's time-base check, driven chunk by chunk without LSL: a source whose clock
is set back (stamps held still by liblsl's monotonic order) or forward (stamps ahead of this
clock) ends the acquisition with one line; jitter and a backlog do not."""

from __future__ import annotations

import numpy as np
import pytest

from app.streams.receivers import TIME_JUMP_SECONDS, StreamReceiver, TimeBaseJump

RATE = 512.0


class _Clock:
    def __init__(self) -> None:
        self.t = 100.0

    def now(self) -> float:
        return self.t


def _receiver() -> tuple[StreamReceiver, _Clock]:
    clock = _Clock()
    receiver = StreamReceiver(name="eeg", clock=clock)
    receiver.sfreq = RATE
    return receiver, clock


def _feed(receiver: StreamReceiver, clock: _Clock, stamps: np.ndarray, chunk: int = 32) -> None:
    for k in range(0, stamps.size, chunk):
        ts = stamps[k : k + chunk]
        clock.t = max(clock.t, float(ts[-1]) + 0.01)  # arrives 10 ms after its last sample
        receiver._check_time_base(ts, clock.t)
        receiver._last_ts = float(ts[-1])
        receiver._gap_pending = False


def _regular(t0: float, seconds: float) -> np.ndarray:
    rng = np.random.default_rng(0)
    return t0 + np.arange(int(seconds * RATE)) / RATE + rng.normal(0, 1e-5, int(seconds * RATE))


def test_regular_stamps_with_jitter_and_a_backlog_pass() -> None:
    receiver, clock = _receiver()
    _feed(receiver, clock, _regular(100.0, 3.0))
    # this process was stopped for 5 s: the backlog arrives late, stamped as it was sampled
    clock.t += 5.0
    receiver._check_time_base(_regular(103.0, 5.0), clock.t)


def test_stamps_held_still_are_a_backward_jump() -> None:
    receiver, clock = _receiver()
    _feed(receiver, clock, _regular(100.0, 2.0))
    held = np.full(int(2 * TIME_JUMP_SECONDS * RATE), 102.0)  # monotonised: 10 s back
    with pytest.raises(TimeBaseJump, match="jumped back"):
        _feed(receiver, clock, held)


def test_stamps_ahead_of_the_clock_are_a_forward_jump() -> None:
    receiver, clock = _receiver()
    _feed(receiver, clock, _regular(100.0, 2.0))
    ahead = 102.0 + 2 * TIME_JUMP_SECONDS + np.arange(32) / RATE
    with pytest.raises(TimeBaseJump, match="jumped forward"):
        receiver._check_time_base(ahead, clock.t)

