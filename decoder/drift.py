"""Has the decoder's score distribution drifted from calibration's?

Calibration stores the normal model of its out-of-fold log-odds ``logit(P(error))`` per class
(:func:`decoder.metrics.score_model`: means ``m1`` (error), ``m0`` (correct) and a pooled
``sd``). While the decoder still fits the EEG, a run of new scores is a mixture

    s ~ pi * N(m1, sd^2) + (1 - pi) * N(m0, sd^2)

for *some* share of errors ``pi`` (which the moves decide, not the decoder). Two checks, one
per situation:

* **without labels** (a live session): :func:`mixture_drift` fits ``pi`` by maximum likelihood
  and tests the scores against the fitted mixture with the Kolmogorov-Smirnov distance. Scores
  that moved beyond both class means, that shrank towards one value (a gain or impedance
  change flattens every epoch), or that spread far wider than calibration's do not fit any
  mixture, whatever ``pi``. A change that only looks like "more errors" or "fewer errors"
  cannot be told from the moves' own error share without labels, and is not claimed.
* **with labels** (``errp-irl evaluate``): :func:`labelled_drift` tests each class's scores
  against its own calibration normal.

A check fires only when the distance is both significant (``p < DRIFT_ALPHA``) and material
(``D >= DRIFT_MIN_DISTANCE``), so that a long stationary session, whose scores are never
exactly normal, stays quiet; the p-value counts the calibration's own epochs too (the class
normals are estimates from them, and the final model scores a little more confidently than
the out-of-fold models whose scores they were fitted on). :class:`ScoreDriftMonitor` runs
both checks over an online session's most recent moves and says once per episode that the
scores drifted.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Mapping
from dataclasses import asdict, dataclass

import numpy as np
from scipy import stats

from decoder.metrics import SCORE_CLIP

#: Significance of a drift (the check runs after every move: a strict level).
DRIFT_ALPHA = 1e-3

#: Smallest Kolmogorov-Smirnov distance called a drift (a material change of the scores).
DRIFT_MIN_DISTANCE = 0.25

#: Decoded moves the online check looks at (the most recent ones).
DRIFT_WINDOW = 60

#: Decoded moves before the online check first runs.
DRIFT_MIN_SCORES = 40

#: Labelled moves the online labelled check looks at (the most recent ones).
DRIFT_LABELLED_WINDOW = 150

#: Labelled moves of each class before the online labelled check first runs.
DRIFT_MIN_PER_CLASS = 10

#: Grid of error shares the mixture fit searches.
_PI_GRID = np.linspace(0.0, 1.0, 201)


@dataclass(frozen=True)
class DriftTest:
    """One drift check's result.

    ``distance`` is the Kolmogorov-Smirnov distance to the fitted model, ``p_value`` its
    p-value (the share ``pi`` fitted on the same scores makes it conservative), ``pi`` the
    fitted share of errors (``None`` with labels), ``shift_sd`` the scores' mean minus the
    model's, in calibration standard deviations, ``spread`` their standard deviation over the
    model's.
    """

    n: int
    distance: float
    p_value: float
    pi: float | None
    shift_sd: float
    spread: float
    drifted: bool

    def to_dict(self) -> dict:
        return asdict(self)

    def describe(self) -> str:
        """What moved, in words (for the warning)."""
        if self.spread < 0.6:
            what = f"narrowed to {self.spread:.2f}x calibration's spread"
        elif self.spread > 1.6:
            what = f"widened to {self.spread:.2f}x calibration's spread"
        else:
            side = "error" if self.shift_sd > 0 else "correct"
            what = f"moved {abs(self.shift_sd):.2f} SD towards {side}"
        return (
            f"the decoder's scores of the last {self.n} moves {what} and fit no mix of "
            f"calibration's two classes (KS distance {self.distance:.2f}, p = {self.p_value:.1g})"
        )


def log_odds(p: np.ndarray) -> np.ndarray:
    """``logit(P(error))`` clipped as :func:`decoder.metrics.score_model` clips."""
    q = np.clip(np.asarray(p, dtype=np.float64), SCORE_CLIP, 1.0 - SCORE_CLIP)
    return np.log(q / (1.0 - q))


def _reference(model: Mapping) -> tuple[float, float, float]:
    return float(model["mean_error"]), float(model["mean_correct"]), float(model["sd"])


def _ks(sample: np.ndarray, cdf, n_reference: float) -> tuple[float, float]:
    """Kolmogorov-Smirnov distance of ``sample`` to a reference ``cdf`` fitted on
    ``n_reference`` calibration epochs, and its p-value.

    The reference is itself an estimate: the p-value is the two-sample one, on the effective
    size ``n m / (n + m)``, so that a short calibration's uncertain means do not pass for a
    drift of the new scores.
    """
    # Only kstest's distance is used (the p-value is the two-sample one below): the asymptotic
    # method skips the exact one-sample p-value, the costliest step of the check.
    distance = float(stats.kstest(sample, cdf, method="asymp").statistic)
    n = sample.size
    m = float(n_reference) if n_reference and np.isfinite(n_reference) else np.inf
    n_eff = n if not np.isfinite(m) else n * m / (n + m)
    return distance, float(stats.kstwo.sf(distance, max(1, round(n_eff))))


def _verdict(distance: float, p_value: float) -> bool:
    return bool(p_value < DRIFT_ALPHA and distance >= DRIFT_MIN_DISTANCE)


def mixture_drift(p_error: np.ndarray, score_model: Mapping) -> DriftTest:
    """Label-free check: do the scores fit a mixture of calibration's two classes?

    Parameters
    ----------
    p_error : ndarray, shape (n,)
        Decoded P(error) of new epochs (non-finite values are ignored).
    score_model : mapping
        ``metrics["score_model"]`` of the model that decoded them.
    """
    s = log_odds(np.asarray(p_error, dtype=np.float64)[np.isfinite(p_error)])
    m1, m0, sd = _reference(score_model)
    if s.size == 0:
        return DriftTest(0, 0.0, 1.0, None, 0.0, 1.0, False)
    f1 = stats.norm.pdf(s, m1, sd)
    f0 = stats.norm.pdf(s, m0, sd)
    loglik = np.log(np.outer(_PI_GRID, f1) + np.outer(1.0 - _PI_GRID, f0) + 1e-300).sum(axis=1)
    pi = float(_PI_GRID[int(np.argmax(loglik))])

    def cdf(x: np.ndarray) -> np.ndarray:
        return pi * stats.norm.cdf(x, m1, sd) + (1.0 - pi) * stats.norm.cdf(x, m0, sd)

    n_ref = float(score_model.get("n_error", np.inf)) + float(score_model.get("n_correct", 0))
    distance, p_value = _ks(s, cdf, n_ref)
    mean = pi * m1 + (1.0 - pi) * m0
    model_sd = np.sqrt(sd**2 + pi * (1.0 - pi) * (m1 - m0) ** 2)
    spread = float(np.std(s, ddof=1) / model_sd) if s.size > 1 else 1.0
    return DriftTest(
        int(s.size),
        distance,
        p_value,
        pi,
        float((s.mean() - mean) / sd),
        spread,
        _verdict(distance, p_value),
    )


def labelled_drift(
    p_error: np.ndarray, y: np.ndarray, score_model: Mapping
) -> dict[str, DriftTest]:
    """With labels: each class's scores against its own calibration normal.

    Returns
    -------
    tests : dict
        ``"error"`` and ``"correct"`` (a class without epochs is left out).
    """
    p = np.asarray(p_error, dtype=np.float64)
    y = np.asarray(y).astype(bool)
    keep = np.isfinite(p)
    s, y = log_odds(p[keep]), y[keep]
    m1, m0, sd = _reference(score_model)
    out = {}
    for name, mask, mean in (("error", y, m1), ("correct", ~y, m0)):
        if not mask.any():
            continue
        n_ref = float(score_model.get(f"n_{name}", np.inf))
        distance, p_value = _ks(s[mask], stats.norm(mean, sd).cdf, n_ref)
        spread = float(np.std(s[mask], ddof=1) / sd) if mask.sum() > 1 else 1.0
        out[name] = DriftTest(
            int(mask.sum()),
            distance,
            p_value,
            None,
            float((s[mask].mean() - mean) / sd),
            spread,
            _verdict(distance, p_value),
        )
    return out


def labelled_drift_warning(
    p_error: np.ndarray, y: np.ndarray, score_model: Mapping, threshold: float
) -> str | None:
    """One line when a class's scores on new recordings left calibration's distribution."""
    tests = labelled_drift(p_error, y, score_model)
    parts = [
        f"{name} epochs' scores moved {t.shift_sd:+.2f} SD, spread {t.spread:.2f}x "
        f"(KS distance {t.distance:.2f}, p = {t.p_value:.1g})"
        for name, t in tests.items()
        if t.drifted
    ]
    if not parts:
        return None
    return (
        f"the decoder's scores drifted from calibration: {'; '.join(parts)}; the threshold "
        f"{threshold:.3f} no longer fits: recalibrate on this session"
    )


class ScoreDriftMonitor:
    """Both checks over an online session's most recent decoded moves.

    The label-free check (:func:`mixture_drift`) runs over the last ``window`` decoded moves;
    when the session knows what moves were errors (a ground-truth stream, labels the agent
    has settled), :meth:`add_truth` feeds the labelled check (:func:`labelled_drift`) over the
    last ``labelled_window`` labelled moves. Each says once per episode that the scores
    drifted; an episode ends when the scores fit again.

    Parameters
    ----------
    score_model : mapping
        The model's ``metrics["score_model"]``.
    window, min_scores : int
        Moves the label-free check looks at, and moves before it first runs.
    labelled_window, min_per_class : int
        Labelled moves the labelled check looks at, and moves of each class before it runs.
    """

    def __init__(
        self,
        score_model: Mapping,
        *,
        window: int = DRIFT_WINDOW,
        min_scores: int = DRIFT_MIN_SCORES,
        labelled_window: int = DRIFT_LABELLED_WINDOW,
        min_per_class: int = DRIFT_MIN_PER_CLASS,
    ) -> None:
        _reference(score_model)  # refuses an incomplete model now, not mid-session
        self.score_model = dict(score_model)
        self.min_scores = int(min_scores)
        self.min_per_class = int(min_per_class)
        self._scores: deque[float] = deque(maxlen=int(window))
        self._labelled: deque[tuple[float, bool]] = deque(maxlen=int(labelled_window))
        self._p: dict[int, float] = {}
        self._truth: dict[int, bool] = {}
        self.n_seen = 0
        self.n_labelled = 0
        self.last: DriftTest | None = None
        self.last_labelled: dict[str, DriftTest] = {}
        self.episodes: list[dict] = []
        self._in_drift = {"unlabelled": False, "labelled": False}

    def update(self, move_id: int, p_error: float) -> str | None:
        """Add one decoded move; the warning when a drift episode starts, else ``None``."""
        if not np.isfinite(p_error):
            return None
        self._scores.append(float(p_error))
        self.n_seen += 1
        warning = None
        if len(self._scores) >= self.min_scores:
            test = mixture_drift(np.fromiter(self._scores, float), self.score_model)
            self.last = test
            if self._episode("unlabelled", test.drifted, test.p_value, test.to_dict()):
                warning = test.describe()
        if move_id in self._truth:
            return self._pair(move_id, float(p_error), self._truth.pop(move_id)) or warning
        self._p[int(move_id)] = float(p_error)
        return warning

    def add_truth(self, move_id: int, error: bool) -> str | None:
        """What move ``move_id`` really was; the warning when a labelled episode starts."""
        if move_id in self._p:
            return self._pair(move_id, self._p.pop(move_id), bool(error))
        self._truth[int(move_id)] = bool(error)
        return None

    def _pair(self, move_id: int, p_error: float, error: bool) -> str | None:
        self._labelled.append((p_error, error))
        self.n_labelled += 1
        p = np.array([v for v, _ in self._labelled])
        y = np.array([e for _, e in self._labelled])
        if min(int(y.sum()), int((~y).sum())) < self.min_per_class:
            return None
        tests = labelled_drift(p, y, self.score_model)
        self.last_labelled = tests
        drifted = any(t.drifted for t in tests.values())
        worst = min(t.p_value for t in tests.values())
        detail = {k: t.to_dict() for k, t in tests.items()}
        if not self._episode("labelled", drifted, worst, detail):
            return None
        parts = [
            f"{name} moves' scores moved {t.shift_sd:+.2f} SD, spread {t.spread:.2f}x "
            f"(KS distance {t.distance:.2f}, p = {t.p_value:.1g})"
            for name, t in tests.items()
            if t.drifted
        ]
        return (
            f"the decoder's scores of the last {len(y)} labelled moves drifted from "
            f"calibration: {'; '.join(parts)}"
        )

    def _episode(self, kind: str, drifted: bool, p_value: float, detail: dict) -> bool:
        """Whether an episode of ``kind`` starts now (and keep it)."""
        if drifted and not self._in_drift[kind]:
            self._in_drift[kind] = True
            self.episodes.append({"check": kind, "at_decoded_move": self.n_seen, "test": detail})
            return True
        if not drifted and p_value > 0.1:
            self._in_drift[kind] = False  # the scores fit again: a later drift is a new one
        return False

    def report(self) -> dict:
        """For a summary: the episodes that fired, and each check's last test."""
        return {
            "decoded_moves": self.n_seen,
            "labelled_moves": self.n_labelled,
            "episodes": list(self.episodes),
            "last_unlabelled": None if self.last is None else self.last.to_dict(),
            "last_labelled": {k: t.to_dict() for k, t in self.last_labelled.items()} or None,
        }
