"""Scores of a binary error/correct decoder: ROC-AUC with DeLong interval, threshold, rates."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from scipy import stats


def auc_delong(y: np.ndarray, p: np.ndarray, level: float = 0.95) -> tuple[float, float, float]:
    """ROC-AUC and its DeLong confidence interval.

    Parameters
    ----------
    y : ndarray of {0, 1}, shape (n,)
        1 = error.
    p : ndarray, shape (n,)
        Scores (higher = more likely error).
    level : float
        Coverage of the interval.

    Returns
    -------
    auc, low, high : float
        ``nan`` for all three when one class is absent.
    """
    y = np.asarray(y).astype(bool)
    p = np.asarray(p, dtype=np.float64)
    pos, neg = p[y], p[~y]
    m, n = pos.size, neg.size
    if m == 0 or n == 0:
        return float("nan"), float("nan"), float("nan")
    # Midranks give the Mann-Whitney statistic and DeLong's structural components
    # (DeLong, DeLong & Clarke-Pearson 1988; the fast form of Sun & Xu 2014).
    r_all = stats.rankdata(np.concatenate([pos, neg]))
    r_pos = stats.rankdata(pos)
    r_neg = stats.rankdata(neg)
    auc = (r_all[:m].sum() - m * (m + 1) / 2) / (m * n)
    v10 = (r_all[:m] - r_pos) / n
    v01 = 1.0 - (r_all[m:] - r_neg) / m
    s10 = v10.var(ddof=1) if m > 1 else 0.0
    s01 = v01.var(ddof=1) if n > 1 else 0.0
    se = np.sqrt(s10 / m + s01 / n)
    z = stats.norm.ppf(0.5 + level / 2)
    return float(auc), float(max(0.0, auc - z * se)), float(min(1.0, auc + z * se))


def auc_difference_z(y: np.ndarray, p_a: np.ndarray, p_b: np.ndarray) -> float:
    """How many standard errors ROC-AUC of ``p_b`` exceeds that of ``p_a`` on the same epochs.

    DeLong's test for two correlated ROC curves (DeLong, DeLong & Clarke-Pearson 1988): the
    variance of the difference comes from the paired structural components of both scores,
    so two decoders that rank most epochs alike are told apart by far less than their two
    separate intervals suggest. ``z > 1.645`` is a one-sided 5 % test that ``p_b`` is better.

    Parameters
    ----------
    y : ndarray of {0, 1}, shape (n,)
    p_a, p_b : ndarray, shape (n,)
        Two scores of the same epochs.

    Returns
    -------
    z : float
        ``0.0`` when a class is missing or the scores rank every pair alike; ``+-inf`` when
        the AUCs differ with no variance.
    """
    y = np.asarray(y).astype(bool)
    m, n = int(y.sum()), int((~y).sum())
    if m < 2 or n < 2:
        return 0.0
    parts = []
    for p in (p_a, p_b):
        p = np.asarray(p, dtype=np.float64)
        pos, neg = p[y], p[~y]
        r_all = stats.rankdata(np.concatenate([pos, neg]))
        parts.append(((r_all[:m] - stats.rankdata(pos)) / n,
                      1.0 - (r_all[m:] - stats.rankdata(neg)) / m))  # fmt: skip
    d10, d01 = parts[1][0] - parts[0][0], parts[1][1] - parts[0][1]
    diff = float(d10.mean())  # = AUC(b) - AUC(a)
    se = float(np.sqrt(d10.var(ddof=1) / m + d01.var(ddof=1) / n))
    if se == 0.0:
        return 0.0 if diff == 0.0 else float(np.copysign(np.inf, diff))
    return diff / se


def auc_of_labels(p: np.ndarray) -> Callable[[np.ndarray], float]:
    """The ROC-AUC of fixed scores ``p`` as a function of the labels, for permutation tests.

    The midranks of ``p`` are computed once; each call then sums those of the error epochs.
    The value equals ``auc_delong(y, p)[0]`` exactly (the same ranks, summed in the same
    order), at a fraction of the cost of ranking three times per permutation.

    Parameters
    ----------
    p : ndarray, shape (n,)
        Scores (higher = more likely error).

    Returns
    -------
    auc : callable
        ``auc(y)`` for labels ``y`` of {0, 1}, shape (n,); ``nan`` when one class is absent.
    """
    ranks = stats.rankdata(np.asarray(p, dtype=np.float64))

    def auc(y: np.ndarray) -> float:
        y = np.asarray(y).astype(bool)
        m = int(y.sum())
        n = y.size - m
        if m == 0 or n == 0:
            return float("nan")
        return float((ranks[y].sum() - m * (m + 1) / 2) / (m * n))

    return auc


def choose_threshold(
    y: np.ndarray, p: np.ndarray, target_specificity: float | None = None
) -> float:
    """Threshold on P(error): best balanced accuracy, or the lowest reaching a specificity.

    Parameters
    ----------
    y : ndarray of {0, 1}
        1 = error.
    p : ndarray
        Out-of-fold P(error).
    target_specificity : float or None
        When given, the smallest threshold whose specificity (correct moves called correct)
        is at least this.

    Returns
    -------
    threshold : float
        A move is called an error when ``p >= threshold``.
    """
    y = np.asarray(y).astype(bool)
    p = np.asarray(p, dtype=np.float64)
    candidates = np.unique(np.concatenate([p, [np.inf]]))
    best, best_score = 0.5, -np.inf
    for t in candidates:
        pred = p >= t
        sens = pred[y].mean() if y.any() else 0.0
        spec = (~pred[~y]).mean() if (~y).any() else 0.0
        if target_specificity is not None:
            if spec >= target_specificity:
                return float(t)
            continue
        score = (sens + spec) / 2
        if score > best_score:
            best, best_score = float(t), score
    return best


def rates(y: np.ndarray, p: np.ndarray, threshold: float) -> dict:
    """Balanced accuracy, sensitivity, specificity and confusion counts at a threshold.

    Returns
    -------
    scores : dict
        ``balanced_accuracy``, ``sensitivity``, ``specificity`` and ``confusion``
        ``[[TN, FP], [FN, TP]]`` (rows: true correct, true error).
    """
    y = np.asarray(y).astype(bool)
    pred = np.asarray(p) >= threshold
    tp = int((pred & y).sum())
    fn = int((~pred & y).sum())
    tn = int((~pred & ~y).sum())
    fp = int((pred & ~y).sum())
    sens = tp / (tp + fn) if tp + fn else float("nan")
    spec = tn / (tn + fp) if tn + fp else float("nan")
    return {
        "balanced_accuracy": float((sens + spec) / 2),
        "sensitivity": float(sens),
        "specificity": float(spec),
        "confusion": [[tn, fp], [fn, tp]],
    }


def platt_fit(y: np.ndarray, p: np.ndarray) -> dict:
    """Platt scaling of out-of-fold P(error): ``expit(a * logit(p) + b)`` fitted to ``y``.

    Returns
    -------
    platt : dict
        ``a`` and ``b`` (``a = 1, b = 0`` leaves ``p`` as it is; returned when ``y`` holds
        one class).
    """
    from scipy.special import logit
    from sklearn.linear_model import LogisticRegression

    y = np.asarray(y).astype(int)
    if len(np.unique(y)) < 2:
        return {"a": 1.0, "b": 0.0}
    z = logit(np.clip(np.asarray(p, dtype=np.float64), 1e-6, 1 - 1e-6))[:, None]
    lr = LogisticRegression(C=1e4, max_iter=1000).fit(z, y)
    return {"a": float(lr.coef_[0, 0]), "b": float(lr.intercept_[0])}


def platt_apply(platt: dict, p: np.ndarray) -> np.ndarray:
    """Calibrated P(error) from raw P(error) with :func:`platt_fit`'s parameters."""
    from scipy.special import expit, logit

    z = logit(np.clip(np.asarray(p, dtype=np.float64), 1e-6, 1 - 1e-6))
    return expit(platt["a"] * z + platt["b"])


