"""Channel quality: flat, railed, noisy and line-noise channels are flagged, clean ones not."""

from __future__ import annotations

import numpy as np
import pytest

from decoder.quality import FLAT_UV, assess_channels, robust_z

SFREQ = 256.0


def _eeg(rng: np.random.Generator, n_ch: int = 8, seconds: float = 20.0) -> np.ndarray:
    n = int(seconds * SFREQ)
    # Brown-ish EEG around 10-20 µV RMS with a DC offset per channel.
    white = rng.normal(0, 1, (n_ch, n))
    from scipy import signal

    b, a = signal.butter(1, 10.0, fs=SFREQ)
    x = signal.lfilter(b, a, white, axis=1)
    x *= 15.0 / x.std(axis=1, keepdims=True)
    return x + rng.uniform(-3000, 3000, (n_ch, 1))


def test_clean_channels_are_ok():
    rng = np.random.default_rng(0)
    q = assess_channels(_eeg(rng), SFREQ, [f"E{i}" for i in range(8)])
    assert q.flags == ["ok"] * 8
    assert q.bad_channels == []
    assert np.all((q.rms_uv > 10) & (q.rms_uv < 20))


def test_each_fault_gets_its_flag():
    rng = np.random.default_rng(1)
    x = _eeg(rng)
    n = x.shape[1]
    t = np.arange(n) / SFREQ
    x[1] = 12.0  # constant: a trigger channel typed EEG
    x[2] = np.clip(x[2], None, np.percentile(x[2], 80))  # saturated amplifier
    x[3] = x[3] + rng.normal(0, 150, n)  # 150 µV SD: very noisy
    x[4] = x[4] + 200 * np.sin(2 * np.pi * 50 * t)  # line noise on one electrode
    x[5] = np.floor(t / 5.0)  # sample counter stepping once in 5 s
    names = [f"E{i}" for i in range(8)]
    q = assess_channels(x, SFREQ, names)
    assert q.flags == ["ok", "flat", "railed", "noisy", "noisy", "flat", "ok", "ok"]
    assert q.bad_channels == ["E1", "E2", "E3", "E4", "E5"]
    # mains on one electrode only (flagged noisy): the cap as a whole shows no mains peak
    assert q.line_freq is None
    assert q.line_noise_ratio[4] > 0.8 > q.line_noise_ratio[0]
    assert q.rms_uv[1] < FLAT_UV
    d = q.to_dict()
    assert d["bad_channels"] == q.bad_channels and d["channels"][3]["flag"] == "noisy"
    assert "E3 (noisy" in q.describe_bad()


def test_non_finite_samples_are_ignored():
    rng = np.random.default_rng(2)
    x = _eeg(rng)
    x[0, 100:140] = np.nan
    x[2, 5] = np.inf
    q = assess_channels(x, SFREQ, [f"E{i}" for i in range(8)], line_freq=60.0)
    assert np.all(np.isfinite(q.rms_uv))
    assert q.flags == ["ok"] * 8 and q.line_freq == 60.0


def test_robust_z_resists_one_outlier():
    z = robust_z(np.array([1.0, 1.1, 0.9, 1.0, 100.0]))
    assert z[-1] > 50 and np.all(np.abs(z[:-1]) < 2)


def test_shape_mismatch_is_an_error():
    with pytest.raises(ValueError, match="channel names"):
        assess_channels(np.zeros((3, 100)), SFREQ, ["a", "b"])


def test_a_channel_stuck_at_20_mV_is_railed_with_its_level(rng) -> None:
    data = rng.normal(0, 10, (8, 2560))
    data[3] = 20_000.0  # saturated at the amplifier's rail
    data[5] = 0.0  # disconnected
    q = assess_channels(data, 256.0, [f"c{k}" for k in range(8)], line_freq=50.0)
    assert q.flags[3] == "railed" and q.flags[5] == "flat"
    assert "c3 (railed at 20 mV)" in q.describe_bad()
