"""Unsupervised adaptation to a new session: Riemannian re-centring and a threshold that follows.

Between sessions the cap sits differently and impedances change, so the covariances of the
epochs drift as a whole (Zanini et al. 2018). Two corrections need no labels:

- **Re-centring** (xDAWN + tangent-space pipelines): the tangent space is taken at the
  Riemannian mean of the new session's epoch covariances instead of the calibration's. With
  the affine-invariant metric this is exactly pyRiemann's ``TLCenter`` (every domain moved to
  the identity) followed by the tangent space at the identity, applied to an already fitted
  pipeline without refitting it.
- **Threshold**: calibration called a fraction ``r`` of its epochs errors at its threshold
  (``metrics["called_error_rate"]``). On the new session the threshold becomes the
  ``1 - r`` quantile of the observed P(error), so the decoder keeps calling about as many moves
  errors instead of collapsing to "never" (sensitivity ≈ 0) when the scale of P(error) moves.
"""

from __future__ import annotations

import copy
from dataclasses import replace

import numpy as np

from decoder.errors import DecoderInputError
from decoder.model import ErrPModel

#: Fewest unlabelled epochs adaptation accepts (a covariance mean and a quantile from fewer
#: are noise).
MIN_EPOCHS = 30


def can_recentre(model: ErrPModel) -> bool:
    """Whether the pipeline has a tangent space to re-centre (the xDAWN families)."""
    steps = getattr(model.pipeline, "named_steps", {})
    return "tangent" in steps and "xdawn" in steps


def covariances(pipeline, X: np.ndarray) -> np.ndarray:
    """The covariances an xDAWN + tangent-space ``pipeline`` maps: its steps before ``tangent``."""
    return pipeline[: list(pipeline.named_steps).index("tangent")].transform(X)


def recentre(model: ErrPModel, X: np.ndarray) -> ErrPModel:
    """A copy of ``model`` whose tangent space sits at the mean of ``X``'s covariances.

    Parameters
    ----------
    model : ErrPModel
        An xDAWN + tangent-space model (:func:`can_recentre`).
    X : ndarray, shape (n_epochs, n_picks, n_times)
        Unlabelled epochs of the new session (through the model's chain).

    Returns
    -------
    adapted : ErrPModel
    """
    from pyriemann.geometry.mean import mean_riemann

    if not can_recentre(model):
        raise DecoderInputError(
            f"re-centring needs an xDAWN + tangent-space model, not {model.classifier}"
        )
    if len(X) < MIN_EPOCHS:
        raise DecoderInputError(
            f"{len(X)} unlabelled epochs are too few to re-centre (need {MIN_EPOCHS})"
        )
    pipeline = copy.deepcopy(model.pipeline)
    covs = covariances(pipeline, X)
    pipeline.named_steps["tangent"].reference_ = mean_riemann(covs)
    return replace(model, pipeline=pipeline)


def called_error_rate(p: np.ndarray, threshold: float) -> float:
    """Fraction of epochs called errors (``p >= threshold``)."""
    p = np.asarray(p, dtype=np.float64)
    return float(np.mean(p >= threshold)) if p.size else float("nan")


def follow_threshold(model: ErrPModel, p: np.ndarray) -> float:
    """Threshold that calls the calibration's fraction of errors on ``p`` (see module doc).

    Parameters
    ----------
    model : ErrPModel
        With ``metrics["called_error_rate"]``.
    p : ndarray, shape (n_epochs,)
        P(error) of unlabelled epochs of the new session.
    """
    rate = model.metrics.get("called_error_rate")
    if rate is None or not np.isfinite(rate):
        raise DecoderInputError("the model lacks its calibration's called-error rate: recalibrate")
    p = np.asarray(p, dtype=np.float64)
    if p.size < MIN_EPOCHS:
        raise DecoderInputError(
            f"{p.size} unlabelled epochs are too few to move the threshold (need {MIN_EPOCHS})"
        )
    return float(np.clip(np.quantile(p, 1.0 - rate), 0.0, 1.0))


def adapt(model: ErrPModel, X: np.ndarray) -> ErrPModel:
    """Re-centre (when the pipeline allows) and move the threshold, from unlabelled epochs."""
    adapted = recentre(model, X) if can_recentre(model) else model
    threshold = follow_threshold(adapted, adapted.p_error(X))
    metrics = dict(adapted.metrics)
    metrics["adapted"] = {
        "epochs": len(X),
        "recentred": can_recentre(model),
        "threshold_before": model.threshold,
    }
    return replace(adapted, threshold=threshold, metrics=metrics)
