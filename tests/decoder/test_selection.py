"""Folds, the stack's shortcut and nested cross-validation."""

from __future__ import annotations

import numpy as np

from decoder.dataset import EpochSet
from decoder.selection import best_of, make_folds, nested_cv, oof_p, stack_p


def _epoch_set(rng, n=240, n_rec=1, amp=3.0):
    t = np.arange(52) / 64.0
    wave = np.exp(-0.5 * ((t - 0.35) / 0.06) ** 2)
    y = (rng.random(n) < 0.3).astype(int)
    X = rng.normal(0, 3, size=(n, 4, 52))
    X[y == 1] += amp * wave
    groups = np.repeat(np.arange(n_rec), n // n_rec)
    samples = np.tile(np.arange(n // n_rec) * 100, n_rec)
    return EpochSet(X=X, y=y, groups=groups, counts={}, times=t, picks=list("abcd"),
                    channels=list("abcd"), decim=1, samples=samples)  # fmt: skip


def test_folds_are_contiguous_blocks_or_recordings(rng):
    es = _epoch_set(rng)
    fold = make_folds(es.groups, es.samples, es.y).of(es.groups, es.samples)
    assert np.all(np.diff(fold) >= 0) and len(np.unique(fold)) == 5  # in time order
    assert min(np.bincount(fold, weights=es.y)) >= es.y.sum() // 5 - 1  # errors spread evenly
    es3 = _epoch_set(rng, n_rec=3)
    fold3 = make_folds(es3.groups, es3.samples, es3.y).of(es3.groups, es3.samples)
    np.testing.assert_array_equal(fold3, es3.groups)


def test_stack_out_of_fold_equals_its_members_combined(rng):
    es = _epoch_set(rng)
    folds = make_folds(es.groups, es.samples, es.y)
    idx = np.arange(len(es.y))
    members = [oof_p(m, es, idx, es.y, folds) for m in ("xdawn2_ts", "xdawn4_ts", "bins_lda")]
    np.testing.assert_allclose(oof_p("stack", es, idx, es.y, folds), stack_p(members))


def _candidate(y, p, ids=None):
    from decoder.metrics import auc_delong

    ids = np.arange(len(y), dtype=np.int64) if ids is None else ids
    return {"cv_auc": auc_delong(y, p)[0], "_p": p, "_y": y, "_ids": ids}


def test_preferred_candidate_kept_unless_significantly_beaten(rng):
    n = 300
    y = (rng.random(n) < 0.3).astype(int)
    base = y + rng.normal(0, 1.2, n)
    first = _candidate(y, base)
    # a little higher by luck: same ranking plus noise, not significant
    lucky = _candidate(y, base + rng.normal(0, 0.15, n))
    clearly = _candidate(y, base + 0.8 * y + rng.normal(0, 0.3, n))
    assert best_of([first, lucky]) is first
    assert best_of([first, lucky, clearly]) is clearly
    # pairing by epoch identity: the same better scores on a shuffled, shorter epoch set
    order = rng.permutation(n)[: n - 10]
    shuffled = _candidate(y[order], clearly["_p"][order], ids=order.astype(np.int64))
    assert best_of([first, shuffled]) is shuffled
    # a first candidate without a CV AUC gives way to the best of the others
    nan_first = {**first, "cv_auc": float("nan")}
    assert best_of([nan_first, lucky, clearly]) is clearly


def test_nested_cv_is_near_chance_on_chance_and_high_on_signal(rng):
    sets = {"a": _epoch_set(rng, amp=0.0)}
    null = nested_cv(sets, ["bins_lda", "xdawn2_ts"])
    assert abs(null["auc"] - 0.5) < 0.12 and len(null["chosen"]) == 5
    sig = nested_cv({"a": _epoch_set(rng, amp=3.0)}, ["bins_lda", "xdawn2_ts"])
    assert sig["auc"] > 0.85 and sig["balanced_accuracy"] > 0.75
    (tn, fp), (fn, tp) = sig["confusion"]
    assert tn + fp + fn + tp == len(sig["y"])
