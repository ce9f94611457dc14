"""Candidate selection by cross-validation, and nested cross-validation that reports it honestly.

A calibration tries several candidates (classifier family × band × reference) and keeps the
preferred one (the stack) unless another's cross-validated ROC-AUC is significantly higher
(:func:`best_of`). The best of several scores on the same folds that
chose it is optimistic, and so is a threshold chosen on those folds. :func:`nested_cv` repeats
the whole choice — candidate and threshold — inside each outer training fold and scores the
outer test fold it never saw: its AUC, sensitivity and specificity are what a new recording
of the same kind can expect.

Folds never shuffle epochs: with several recordings they leave whole recordings out (epochs of
one recording are correlated in time), with one they are contiguous blocks in time. Every
candidate's epoch set (sets differ by a few rejected epochs) is split by the same rule, from
each epoch's recording and marker sample, so that a fold means the same stretch of recording
for all of them.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np

from decoder.classifiers import STACK_MEMBERS, make_classifier, p_error
from decoder.dataset import EpochSet
from decoder.metrics import auc_delong, auc_difference_z, choose_threshold, rates

logger = logging.getLogger(__name__)

#: Most folds of a cross-validation (more recordings are grouped into this many folds).
MAX_FOLDS = 5

#: Contiguous blocks of the inner cross-validation of :func:`nested_cv` (one recording).
INNER_FOLDS = 3

#: Leave-one-recording-out up to this many recordings, grouped folds beyond.
MAX_LOGO = 8


@dataclass(frozen=True)
class Folds:
    """Fold of each epoch from its recording and marker sample.

    Attributes
    ----------
    fold_of_group : dict or None
        Recording index -> fold, when there are several recordings.
    edges : ndarray or None
        Marker samples at which a new contiguous block starts (one recording).
    """

    fold_of_group: dict | None
    edges: np.ndarray | None

    def of(self, groups: np.ndarray, samples: np.ndarray) -> np.ndarray:
        """Fold index of each epoch."""
        if self.fold_of_group is not None:
            return np.array([self.fold_of_group.get(int(g), -1) for g in groups], dtype=int)
        return np.searchsorted(self.edges, samples, side="right").astype(int)

    @property
    def n_folds(self) -> int:
        """Number of folds."""
        if self.fold_of_group is not None:
            return len(set(self.fold_of_group.values()))
        return len(self.edges) + 1

    def describe(self) -> str:
        """How the folds split the data, for the report."""
        if self.fold_of_group is None:
            return f"{self.n_folds} contiguous folds"
        n = len(self.fold_of_group)
        return "leave-one-recording-out" if n <= MAX_LOGO else f"grouped {self.n_folds}-fold"


def make_folds(
    groups: np.ndarray, samples: np.ndarray, y: np.ndarray, max_folds: int = MAX_FOLDS
) -> Folds | None:
    """Folds for these epochs; ``None`` when fewer than two folds can hold both classes.

    ``max_folds`` bounds the contiguous blocks of a single recording.
    """
    recordings = np.unique(groups)
    if len(recordings) >= 2:
        if len(recordings) <= MAX_LOGO:
            return Folds({int(g): i for i, g in enumerate(recordings)}, None)
        return Folds({int(g): i % MAX_FOLDS for i, g in enumerate(recordings)}, None)
    k = int(min(max_folds, np.bincount(y, minlength=2).min()))
    if k < 2:
        return None
    # Blocks of equal error counts (the rare class), cut half-way between error epochs.
    err = np.sort(samples[y == 1])
    cuts = [round(i * len(err) / k) for i in range(1, k)]
    edges = np.array([(err[c - 1] + err[c]) // 2 for c in cuts])
    return Folds(None, edges)


def oof_p(family: str, es: EpochSet, idx: np.ndarray, y: np.ndarray, folds: Folds) -> np.ndarray:
    """Out-of-fold P(error) of ``family`` on the epochs ``idx`` of ``es`` (labels ``y[idx]``).

    Returns an array over ``idx``; ``nan`` where a training fold lacked a class.
    """
    fold = folds.of(es.groups[idx], es.samples[idx])
    X, yy = es.X[idx], y[idx]
    p = np.full(len(idx), np.nan)
    for f in np.unique(fold):
        test = fold == f
        train = ~test
        if len(np.unique(yy[train])) < 2 or not test.any():
            continue
        clf = fit(family, es, X[train], yy[train])
        p[test] = p_error(clf, X[test])
    return p


def fit(family: str, es: EpochSet, X: np.ndarray, y: np.ndarray):
    """A fitted ``family`` pipeline for epochs shaped like ``es``'s."""
    sfreq = 1.0 / float(es.times[1] - es.times[0]) if len(es.times) > 1 else 1.0
    return make_classifier(family, X.shape[1], float(es.times[0]), sfreq).fit(X, y)


