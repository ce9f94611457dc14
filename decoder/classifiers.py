"""Classifier pipelines from epochs ``(n_epochs, n_channels, n_times)`` to P(error | epoch).

All are scikit-learn pipelines ending in a probabilistic classifier whose class ``1`` is
"error":

- ``"lda"``: shrinkage LDA (Ledoit-Wolf) on the decimated epochs flattened to vectors;
- ``"bins_lda"``: shrinkage LDA on the mean of each channel in 50 ms bins over the ErrP window
  (:data:`ERRP_WINDOW`, clipped to the epoch): a few dozen features where ``"lda"`` has
  hundreds, the classic time-domain ErrP decoder. Its LDA is scikit-learn's, which shrinks
  each class's covariance on its own (Ledoit-Wolf) before pooling: the rare error class, with
  fewer epochs, is shrunk more. On these few features that held out better than one shrinkage
  of the pooled covariance (:class:`ShrinkageLDA`, kept for ``"lda"``'s hundreds, where it is
  several times faster);
- ``"xdawn2_ts"``, ``"xdawn4_ts"``: xDAWN-filtered covariances (pyRiemann) with 2 or 4
  spatial filters per class of the epochs cut to the ErrP window (:class:`TimeWindow`),
  tangent-space mapping and an L2-regularised logistic regression. Two filters suit few
  trials or few channels, four suit richer data;
- ``"stack"``: the mean log-odds of ``"xdawn2_ts"``, ``"xdawn4_ts"`` and ``"bins_lda"`` (a
  spatial-covariance and a time-domain view of the same epochs, whose errors are only partly
  shared).

Every candidate but ``"lda"`` sees only the ErrP window (:data:`ERRP_WINDOW`) of the epochs:
the first 150 ms after the marker hold the sensory response that every event evokes, error or
not, which adds variance and no class difference.
"""

from __future__ import annotations

import numpy as np
from sklearn.base import BaseEstimator, ClassifierMixin, TransformerMixin
from sklearn.calibration import CalibratedClassifierCV
from sklearn.linear_model import LogisticRegression
from sklearn.pipeline import Pipeline
from sklearn.utils.validation import check_is_fitted, validate_data

from decoder.errors import DecoderInputError

#: Names accepted by :func:`make_classifier`.
CLASSIFIERS = ("lda", "bins_lda", "xdawn2_ts", "xdawn4_ts", "stack")

#: Candidates of ``classifier="auto"``, chosen by nested cross-validation; the first is
#: preferred unless another beats it significantly (``decoder.selection.SELECTION_ALPHA``). LDA on
#: the flattened epochs is left out: with a few hundred features it needs more epochs than a
#: calibration block gives and lost to xDAWN on every data set measured. ``"all"`` includes it.
AUTO_CLASSIFIERS = ("stack", "xdawn2_ts", "xdawn4_ts", "bins_lda")

#: Members of ``"stack"``.
STACK_MEMBERS = ("xdawn2_ts", "xdawn4_ts", "bins_lda")

#: Window (seconds after the marker) the candidates see, clipped to the epoch: the error
#: negativity and positivity of feedback and response ErrPs lie in it.
ERRP_WINDOW = (0.15, 0.8)

#: Width of the time-domain candidate's bins (seconds).
BIN_SECONDS = 0.05


def window_samples(
    tmin: float, sfreq: float, n_times: int, start: float, stop: float, min_samples: int
) -> tuple[int, int]:
    """Sample span ``[first, last)`` of ``start``-``stop`` s in epochs starting at ``tmin``.

    The span is clipped to the epoch; when fewer than ``min_samples`` samples remain (a window
    that misses the epoch), it is the whole epoch.
    """
    first = max(0, round((start - tmin) * sfreq))
    last = min(n_times, round((stop - tmin) * sfreq))
    if last - first < min_samples:
        return 0, n_times
    return first, last


