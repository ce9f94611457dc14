"""One NaN sample in the middle of an online session costs only the moves whose epochs touch it.

The whole closed loop runs offline (:func:`app.session.closed_loop.simulate_run`: simulated
calibration block, calibration, online session on a simulated clock). The online decoder reads
the real simulated subject through :class:`NaNAt`, which sets one sample of one channel to NaN
on its way to the decoder; everything else is the session as it runs.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from app.session.closed_loop import simulate_run
from app.session.eeg import SimulatedEEG

SFREQ = 512.0  # the simulated subject's rate


class NaNAt:
    """An EEG source whose sample nearest ``time`` (timeline seconds) is NaN on one channel.

    Every other sample, and every other attribute, is the wrapped source's.
    """

    def __init__(self, source: SimulatedEEG, time: float, channel: int) -> None:
        self.source = source
        self.time = float(time)
        self.channel = int(channel)
        self.hit: float | None = None  # timestamp of the sample made NaN

    def read(self, now: float) -> tuple[np.ndarray, np.ndarray]:
        data, ts = self.source.read(now)
        if self.hit is None and ts.size and ts[-1] >= self.time - 0.5 / self.source.sfreq:
            i = int(np.argmin(np.abs(ts - self.time)))
            data = data.copy()
            data[self.channel, i] = np.nan
            self.hit = float(ts[i])
        return data, ts

    def __getattr__(self, name: str):
        return getattr(self.source, name)


def _moves(folder: Path) -> tuple[dict[int, dict], float]:
    """Online moves by id (marker time, the decision's P(error) and reason); the decoder's
    first sample."""
    moves: dict[int, dict] = {}
    first = math.nan
    for line in (folder / "online_log.jsonl").read_text().splitlines():
        e = json.loads(line)
        if e["event"] == "decoder-start":
            first = e["first_sample"]
        elif e["event"] == "move":
            moves[e["move"]] = {"time": e["time"]}
        elif e["event"] == "decision":
            moves[e["move"]].update(p_error=e["p_error"], reason=e["reason"])
    return moves, first


def _startup(moves: dict[int, dict], first: float, tmin: float, warm: float) -> set[int]:
    """Moves whose window starts within the decoder's warm-up at session start (counted in
    samples since the decoder's first one, as the decoder counts it)."""
    return {k for k, m in moves.items() if round((m["time"] + tmin - first) * SFREQ) < warm * SFREQ}


def test_one_nan_costs_only_the_moves_whose_epochs_touch_it(tmp_path: Path, offline_config) -> None:
    config = offline_config(11)
    clean = simulate_run(config, snr=2.0, n_channels=16, out=tmp_path / "clean")
    clean_moves, first = _moves(tmp_path / "clean")
    assert clean["ending"] in ("converged", "not-converged")
    tmin, tmax = clean["calibration"]["epoch_window_s"]
    warm = clean["calibration"]["filter_warmup_s"]
    # The clean session decodes every move but those in the filter's warm-up at its start:
    # anything else lost below is the NaN's doing.
    startup = _startup(clean_moves, first, tmin, warm)
    assert all(
        (m["reason"] == "warm-up") if k in startup else (m["reason"] is None)
        for k, m in clean_moves.items()
    )
    times = sorted(m["time"] for m in clean_moves.values())
    t_nan = times[len(times) // 2] + 0.3  # mid-session, inside a move's epoch window

    wrappers: list[NaNAt] = []

    def inject(subject: SimulatedEEG) -> NaNAt:
        wrappers.append(NaNAt(subject, t_nan, channel=3))
        return wrappers[-1]

    s = simulate_run(config, snr=2.0, n_channels=16, out=tmp_path / "nan", online_eeg=inject)
    moves, first = _moves(tmp_path / "nan")
    startup = _startup(moves, first, tmin, warm)
    hit = wrappers[0].hit
    assert hit is not None and abs(hit - t_nan) <= 0.5 / SFREQ

    # The session ends normally and accounts for every move.
    assert s["ending"] in ("converged", "not-converged")
    assert s["unaccounted_moves"] == []
    assert s["decoded_moves"] + s["undecoded_moves"] == s["moves"] == len(moves)

    # A move is "touched" when its epoch window [t + tmin, t + tmax] holds the NaN sample
    # (-> "non-finite"), or starts within the decoder's warm-up after the filter restarted at
    # the next sample (-> "warm-up": the high-pass rings for WARMUP_SECONDS). So markers in
    # [hit - tmax, hit - tmin + warm-up] are lost: a span of (tmax - tmin) + warm-up seconds,
    # at most ceil(span / move_interval) + 1 moves (plus one sample period of rounding).
    slack = 1.0 / SFREQ
    lost, kept = {}, {}
    for move_id, m in moves.items():
        if move_id in startup:
            assert m["reason"] == "warm-up"
            continue
        touched = hit - tmax - slack <= m["time"] <= hit - tmin + warm + slack
        (lost if touched else kept)[move_id] = m
    assert all(m["reason"] is None and m["p_error"] is not None for m in kept.values()), kept
    assert lost and all(m["reason"] in ("non-finite", "warm-up") for m in lost.values())
    # Those whose window holds the NaN sample say so.
    holding = [m for m in lost.values() if m["time"] + tmin <= hit <= m["time"] + tmax]
    assert holding and all(m["reason"] == "non-finite" for m in holding)
    bound = math.ceil((tmax - tmin + warm) / config.pacing.move_interval) + 1
    assert len(lost) <= bound
    assert s["undecoded_moves"] == len(lost) + len(startup)
    assert s["undecoded_reasons"].get("non-finite", 0) == len(holding)
