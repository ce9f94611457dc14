"""Is a decoder better than chance, and good enough for a closed loop?

Two questions, two rules:

- **Significance** — a permutation test whose null keeps what makes epochs dependent. Labels
  are rotated (circularly shifted) within each recording rather than shuffled: the sequence of
  labels, and so which epochs overlap which, stays as recorded; only its alignment with the EEG
  is broken. The statistic is the whole selection — the best cross-validated AUC over every
  candidate calibration tried — recomputed from scratch on each rotation, so picking the best of
  several candidates is paid for. ``p = (1 + #{null >= observed}) / (1 + n)``.
- **Effect size** — :func:`status`: ``"usable"`` when significant and the balanced accuracy at
  the threshold reaches :data:`USABLE_BALANCED_ACCURACY` (the online learner needs a decoder of
  about 70 % or better, DESIGN.md), ``"weak"`` when significant but below, ``"unusable"``
  otherwise.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from scipy import stats

#: Significance level of the permutation test.
ALPHA = 0.05

#: Balanced accuracy at the threshold from which a significant decoder is ``"usable"``.
USABLE_BALANCED_ACCURACY = 0.60


def rotate_labels(y: np.ndarray, groups: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Rotate ``y`` within each group by a random non-zero offset.

    Parameters
    ----------
    y : ndarray, shape (n,)
        Labels in recording order.
    groups : ndarray, shape (n,)
        Recording of each epoch (epochs of one recording in time order).
    rng : numpy.random.Generator

    Returns
    -------
    y_rot : ndarray, shape (n,)
    """
    out = np.array(y, copy=True)
    for g in np.unique(groups):
        idx = np.flatnonzero(groups == g)
        if idx.size > 1:
            out[idx] = np.roll(out[idx], int(rng.integers(1, idx.size)))
    return out


def permutation_p(
    statistic: Callable[[np.ndarray], float],
    y: np.ndarray,
    groups: np.ndarray,
    n_permutations: int,
    rng: np.random.Generator,
) -> tuple[float, float, np.ndarray]:
    """Permutation p-value of ``statistic(y)`` against within-recording label rotations.

    Parameters
    ----------
    statistic : callable
        ``statistic(labels) -> float``; larger means better than chance. It must redo every
        data-dependent choice (fits, candidate selection) from the labels it is given.
    y, groups : ndarray, shape (n,)
    n_permutations : int
    rng : numpy.random.Generator

    Returns
    -------
    p : float
    observed : float
    null : ndarray, shape (n_permutations,)
    """
    observed = float(statistic(y))
    null = np.array([statistic(rotate_labels(y, groups, rng)) for _ in range(n_permutations)])
    return null_p(observed, null), observed, null


def _auc_columns(scores: np.ndarray, Y: np.ndarray) -> np.ndarray:
    """ROC-AUC of each column of ``scores`` against the same column of 0/1 labels ``Y``."""
    from scipy.stats import rankdata

    ranks = rankdata(scores, axis=0)
    n1 = Y.sum(axis=0)
    n0 = Y.shape[0] - n1
    with np.errstate(invalid="ignore", divide="ignore"):
        return ((ranks * Y).sum(axis=0) - n1 * (n1 + 1) / 2) / (n1 * n0)


def linear_rotation_test(
    F: np.ndarray,
    y: np.ndarray,
    groups: np.ndarray,
    fold: np.ndarray,
    n_permutations: int,
    rng: np.random.Generator,
) -> tuple[float, float, np.ndarray]:
    """Label-rotation p of the cross-validated AUC of a shrinkage linear discriminant.

    The statistic: in each fold, the training epochs' class-mean difference projected through
    the inverse of their shrunk *total* covariance (for two classes the same direction as
    LDA's within-class one), applied to the test epochs; the ROC-AUC of the pooled
    out-of-fold scores. The covariance, its inverse and the projected test epochs do not
    depend on the labels, so they are computed once per fold; a rotation costs two matrix
    products, and thousands of rotations cost less than one refit of the candidates.

    Parameters
    ----------
    F : ndarray, shape (n, d)
        Label-free features of each epoch (bin means).
    y, groups : ndarray, shape (n,)
    fold : ndarray of int, shape (n,)
        Outer fold of each epoch (``-1``: never tested).
    n_permutations : int
    rng : numpy.random.Generator

    Returns
    -------
    p : float
    observed : float
    null : ndarray, shape (n_permutations,)
    """
    from sklearn.covariance import ledoit_wolf

    Y = np.column_stack(
        [y] + [rotate_labels(y, groups, rng) for _ in range(n_permutations)]
    ).astype(np.float64)
    scores = np.full(Y.shape, np.nan)
    for f in np.unique(fold[fold >= 0]):
        test, train = fold == f, fold != f
        Ft = F[train]
        mu, sd = Ft.mean(axis=0), Ft.std(axis=0)
        sd[sd == 0] = 1.0
        Z = (Ft - mu) / sd
        cov = ledoit_wolf(Z, assume_centered=True)[0]
        A = np.linalg.solve(cov, ((F[test] - mu) / sd).T).T  # test epochs through S^-1
        Yt = Y[train]
        n1 = Yt.sum(axis=0)
        n0 = len(Yt) - n1
        with np.errstate(invalid="ignore", divide="ignore"):
            diff = Z.T @ (Yt / n1 - (1 - Yt) / n0)  # class-mean difference per column
        scores[test] = A @ diff
    tested = np.isfinite(scores).all(axis=1)
    auc = _auc_columns(scores[tested], Y[tested])
    return null_p(float(auc[0]), auc[1:]), float(auc[0]), auc[1:]


