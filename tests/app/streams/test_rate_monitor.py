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
