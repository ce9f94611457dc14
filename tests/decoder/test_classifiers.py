"""Estimators follow scikit-learn's rules and separate ERP-like classes."""

from __future__ import annotations

import numpy as np
import pytest
from sklearn.discriminant_analysis import LinearDiscriminantAnalysis
from sklearn.model_selection import StratifiedKFold, cross_val_score
from sklearn.utils.estimator_checks import parametrize_with_checks

from decoder.classifiers import (
    CLASSIFIERS,
    ERRP_WINDOW,
    EpochVectorizer,
    ShrinkageLDA,
    TimeWindow,
    make_classifier,
    p_error,
)
from decoder.errors import DecoderInputError


@parametrize_with_checks([EpochVectorizer(), ShrinkageLDA()])
def test_sklearn_compatible(estimator, check):
    check(estimator)


def _erp_epochs(rng, n=160, n_ch=6, n_t=52, amp=4.0):
    t = np.arange(n_t) / 64.0
    wave = -np.exp(-0.5 * ((t - 0.25) / 0.04) ** 2) + 1.3 * np.exp(-0.5 * ((t - 0.35) / 0.06) ** 2)
    mixing = rng.normal(size=(n_ch, n_ch))
    X = np.einsum("ij,njt->nit", mixing, rng.normal(0, 3, size=(n, n_ch, n_t)))
    y = (rng.random(n) < 0.3).astype(int)
    gain = np.linspace(1.0, 0.3, n_ch)[:, None]
    X[y == 1] += amp * gain * wave
    return X, y


@pytest.mark.parametrize("name", CLASSIFIERS)
def test_pipelines_cross_validate_and_give_p_error(name, rng):
    X, y = _erp_epochs(rng)
    pipe = make_classifier(name, X.shape[1])
    auc = cross_val_score(pipe, X, y, cv=StratifiedKFold(4), scoring="roc_auc").mean()
    assert auc > 0.8
    p = p_error(pipe.fit(X, y), X)
    assert p.shape == (len(y),) and np.all((p >= 0) & (p <= 1))
    assert p[y == 1].mean() > p[y == 0].mean()
    # labels "error"/"correct" must be 1/0; P(error) follows class 1 even if 0 is rarer
    p_flip = p_error(make_classifier(name, X.shape[1]).fit(X, 1 - y), X)
    assert p_flip[y == 0].mean() > p_flip[y == 1].mean()


def test_shrinkage_lda_close_to_sklearn(rng):
    X, y = _erp_epochs(rng, n=300)
    Xf = X.reshape(len(X), -1)
    ours = ShrinkageLDA().fit(Xf, y)
    ref = LinearDiscriminantAnalysis(solver="lsqr", shrinkage="auto").fit(Xf, y)
    r = np.corrcoef(ours.decision_function(Xf), ref.decision_function(Xf))[0, 1]
    assert r > 0.98
    assert 0 < ours.shrinkage_ < 1


def test_unknown_classifier():
    with pytest.raises(DecoderInputError, match="unknown classifier"):
        make_classifier("svm", 4)


def test_fast_ledoit_wolf_equals_sklearn():
    from sklearn.covariance import ledoit_wolf

    from decoder.covariance import ledoit_wolf_covariance

    rng = np.random.default_rng(0)
    for p, n in ((8, 69), (4, 52), (1, 30), (16, 200)):
        X = rng.normal(size=(p, n)) * rng.uniform(1, 20, (p, 1))
        np.testing.assert_allclose(ledoit_wolf_covariance(X), ledoit_wolf(X.T)[0], rtol=1e-12)


def test_time_window_keeps_the_window_clipped_to_the_epoch(rng):
    sfreq, tmin = 100.0, -0.1
    X = rng.normal(size=(3, 2, 71))  # -0.1 ... 0.6 s
    times = tmin + np.arange(71) / sfreq
    cut = TimeWindow(tmin=tmin, sfreq=sfreq).fit(X)
    kept = times[cut.first_ : cut.last_]
    assert kept[0] == pytest.approx(ERRP_WINDOW[0]) and kept[-1] == pytest.approx(0.6)
    np.testing.assert_array_equal(cut.transform(X), X[:, :, cut.first_ : cut.last_])
    # a window that misses the epochs keeps them whole
    whole = TimeWindow(tmin=tmin, sfreq=sfreq, start=2.0, stop=3.0).fit(X)
    assert whole.transform(X).shape == X.shape
    with pytest.raises(ValueError, match="fitted on"):
        cut.transform(X[:, :, :50])


@pytest.mark.parametrize("name", ["xdawn2_ts", "xdawn4_ts", "bins_lda", "stack"])
def test_candidates_ignore_what_precedes_the_errp_window(name, rng):
    """The sensory response in the first 150 ms is common to both classes: no candidate but
    the whole-epoch LDA reads it."""
    X, y = _erp_epochs(rng)
    pipe = make_classifier(name, X.shape[1]).fit(X, y)
    early = np.arange(X.shape[2]) / 64.0 < ERRP_WINDOW[0]
    changed = X.copy()
    changed[:, :, early] += rng.normal(0, 50, size=changed[:, :, early].shape)
    np.testing.assert_allclose(p_error(pipe, changed), p_error(pipe, X))
    assert not np.allclose(
        p_error(make_classifier("lda", X.shape[1]).fit(X, y), changed),
        p_error(make_classifier("lda", X.shape[1]).fit(X, y), X),
    )