class TimeWindow(TransformerMixin, BaseEstimator):
    """Cut epochs ``(n_epochs, n_channels, n_times)`` to a time window.

    Parameters
    ----------
    tmin : float
        Time of the epochs' first sample (seconds after the marker).
    sfreq : float
        Rate of the epochs (after decimation).
    start, stop : float
        Window in seconds after the marker, clipped to the epochs; when less than 0.1 s of
        it lies in them, the whole epoch is kept.

    Attributes
    ----------
    first_, last_ : int
        Sample span ``[first_, last_)`` kept.
    input_shape_ : tuple of int
        Shape of one epoch seen in :meth:`fit`.
    """

    def __init__(
        self,
        tmin: float = 0.0,
        sfreq: float = 64.0,
        start: float = ERRP_WINDOW[0],
        stop: float = ERRP_WINDOW[1],
    ) -> None:
        self.tmin = tmin
        self.sfreq = sfreq
        self.start = start
        self.stop = stop

    def fit(self, X, y=None):
        """Fix the span for epochs of ``X``'s length.

        Parameters
        ----------
        X : array-like, shape (n_epochs, n_channels, n_times)
        y : ignored

        Returns
        -------
        self
        """
        X = np.asarray(X, dtype=np.float64)
        if X.ndim != 3:
            raise ValueError(f"TimeWindow needs epochs (n, channels, times), got shape {X.shape}")
        min_samples = max(2, round(2 * BIN_SECONDS * self.sfreq))
        self.first_, self.last_ = window_samples(
            self.tmin, self.sfreq, X.shape[2], self.start, self.stop, min_samples
        )
        self.input_shape_ = X.shape[1:]
        return self

    def transform(self, X):
        """The epochs' samples inside the window.

        Parameters
        ----------
        X : array-like, shape (n_epochs, n_channels, n_times)

        Returns
        -------
        Xt : ndarray, shape (n_epochs, n_channels, last_ - first_)
        """
        check_is_fitted(self, "first_")
        X = np.asarray(X, dtype=np.float64)
        if X.shape[1:] != tuple(self.input_shape_):
            raise ValueError(f"epochs of shape {X.shape[1:]}, fitted on {self.input_shape_}")
        return X[:, :, self.first_ : self.last_]

    def __sklearn_tags__(self):
        tags = super().__sklearn_tags__()
        tags.input_tags.three_d_array = True
        return tags


class EpochVectorizer(TransformerMixin, BaseEstimator):
    """Flatten epochs ``(n_epochs, n_channels, n_times)`` to ``(n_epochs, n_channels * n_times)``.

    Two-dimensional input passes through unchanged, so the transformer also works on features.

    Attributes
    ----------
    n_features_in_ : int
        Number of flattened features seen in :meth:`fit`.
    input_shape_ : tuple of int
        Shape of one sample seen in :meth:`fit`.
    """

    def fit(self, X, y=None):
        """Record the input shape.

        Parameters
        ----------
        X : array-like, shape (n_epochs, n_channels, n_times) or (n_epochs, n_features)
        y : ignored

        Returns
        -------
        self
        """
        X = self._validate(X, reset=True)
        return self

    def transform(self, X):
        """Flatten ``X``.

        Parameters
        ----------
        X : array-like, shape (n_epochs, n_channels, n_times) or (n_epochs, n_features)

        Returns
        -------
        Xt : ndarray, shape (n_epochs, n_channels * n_times)
        """
        check_is_fitted(self, "input_shape_")
        return self._validate(X, reset=False)

    def _validate(self, X, reset: bool) -> np.ndarray:
        X = np.asarray(X) if not hasattr(X, "shape") else X
        shape = tuple(np.shape(X)[1:])
        if reset:
            self.input_shape_ = shape
        elif shape != self.input_shape_ and len(shape) > 1:
            raise ValueError(f"epochs of shape {shape}, fitted on {self.input_shape_}")
        if len(shape) > 1:
            X = np.asarray(X, dtype=np.float64).reshape(len(X), -1)
        return validate_data(self, X, reset=reset, dtype=np.float64)

    def __sklearn_tags__(self):
        tags = super().__sklearn_tags__()
        tags.input_tags.three_d_array = True
        return tags