#: Probabilities are clipped to [SCORE_CLIP, 1 − SCORE_CLIP] before their log-odds are taken
#: (the agent's ``agent.decoder_belief.PROB_CLIP`` reads decoded probabilities the same way).
SCORE_CLIP = 1e-4


def score_model(y: np.ndarray, p: np.ndarray) -> dict:
    """Per-class mean and pooled standard deviation of the log-odds logit(p).

    On out-of-fold probabilities this is the equal-variance normal model of the decoder's
    scores that the online agent refits in the session (``agent.evidence``).

    Returns
    -------
    model : dict
        ``mean_error``, ``mean_correct``, ``sd`` (pooled, ddof 2), ``n_error``, ``n_correct``.
    """
    y = np.asarray(y).astype(bool)
    q = np.clip(np.asarray(p, dtype=float), SCORE_CLIP, 1.0 - SCORE_CLIP)
    s = np.log(q / (1.0 - q))
    m1, m0 = float(s[y].mean()), float(s[~y].mean())
    resid = np.concatenate([s[y] - m1, s[~y] - m0])
    sd = float(np.sqrt(resid @ resid / max(resid.size - 2, 1)))
    return {
        "mean_error": m1,
        "mean_correct": m0,
        "sd": max(sd, 1e-6),
        "n_error": int(y.sum()),
        "n_correct": int((~y).sum()),
    }