def null_p(observed: float, null: np.ndarray) -> float:
    """``(1 + #{null >= observed}) / (1 + n)``; non-finite null values count as below."""
    null = np.asarray(null, dtype=np.float64)
    null = np.where(np.isfinite(null), null, -np.inf)
    return (1.0 + float(np.sum(null >= observed))) / (1.0 + null.size)


def wilson_interval(k: int, n: int, level: float = 0.95) -> tuple[float, float]:
    """Wilson score interval of a proportion ``k / n`` (``nan`` when ``n`` is 0)."""
    if n <= 0:
        return float("nan"), float("nan")
    z = float(stats.norm.ppf(0.5 + level / 2))
    phat = k / n
    denom = 1 + z**2 / n
    centre = (phat + z**2 / (2 * n)) / denom
    half = z * np.sqrt(phat * (1 - phat) / n + z**2 / (4 * n**2)) / denom
    return float(max(0.0, centre - half)), float(min(1.0, centre + half))


def operating_point(confusion: list[list[int]], threshold: float) -> dict:
    """Sensitivity and specificity at ``threshold`` with Wilson 95 % intervals.

    Parameters
    ----------
    confusion : [[TN, FP], [FN, TP]]
        From :func:`decoder.metrics.rates`.

    Returns
    -------
    point : dict
        ``threshold``, ``sensitivity``, ``sensitivity_ci95``, ``specificity``,
        ``specificity_ci95``, ``n_error``, ``n_correct`` (the contract the IRL agent reads).
    """
    (tn, fp), (fn, tp) = confusion
    n_err, n_cor = int(tp + fn), int(tn + fp)
    return {
        "threshold": float(threshold),
        "sensitivity": tp / n_err if n_err else float("nan"),
        "sensitivity_ci95": list(wilson_interval(int(tp), n_err)),
        "specificity": tn / n_cor if n_cor else float("nan"),
        "specificity_ci95": list(wilson_interval(int(tn), n_cor)),
        "n_error": n_err,
        "n_correct": n_cor,
    }


def balanced_accuracy_lower(confusion: list[list[int]], level: float = 0.95) -> float:
    """One-sided lower confidence bound of the balanced accuracy of a confusion matrix.

    Normal approximation: ``BA - z * sqrt(se(1-se)/n_error + sp(1-sp)/n_correct) / 2`` with
    each rate's Wilson-centred estimate, so that a rate of 0 or 1 still has a spread.
    """
    (tn, fp), (fn, tp) = confusion
    n1, n0 = int(tp + fn), int(tn + fp)
    if n1 == 0 or n0 == 0:
        return float("nan")
    z = float(stats.norm.ppf(level))
    se = (tp + z**2 / 2) / (n1 + z**2)
    sp = (tn + z**2 / 2) / (n0 + z**2)
    ba = (tp / n1 + tn / n0) / 2
    half = z * np.sqrt(se * (1 - se) / n1 + sp * (1 - sp) / n0) / 2
    return float(ba - half)


def status(p_value: float, balanced_accuracy_lo: float) -> str:
    """``"usable"``, ``"weak"`` or ``"unusable"`` (see the module docstring).

    ``balanced_accuracy_lo`` is the lower 95 % bound of the balanced accuracy
    (:func:`balanced_accuracy_lower` of honest, out-of-sample counts).
    """
    if not (np.isfinite(p_value) and p_value < ALPHA):
        return "unusable"
    if np.isfinite(balanced_accuracy_lo) and balanced_accuracy_lo >= USABLE_BALANCED_ACCURACY:
        return "usable"
    return "weak"


def threshold_drift(calibration: dict, evaluation: dict) -> str | None:
    """One line when sensitivity or specificity on new data fell below calibration's interval.

    Both arguments are :func:`operating_point` dictionaries; the warning fires when the new
    data's upper 95 % bound lies below calibration's lower bound (the threshold no longer fits:
    recalibrate or adapt it).
    """
    parts = []
    for key in ("sensitivity", "specificity"):
        lo_cal = calibration.get(f"{key}_ci95", [np.nan])[0]
        hi_new = evaluation.get(f"{key}_ci95", [np.nan, np.nan])[1]
        if np.isfinite(lo_cal) and np.isfinite(hi_new) and hi_new < lo_cal:
            parts.append(
                f"{key} {evaluation[key]:.2f} (calibration {calibration[key]:.2f}, "
                f"95% CI from {lo_cal:.2f})"
            )
    if not parts:
        return None
    return (
        f"the threshold {calibration['threshold']:.3f} no longer fits these recordings: "
        f"{'; '.join(parts)}; recalibrate on this session"
    )