def score_candidates(
    sets: dict,
    families: list[str],
    masks: dict | None = None,
    y_of=None,
    max_folds: int = MAX_FOLDS,
    on_candidate=None,
) -> list[dict]:
    """Cross-validated AUC of every (set, family) on the masked epochs of each set.

    Parameters
    ----------
    sets : dict
        Key -> :class:`~decoder.dataset.EpochSet`.
    families : list of str
    masks : dict or None
        Key -> boolean mask of the epochs to use (default all).
    y_of : callable or None
        ``y_of(es) -> labels`` (default ``es.y``).
    on_candidate : callable or None
        Called with each candidate as soon as it is scored (progress).

    Returns
    -------
    candidates : list of dict
        ``key``, ``classifier``, ``cv_auc``, ``_idx`` (epochs used), ``_p`` (out-of-fold),
        ``_y`` (their labels), ``_ids`` (recording and marker sample of each, which pair the
        epochs of candidates cut from different sets).
    """
    first_key = next(iter(sets))
    out = []
    folds = None
    for key, es in sets.items():
        y = es.y if y_of is None else y_of(es)
        idx = np.flatnonzero(masks[key]) if masks is not None else np.arange(len(y))
        if folds is None:
            # One rule for every set: from the first set's epochs (their samples set the
            # block edges of a single recording).
            es0 = sets[first_key]
            i0 = np.flatnonzero(masks[first_key]) if masks is not None else np.arange(len(es0.y))
            y0 = es0.y if y_of is None else y_of(es0)
            folds = make_folds(es0.groups[i0], es0.samples[i0], y0[i0], max_folds)
        done: dict[str, np.ndarray] = {}
        scored: dict[str, dict] = {}
        # The stack's fold fits are its members' fold fits, so its out-of-fold log-odds are
        # their mean: computed from the members' predictions, not refitted.
        order = sorted(families, key=lambda f: f == "stack")
        for family in order:
            if folds is None:
                p = np.full(len(idx), np.nan)
            elif family == "stack" and all(m in done for m in STACK_MEMBERS):
                p = stack_p([done[m] for m in STACK_MEMBERS])
            elif family == "stack":
                for m in STACK_MEMBERS:
                    if m not in done:
                        done[m] = oof_p(m, es, idx, y, folds)
                p = stack_p([done[m] for m in STACK_MEMBERS])
            else:
                p = oof_p(family, es, idx, y, folds)
            done[family] = p
            ok = np.isfinite(p)
            auc = auc_delong(y[idx][ok], p[ok])[0] if ok.any() else float("nan")
            scored[family] = {
                "key": key, "classifier": family, "cv_auc": auc, "_idx": idx, "_p": p,
                "_y": y[idx], "_ids": epoch_ids(es, idx),
            }  # fmt: skip
            if on_candidate is not None:
                on_candidate(scored[family])
        out += [scored[family] for family in families]
    return out


def epoch_ids(es: EpochSet, idx: np.ndarray) -> np.ndarray:
    """One integer per epoch from its recording and marker sample (pairs epochs across sets)."""
    return es.groups[idx].astype(np.int64) * (1 << 40) + es.samples[idx].astype(np.int64)


#: Family-wise level of the test by which a candidate replaces the first (preferred) one: its
#: CV AUC must be higher on the same out-of-fold epochs by DeLong's paired test, one-sided,
#: Bonferroni-corrected over the challengers (for three: z > 2.13). CV AUCs of a calibration
#: block carry a standard error of a few hundredths, so the best of several is mostly the
#: luckiest: a fixed lead of 0.02 let single candidates replace the stack on 3 of the 8
#: synthetic ErrP subjects of ``bench/bench_heldout.py --synthetic 8``, once xDAWN that then
#: held out at 0.47 where the bin-means peer reached 0.60.
SELECTION_ALPHA = 0.05