class BinMeans(TransformerMixin, BaseEstimator):
    """Mean of each channel in consecutive time bins: ``(n, n_ch, n_times) -> (n, n_ch * n_bins)``.

    Parameters
    ----------
    tmin : float
        Time of the epochs' first sample (seconds after the marker).
    sfreq : float
        Rate of the epochs (after decimation).
    start, stop : float
        Span the bins cover, clipped to the epochs; when less than two bins fit, the whole
        epoch is used.
    width : float
        Bin width in seconds.

    Attributes
    ----------
    edges_ : ndarray of int, shape (n_bins + 1,)
        Sample index of each bin edge.
    n_features_in_ : int
    """

    def __init__(
        self,
        tmin: float = 0.0,
        sfreq: float = 64.0,
        start: float = ERRP_WINDOW[0],
        stop: float = ERRP_WINDOW[1],
        width: float = BIN_SECONDS,
    ) -> None:
        self.tmin = tmin
        self.sfreq = sfreq
        self.start = start
        self.stop = stop
        self.width = width

    def fit(self, X, y=None):
        """Fix the bin edges for epochs of ``X``'s length.

        Parameters
        ----------
        X : array-like, shape (n_epochs, n_channels, n_times)
        y : ignored

        Returns
        -------
        self
        """
        X = np.asarray(X, dtype=np.float64)
        if X.ndim != 3:
            raise ValueError(f"BinMeans needs epochs (n, channels, times), got shape {X.shape}")
        n_times = X.shape[2]
        step = max(1, round(self.width * self.sfreq))
        first, last = window_samples(self.tmin, self.sfreq, n_times, self.start, self.stop,
                                     2 * step)  # fmt: skip
        step = min(step, n_times)  # an epoch shorter than one bin is one bin
        n_bins = max(1, (last - first) // step)
        self.edges_ = first + step * np.arange(n_bins + 1)
        self.n_features_in_ = X.shape[1] * n_times
        self.input_shape_ = X.shape[1:]
        return self

    def transform(self, X):
        """Bin means, channel-major.

        Parameters
        ----------
        X : array-like, shape (n_epochs, n_channels, n_times)

        Returns
        -------
        features : ndarray, shape (n_epochs, n_channels * n_bins)
        """
        check_is_fitted(self, "edges_")
        X = np.asarray(X, dtype=np.float64)
        if X.shape[1:] != tuple(self.input_shape_):
            raise ValueError(f"epochs of shape {X.shape[1:]}, fitted on {self.input_shape_}")
        sums = np.add.reduceat(X[:, :, self.edges_[0] : self.edges_[-1]],
                               self.edges_[:-1] - self.edges_[0], axis=2)  # fmt: skip
        return (sums / np.diff(self.edges_)).reshape(len(X), -1)

    def __sklearn_tags__(self):
        tags = super().__sklearn_tags__()
        tags.input_tags.three_d_array = True
        return tags


class MeanLogOdds(ClassifierMixin, BaseEstimator):
    """Average of several fitted classifiers' log-odds of class ``1`` (a soft vote).

    Parameters
    ----------
    estimators : list of (str, estimator)
        Unfitted probabilistic classifiers, cloned at :meth:`fit`.

    Attributes
    ----------
    estimators_ : list of estimator
    classes_ : ndarray
    """

    def __init__(self, estimators=None) -> None:
        self.estimators = estimators

    def fit(self, X, y):
        """Fit a clone of every member on ``(X, y)``.

        Returns
        -------
        self
        """
        from sklearn.base import clone

        self.estimators_ = [clone(e).fit(X, y) for _, e in self.estimators]
        self.classes_ = self.estimators_[0].classes_
        return self

    def decision_function(self, X):
        """Mean log-odds of ``classes_[1]`` over the members.

        Returns
        -------
        scores : ndarray, shape (n_samples,)
        """
        from scipy.special import logit

        check_is_fitted(self, "estimators_")
        eps = 1e-6
        logits = [logit(np.clip(e.predict_proba(X)[:, 1], eps, 1 - eps)) for e in self.estimators_]
        return np.mean(logits, axis=0)

    def predict_proba(self, X):
        """Probabilities from the mean log-odds.

        Returns
        -------
        proba : ndarray, shape (n_samples, 2)
        """
        from scipy.special import expit

        p1 = expit(self.decision_function(X))
        return np.column_stack([1 - p1, p1])

    def predict(self, X):
        """Most probable class.

        Returns
        -------
        labels : ndarray, shape (n_samples,)
        """
        return self.classes_[(self.decision_function(X) > 0).astype(int)]

    def __sklearn_tags__(self):
        tags = super().__sklearn_tags__()
        tags.input_tags.three_d_array = True
        return tags


class ShrinkageLDA(ClassifierMixin, BaseEstimator):
    """Linear discriminant analysis with a Ledoit-Wolf shrunk pooled covariance.

    Like scikit-learn's ``LinearDiscriminantAnalysis(solver="lsqr", shrinkage="auto")``
    except that the shrinkage is estimated once on the pooled within-class data (scikit-learn
    shrinks each class covariance separately); several times faster on a few hundred
    features, which matters because calibration cross-validates it many times.

    Attributes
    ----------
    classes_ : ndarray, shape (n_classes,)
    coef_ : ndarray, shape (n_classes, n_features)
    intercept_ : ndarray, shape (n_classes,)
    shrinkage_ : float
        Ledoit-Wolf shrinkage of the standardised covariance.
    n_features_in_ : int
    """

    def fit(self, X, y):
        """Fit class means and the shrunk pooled covariance.

        Parameters
        ----------
        X : array-like, shape (n_samples, n_features)
        y : array-like, shape (n_samples,)

        Returns
        -------
        self
        """
        from sklearn.covariance import ledoit_wolf_shrinkage
        from sklearn.utils.multiclass import check_classification_targets

        X, y = validate_data(self, X, y, dtype=np.float64)
        check_classification_targets(y)
        self.classes_, yi = np.unique(y, return_inverse=True)
        if len(self.classes_) < 2:
            raise ValueError("ShrinkageLDA needs at least two classes, got 1 class")
        counts = np.bincount(yi)
        means = np.array([X[yi == k].mean(axis=0) for k in range(len(self.classes_))])
        Xc = X - means[yi]
        std = Xc.std(axis=0)
        std[std == 0] = 1.0
        Z = Xc / std
        self.shrinkage_ = float(ledoit_wolf_shrinkage(Z, assume_centered=True))
        emp = Z.T @ Z / len(Z)
        mu = np.trace(emp) / emp.shape[0]
        cov = (1 - self.shrinkage_) * emp
        cov.flat[:: cov.shape[0] + 1] += self.shrinkage_ * mu
        # Solve in standardised units, then map back: S = D C D, S^-1 m = D^-1 C^-1 D^-1 m.
        w = np.linalg.solve(cov, (means / std).T).T / std
        priors = counts / counts.sum()
        self.coef_ = w
        self.intercept_ = -0.5 * np.einsum("ij,ij->i", means, w) + np.log(priors)
        return self

    def decision_function(self, X):
        """Class scores; for two classes, the log-odds of ``classes_[1]``.

        Returns
        -------
        scores : ndarray, shape (n_samples,) or (n_samples, n_classes)
        """
        check_is_fitted(self, "coef_")
        X = validate_data(self, X, reset=False, dtype=np.float64)
        scores = X @ self.coef_.T + self.intercept_
        if len(self.classes_) == 2:
            return scores[:, 1] - scores[:, 0]
        return scores

    def predict_proba(self, X):
        """Posterior class probabilities.

        Returns
        -------
        proba : ndarray, shape (n_samples, n_classes)
        """
        from scipy.special import expit, softmax

        d = self.decision_function(X)
        if d.ndim == 1:
            p1 = expit(d)
            return np.column_stack([1 - p1, p1])
        return softmax(d, axis=1)

    def predict(self, X):
        """Most probable class.

        Returns
        -------
        labels : ndarray, shape (n_samples,)
        """
        check_is_fitted(self, "coef_")
        return self.classes_[np.argmax(self.predict_proba(X), axis=1)]


def make_classifier(
    name: str, n_channels: int, tmin: float = 0.0, sfreq: float = 64.0
) -> Pipeline | MeanLogOdds:
    """Build an unfitted classifier pipeline.

    Parameters
    ----------
    name : {"lda", "bins_lda", "xdawn2_ts", "xdawn4_ts", "stack"}
        Pipeline family.
    n_channels : int
        Channels per epoch (bounds the number of xDAWN filters).
    tmin, sfreq : float
        Time of the epochs' first sample and their rate (place the time-domain bins).

    Returns
    -------
    pipeline : sklearn.pipeline.Pipeline
        Input ``(n_epochs, n_channels, n_times)``; ``predict_proba(X)[:, 1]`` is P(error).
    """
    if name == "lda":
        # LDA on hundreds of features gives near-0/1 probabilities whose scale changes between
        # the cross-validation folds and the final fit, so a threshold chosen on out-of-fold
        # probabilities would not transfer; Platt scaling on internal folds fixes the scale.
        lda = ShrinkageLDA()
        return Pipeline(
            [
                ("vectorize", EpochVectorizer()),
                ("lda", CalibratedClassifierCV(lda, method="sigmoid", cv=3)),
            ]
        )
    if name == "bins_lda":
        # A few dozen features: LDA's probabilities keep their scale between folds and the
        # final fit, so no Platt step is needed (unlike "lda").
        from sklearn.discriminant_analysis import LinearDiscriminantAnalysis

        return Pipeline(
            [
                ("bins", BinMeans(tmin=float(tmin), sfreq=float(sfreq))),
                ("lda", LinearDiscriminantAnalysis(solver="lsqr", shrinkage="auto")),
            ]
        )
    if name == "stack":
        return MeanLogOdds(
            [(m, make_classifier(m, n_channels, tmin, sfreq)) for m in STACK_MEMBERS]
        )
    if name in ("xdawn2_ts", "xdawn4_ts"):
        from pyriemann.estimation import XdawnCovariances
        from pyriemann.tangentspace import TangentSpace

        from decoder.covariance import ledoit_wolf_covariance

        return Pipeline(
            [
                ("window", TimeWindow(tmin=float(tmin), sfreq=float(sfreq))),
                (
                    "xdawn",
                    XdawnCovariances(
                        nfilter=min(int(name[5]), n_channels),
                        # scikit-learn's Ledoit-Wolf without its per-call overhead, for the
                        # epochs' covariances and for the xDAWN filters' (same estimator)
                        estimator=ledoit_wolf_covariance,
                        xdawn_estimator=ledoit_wolf_covariance,
                    ),
                ),
                # The reference point is the log-Euclidean mean (one matrix log per epoch)
                # rather than the affine-invariant one (an iteration of them): the map stays
                # Riemannian and the P300 held-out AUCs are the same to the third decimal
                # (bench/bench_heldout.py), at a quarter less calibration time.
                ("tangent", TangentSpace(metric={"mean": "logeuclid", "map": "riemann"})),
                ("logreg", LogisticRegression(C=1.0, max_iter=1000)),
            ]
        )
    raise DecoderInputError(f"unknown classifier {name!r}: choose one of {', '.join(CLASSIFIERS)}")


def p_error(pipeline, X: np.ndarray) -> np.ndarray:
    """P(error | epoch) for each epoch: the probability of class ``1``.

    Parameters
    ----------
    pipeline : fitted classifier
    X : ndarray, shape (n_epochs, n_channels, n_times)

    Returns
    -------
    p : ndarray, shape (n_epochs,)
    """
    classes = list(pipeline.classes_)
    return pipeline.predict_proba(X)[:, classes.index(1)]
