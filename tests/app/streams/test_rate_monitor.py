"""The delivered-rate check: judged once on arrival, warn beyond 2 %, refuse beyond 10 %."""

from __future__ import annotations

import numpy as np
import pytest

from app.streams.rate import RateMonitor, RateVerdict


def _deliver(monitor: RateMonitor, rate: float, chunk: int, rng: np.random.Generator):
    """Chunks of ``chunk`` samples arriving with jitter, at ``rate`` samples per second."""
    n, t = 0, 10.0
    while True:
        n += chunk
        t += chunk / rate + rng.normal(0, 0.002)
        verdict = monitor.update(t, n)
        if verdict is not None:
            return verdict


@pytest.mark.parametrize(
    ("delivered", "level"),
    [(512.0, "ok"), (507.0, "ok"), (500.0, "warning"), (530.0, "warning"), (256.0, "refused")],
)
def test_the_verdict_follows_the_deviation(delivered: float, level: str, rng) -> None:
    verdict = _deliver(RateMonitor("amp", 512.0), delivered, 16, rng)
    assert verdict.level == level
    assert verdict.measured == pytest.approx(delivered, rel=0.01)


def test_judged_once() -> None:
    m = RateMonitor("amp", 100.0, window=1.0, settle=0.0)
    assert m.update(0.0, 10) is None and m.update(0.5, 60) is None
    assert isinstance(m.update(1.0, 110), RateVerdict)
    assert m.update(2.0, 210) is None


def test_a_burst_at_connection_does_not_count(rng) -> None:
    m = RateMonitor("amp", 512.0)
    m.update(10.0, 2000)  # a backlog arrives at once when the inlet connects
    verdict = _deliver_from(m, 10.0, 2000, 512.0, rng)
    assert verdict.level == "ok"


def _deliver_from(monitor, t, n, rate, rng):
    while True:
        n += 32
        t += 32 / rate + rng.normal(0, 0.01)
        verdict = monitor.update(t, n)
        if verdict is not None:
            return verdict


def test_a_pause_restarts_the_measurement() -> None:
    m = RateMonitor("amp", 100.0, window=1.0, settle=0.0)
    m.update(0.0, 0)
    m.restart()  # stalled from 0.5 s to 3 s: those seconds say nothing about the rate
    m.update(3.0, 50)
    m.update(3.5, 100)
    verdict = m.update(4.0, 150)
    assert verdict is not None and verdict.measured == pytest.approx(100.0)


def test_messages_say_what_to_fix() -> None:
    v = RateVerdict("amp", 512.0, 256.0)
    assert v.level == "refused" and "delivers 256.0 Hz but declares 512 Hz" in v.message
    assert "session refused" in v.message


def _stamped(monitor, rate, *, stamp_rate=None, pause_at=None, pause=0.0, rng):
    """Chunks of 16 samples stamped by the source (at ``stamp_rate`` per sample period when
    it stamps by its nominal rate), read by a process that may stop for ``pause`` s."""
    n, t, wall, ts = 0, 10.0, 0.0, 10.0
    while True:
        n += 16
        step = 16 / rate
        t += step + rng.normal(0, 0.002)
        wall += step
        ts += 16 / stamp_rate if stamp_rate else step
        got = t
        if pause_at is not None and wall > pause_at:
            # this process was stopped: it reads the backlog in one go, late
            got, wall, t, pause_at = t + pause, wall + pause, t + pause, None
            n += int(pause * rate)
            ts += pause
        verdict = monitor.update(got, n, ts, wall=wall)
        if verdict is not None:
            return verdict


def test_a_pause_of_this_process_is_not_the_source_s_fault(rng) -> None:
    for pause_at in (1.5, 3.0, 5.5):
        verdict = _stamped(RateMonitor("amp", 512.0), 512.0, pause_at=pause_at, pause=5.0, rng=rng)
        assert verdict.level == "ok", (pause_at, verdict.measured)


def test_a_source_stamping_by_its_nominal_rate_is_judged_on_arrival(rng) -> None:
    verdict = _stamped(RateMonitor("amp", 512.0), 256.0, stamp_rate=512.0, rng=rng)
    assert verdict.level == "refused" and verdict.measured == pytest.approx(256.0, rel=0.02)