def stack_p(member_p: list[np.ndarray]) -> np.ndarray:
    """P(error) of :class:`~decoder.classifiers.MeanLogOdds` from its members' P(error)."""
    from scipy.special import expit, logit

    eps = 1e-6
    return expit(np.mean([logit(np.clip(p, eps, 1 - eps)) for p in member_p], axis=0))


def best_of(candidates: list[dict], alpha: float = SELECTION_ALPHA) -> dict:
    """The first candidate, unless another's CV AUC is significantly higher on the same epochs.

    "Significantly": the paired DeLong z of the difference, on the epochs both candidates
    scored, exceeds the one-sided ``alpha`` quantile Bonferroni-corrected over the other
    candidates. Among those that pass, the highest CV AUC wins (first on ties); when the first
    has no CV AUC, the highest of the others.
    """
    from scipy.stats import norm

    def auc(c):
        return -np.inf if np.isnan(c["cv_auc"]) else c["cv_auc"]

    first = candidates[0]
    if np.isnan(first["cv_auc"]):
        return max(candidates, key=auc)
    z = float(norm.isf(alpha / max(1, len(candidates) - 1)))
    better = [c for c in candidates[1:] if auc(c) > auc(first) and _z_over(first, c) > z]
    return max(better, key=auc) if better else first


def _z_over(a: dict, b: dict) -> float:
    """Paired DeLong z of candidate ``b``'s out-of-fold AUC over ``a``'s."""
    _, ia, ib = np.intersect1d(a["_ids"], b["_ids"], assume_unique=True, return_indices=True)
    pa, pb, y = a["_p"][ia], b["_p"][ib], a["_y"][ia]
    ok = np.isfinite(pa) & np.isfinite(pb)
    return auc_difference_z(y[ok], pa[ok], pb[ok])


def nested_cv(
    sets: dict, families: list[str], target_specificity: float | None = None
) -> dict | None:
    """Candidate choice and threshold redone inside each outer fold; the outer folds scored.

    Returns
    -------
    result : dict or None
        ``y``, ``p`` (outer out-of-fold P(error), pooled over folds), ``called`` (the outer
        epoch called an error at its fold's own threshold), ``auc`` and ``auc_ci95``,
        ``confusion`` and the rates at the per-fold thresholds, ``chosen`` (per fold), ``folds``
        (description); ``None`` when the data cannot be split twice.
    """
    first_key = next(iter(sets))
    es0 = sets[first_key]
    outer = make_folds(es0.groups, es0.samples, es0.y)
    if outer is None:
        return None
    ys, ps, called, chosen = [], [], [], []
    fold_of = {key: outer.of(es.groups, es.samples) for key, es in sets.items()}
    for f in range(outer.n_folds):
        masks = {key: fold_of[key] != f for key in sets}
        cands = score_candidates(sets, families, masks, max_folds=INNER_FOLDS)
        best = best_of(cands)
        if np.isnan(best["cv_auc"]):
            continue
        es = sets[best["key"]]
        inner_ok = np.isfinite(best["_p"])
        y_inner = es.y[best["_idx"]][inner_ok]
        threshold = choose_threshold(y_inner, best["_p"][inner_ok], target_specificity)
        train, test = masks[best["key"]], fold_of[best["key"]] == f
        if not test.any() or len(np.unique(es.y[train])) < 2:
            continue
        clf = fit(best["classifier"], es, es.X[train], es.y[train])
        p = p_error(clf, es.X[test])
        ys.append(es.y[test])
        ps.append(p)
        called.append(p >= threshold)
        chosen.append(f"{best['classifier']} {best['key']}")
        logger.info(
            "outer fold %d/%d: chose %s (inner CV AUC %.3f), %d held-out epochs",
            f + 1, outer.n_folds, chosen[-1], best["cv_auc"], int(test.sum()),
        )  # fmt: skip
    if not ys:
        return None
    y, p, c = np.concatenate(ys), np.concatenate(ps), np.concatenate(called)
    auc, lo, hi = auc_delong(y, p)
    # rates() at a threshold of 0.5 on 0/1 "called" gives the confusion at each fold's own
    # threshold.
    scores = rates(y, c.astype(float), 0.5)
    return {
        "y": y,
        "p": p,
        "called": c,
        "auc": auc,
        "auc_ci95": [lo, hi],
        **scores,
        "chosen": chosen,
        "folds": outer.describe(),
    }
