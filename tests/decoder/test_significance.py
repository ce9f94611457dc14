"""Significance and effect size: rotations keep each recording's label sequence; Wilson CIs."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import signal

from decoder.epochs import antialias_cutoff, decimation_factor
from decoder.metrics import auc_of_labels
from decoder.preprocessing import FilterSettings, design_sos
from decoder.significance import (
    null_p,
    operating_point,
    permutation_p,
    rotate_labels,
    status,
    threshold_drift,
    wilson_interval,
)


def test_rotation_keeps_label_sequence_within_each_recording(rng):
    y = np.array([1, 0, 0, 0, 1, 0, 0, 1, 0, 0, 0, 0])
    groups = np.array([0] * 6 + [1] * 6)
    for _ in range(20):
        r = rotate_labels(y, groups, rng)
        for g in (0, 1):
            a, b = y[groups == g], r[groups == g]
            assert any(np.array_equal(np.roll(a, k), b) for k in range(1, 6))


def test_permutation_p_is_uniform_under_the_null(rng):
    n = 300
    groups = np.repeat(np.arange(3), n // 3)
    ps = []
    for _ in range(200):
        y = (rng.random(n) < 0.2).astype(int)
        score = rng.normal(size=n)  # unrelated to y
        # the statistic evaluate tests: the AUC of fixed scores (DeLong's, exactly)
        ps.append(permutation_p(auc_of_labels(score), y, groups, 19, rng)[0])
    ps = np.asarray(ps)
    assert 0.01 <= np.mean(ps < 0.05 + 1e-12) <= 0.10  # nominal 1/20
    assert null_p(1.0, np.array([0.5, np.nan, 1.0])) == pytest.approx(2 / 4)


def test_wilson_operating_point_and_status():
    lo, hi = wilson_interval(8, 10)
    assert 0.44 < lo < 0.8 < hi < 0.98
    assert np.isnan(wilson_interval(0, 0)[0])
    op = operating_point([[80, 20], [5, 15]], 0.3)
    assert op["sensitivity"] == 0.75 and op["specificity"] == 0.8
    assert op["n_error"] == 20 and op["n_correct"] == 100 and op["threshold"] == 0.3
    assert op["sensitivity_ci95"][0] < 0.75 < op["sensitivity_ci95"][1]
    assert status(0.01, 0.65) == "usable" and status(0.01, 0.55) == "weak"
    assert status(0.2, 0.9) == "unusable" and status(float("nan"), 0.9) == "unusable"
    collapsed = operating_point([[99, 1], [49, 1]], 0.3)
    assert "no longer fits" in threshold_drift(op, collapsed)
    assert threshold_drift(op, op) is None


@pytest.mark.parametrize("sfreq", [256.0, 500.0, 512.0, 1000.0, 2048.0])
def test_decimation_aliasing_below_minus_60_db(sfreq):
    decim = decimation_factor(sfreq, 64.0, 25.0)
    new = sfreq / decim
    assert new >= 165.0
    assert antialias_cutoff(sfreq, decim, 25.0) is None  # the band's low-pass does it
    sos = design_sos(FilterSettings(), sfreq)
    f = np.linspace(0, sfreq / 2, 40001)
    _, h = signal.sosfreqz(sos, worN=f, fs=sfreq)
    folded = np.abs(f - new * np.round(f / new))
    into_band = (f > new / 2) & (folded <= 25.0)
    assert decim == 1 or 20 * np.log10(np.abs(h[into_band]).max()) < -60.0
    band = (f > 1.0) & (f < 20.0)
    assert np.abs(h[band]).min() > 0.7  # the band itself is left alone


def test_a_band_without_low_pass_gets_an_anti_alias_filter():
    decim = decimation_factor(512.0, 64.0, None)
    assert decim == 8 and antialias_cutoff(512.0, decim, None) == pytest.approx(64 / 3)
    sos = design_sos(FilterSettings(h_freq=None, antialias=64 / 3), 512.0)
    f = np.linspace(0, 256, 20001)
    _, h = signal.sosfreqz(sos, worN=f, fs=512.0)
    into_band = (f > 32) & (np.abs(f - 64 * np.round(f / 64)) <= 64 / 3 * 0.5)
    assert 20 * np.log10(np.abs(h[into_band]).max()) < -40.0


def test_balanced_accuracy_lower_bound_shrinks_with_more_epochs():
    from decoder.significance import balanced_accuracy_lower

    small = balanced_accuracy_lower([[16, 4], [2, 8]])  # 0.8 sensitivity and specificity
    large = balanced_accuracy_lower([[800, 200], [100, 400]])
    assert small < large < 0.8
    assert large == pytest.approx(0.8 - 1.645 * np.sqrt(0.16 / 500 + 0.16 / 1000) / 2, abs=2e-3)
    assert np.isnan(balanced_accuracy_lower([[5, 5], [0, 0]]))


def test_linear_rotation_test_detects_signal_and_is_uniform_under_the_null(rng):
    from decoder.significance import linear_rotation_test

    n, d = 400, 12
    groups = np.repeat([0, 1], n // 2)
    fold = groups.copy()
    y = (rng.random(n) < 0.25).astype(int)
    F = rng.normal(size=(n, d))
    _, _, null = linear_rotation_test(F, y, groups, fold, 200, rng)
    assert null.shape == (200,) and 0.3 < np.median(null) < 0.7
    F_sig = F + 0.6 * y[:, None]
    p_sig, obs, _ = linear_rotation_test(F_sig, y, groups, fold, 200, rng)
    assert obs > 0.75 and p_sig == pytest.approx(1 / 201)
    # under the null, p is roughly uniform: over 40 null data sets, p < 0.05 rarely
    hits = 0
    for _ in range(40):
        yy = (rng.random(n) < 0.25).astype(int)
        hits += linear_rotation_test(rng.normal(size=(n, d)), yy, groups, fold, 100, rng)[0] < 0.05
    assert hits <= 6
