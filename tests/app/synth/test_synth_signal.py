"""The synthetic EEG: shapes, determinism, chunking, and a real ErrP at FCz."""

from __future__ import annotations

import mne
import numpy as np
import pytest

from app.synth.signal import (
    EEGGenerator,
    SignalParams,
    calibration_schedule,
    channel_names,
    simulate_calibration_raw,
)


def _difference_wave(raw: mne.io.BaseRaw) -> tuple[np.ndarray, np.ndarray]:
    raw = raw.copy().filter(1.0, 20.0, verbose="error")
    events, ids = mne.events_from_annotations(raw, verbose="error")
    epochs = mne.Epochs(
        raw, events, ids, tmin=-0.1, tmax=0.7, baseline=(None, 0), preload=True, verbose="error"
    )
    err = epochs["error"].average(picks=["FCz"]).data[0]
    cor = epochs["correct"].average(picks=["FCz"]).data[0]
    return epochs.times, (err - cor) * 1e6


@pytest.mark.parametrize(("neg", "pos"), [(0.25, 0.35), (0.30, 0.45)])
def test_grand_average_errp_at_configured_latencies(neg, pos):
    raw = simulate_calibration_raw(
        240.0,
        np.random.default_rng(7),
        error_rate=0.3,
        errp_neg_latency=neg,
        errp_pos_latency=pos,
    )
    times, diff = _difference_wave(raw)
    window = (times > 0.1) & (times < 0.6)
    t_min = times[window][np.argmin(diff[window])]
    t_max = times[window][np.argmax(diff[window])]
    assert abs(t_min - neg) < 0.03, (t_min, neg)
    assert abs(t_max - pos) < 0.03, (t_max, pos)
    # clearly above the averaged background (~1 µV for ~40 error trials)
    assert diff[window].min() < -4.0
    assert diff[window].max() > 5.0
    # nothing comparable before the move
    assert np.abs(diff[times < 0]).max() < 3.0


def test_snr_scales_the_errp():
    p2p = {}
    for snr in (0.0, 1.0):
        raw = simulate_calibration_raw(240.0, np.random.default_rng(8), error_rate=0.3, snr=snr)
        times, diff = _difference_wave(raw)
        window = diff[(times > 0.1) & (times < 0.6)]
        p2p[snr] = window.max() - window.min()
    assert p2p[1.0] > 15.0
    assert p2p[0.0] < 0.4 * p2p[1.0]


def test_output_independent_of_chunking():
    a = EEGGenerator(np.random.default_rng(3), n_channels=16, blink_rate=1.0)
    b = EEGGenerator(np.random.default_rng(3), n_channels=16, blink_rate=1.0)
    for g in (a, b):
        g.add_event(0.5, True)
        g.add_event(1.7, False)
    whole = a.generate(2048)
    sizes = [1, 7, 300, 33, 512, 1195]
    parts = np.concatenate([b.generate(n) for n in sizes], axis=1)
    np.testing.assert_allclose(parts, whole, rtol=1e-10, atol=1e-9)
    assert b.n_generated == 2048 and b.time == pytest.approx(4.0)


def test_same_seed_same_samples_other_seed_differs():
    x1 = EEGGenerator(np.random.default_rng(1)).generate(512)
    x2 = EEGGenerator(np.random.default_rng(1)).generate(512)
    x3 = EEGGenerator(np.random.default_rng(2)).generate(512)
    np.testing.assert_array_equal(x1, x2)
    assert not np.allclose(x1, x3)


def test_signal_character():
    gen = EEGGenerator(np.random.default_rng(0), n_channels=32, sfreq=512.0, blink_rate=0.3)
    x = gen.generate(512 * 60)
    names = gen.ch_names
    assert x.shape == (32, 512 * 60)
    rms = x.std(axis=1)
    assert np.all((rms > 5) & (rms < 60)), rms  # microvolts
    psd_f = np.fft.rfftfreq(x.shape[1], 1 / 512)
    spec = np.abs(np.fft.rfft(x, axis=1)) ** 2

    def band(ch: str, lo: float, hi: float) -> float:
        return spec[names.index(ch), (psd_f >= lo) & (psd_f < hi)].mean()

    # 1/f background: more power at 3 Hz than at 30 Hz
    assert band("Cz", 2, 4) > 5 * band("Cz", 28, 32)
    # alpha peak on occipital channels, stronger than frontally
    assert band("Oz", 9, 11) > 3 * band("Oz", 13, 15)
    assert band("Oz", 9, 11) > 3 * band("Fz", 9, 11)
    # line noise
    assert band("Cz", 49.9, 50.1) > 30 * band("Cz", 45, 47)
    # blinks: large slow deflections frontopolar, not occipital
    assert np.abs(x[names.index("Fp1")]).max() > 60
    assert np.abs(x[names.index("Fp1")]).max() > 2 * np.abs(x[names.index("Oz")]).max()
    # volume conduction: neighbours correlate, far channels hardly
    c = np.corrcoef(x)
    assert c[names.index("FCz"), names.index("Cz")] > 0.3
    assert abs(c[names.index("Fp2"), names.index("O1")]) < 0.3


def test_channel_sets():
    assert {"FCz", "Cz"} <= set(channel_names(16))
    assert len(set(channel_names(64))) == 64
    with pytest.raises(ValueError, match="16 to 64"):
        channel_names(65)
    with pytest.raises(ValueError, match=">= 0"):
        SignalParams(snr=-1.0)


def test_calibration_schedule_rate_and_intervals():
    onsets, is_error = calibration_schedule(1200.0, np.random.default_rng(0))
    gaps = np.diff(onsets)
    assert gaps.min() >= 1.5 and gaps.max() <= 2.0
    assert 0.15 < is_error.mean() < 0.25


def test_raw_has_annotations_and_montage():
    raw = simulate_calibration_raw(20.0, np.random.default_rng(0), n_channels=16, sfreq=256.0)
    assert raw.info["sfreq"] == 256.0
    assert raw.get_montage() is not None
    assert set(raw.annotations.description) <= {"error", "correct"}
    assert len(raw.annotations) >= 9
    assert 1e-6 < raw.get_data().std() < 1e-4  # volts


@pytest.mark.slow  # 400 s of EEG cross-validated, ~4 s of CPU
def test_default_errp_is_decodable_like_a_real_subject():
    """A standard decoder reaches roughly 75–90 % balanced accuracy on the defaults."""
    from pyriemann.estimation import XdawnCovariances
    from pyriemann.tangentspace import TangentSpace
    from sklearn.linear_model import LogisticRegression
    from sklearn.model_selection import StratifiedKFold, cross_val_score
    from sklearn.pipeline import make_pipeline

    raw = simulate_calibration_raw(600.0, np.random.default_rng(3)).filter(
        1.0, 10.0, verbose="error"
    )
    events, ids = mne.events_from_annotations(raw, verbose="error")
    epochs = mne.Epochs(
        raw, events, ids, tmin=0.1, tmax=0.6, baseline=None, preload=True, verbose="error"
    ).resample(32, verbose="error")
    X = epochs.get_data() * 1e6
    y = (epochs.events[:, 2] == ids["error"]).astype(int)
    pipe = make_pipeline(
        XdawnCovariances(4, estimator="oas"),
        TangentSpace(),
        LogisticRegression(class_weight="balanced", max_iter=1000),
    )
    cv = StratifiedKFold(5, shuffle=True, random_state=0)
    ba = cross_val_score(pipe, X, y, cv=cv, scoring="balanced_accuracy").mean()
    assert 0.72 <= ba <= 0.92, ba
