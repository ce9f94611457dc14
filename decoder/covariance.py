"""Ledoit-Wolf covariance of one epoch, without scikit-learn's per-call overhead.

xDAWN covariances estimate one shrunk covariance per epoch; through
``sklearn.covariance.ledoit_wolf`` each costs ~10 ms of parameter validation for an 8 × 8
matrix, which made a cross-validation of 1,100 epochs take seconds and the permutation test of
calibration minutes. This is the same estimator (same formula as scikit-learn's, equal to
rounding error: ``tests/decoder/test_classifiers.py``) in plain numpy, passed to pyRiemann's
``XdawnCovariances(estimator=...)``.
"""

from __future__ import annotations

import numpy as np


def ledoit_wolf_covariance(X: np.ndarray) -> np.ndarray:
    """Ledoit-Wolf shrunk covariance of one multichannel epoch.

    Parameters
    ----------
    X : ndarray, shape (n_channels, n_times)

    Returns
    -------
    cov : ndarray, shape (n_channels, n_channels)
    """
    Z = np.asarray(X, dtype=np.float64).T
    Z = Z - Z.mean(axis=0)
    n, p = Z.shape
    if p == 1:
        return np.atleast_2d((Z**2).mean())
    emp = Z.T @ Z / n
    mu = np.trace(emp) / p
    # sum_ij sum_t z_ti^2 z_tj^2 = sum_t (sum_i z_ti^2)^2: O(p n), not a p x p product
    beta_ = float((((Z**2).sum(axis=1)) ** 2).sum())
    delta_ = float(((Z.T @ Z) ** 2).sum()) / n**2
    beta = (beta_ / n - delta_) / (p * n)
    delta = (delta_ - 2.0 * mu * np.trace(emp) + p * mu**2) / p
    beta = min(beta, delta)
    shrinkage = 0.0 if beta == 0 else beta / delta
    cov = (1.0 - shrinkage) * emp
    cov.flat[:: p + 1] += shrinkage * mu
    return cov
