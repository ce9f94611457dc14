"""Refitting a decoder in the session on epochs the session has labelled (co-adaptation).

A session keeps the epoch of every decoded move (:class:`decoder.online.OnlineDecoder`,
``keep_epochs``). Between two rollouts it may give some of them a label — the moves whose
label the agent's posterior has settled — and ask :func:`refit` for a better classifier.
The guards against a decoder teaching itself its own mistakes:

- only settled labels come in (the caller's rule; :mod:`app.session.coadaptation`);
- the candidate is judged on **held-back** epochs: out-of-fold predictions on the epochs the
  running model was never trained on, against the running model's own predictions on the
  same epochs; a candidate that scores below the running model there is refused;
- a first fit (the running model has no classifier: a session without calibration) must
  reach :data:`FIRST_FIT_AUC` out of fold, with the lower end of its DeLong 95 % interval
  above 0.5, before its probabilities are used at all. Out-of-fold AUCs pooled over folds
  of a few error epochs each scatter more than DeLong says (random labels on 84 epochs, 20
  of them errors, gave 0.24–0.68 over 12 draws), so the bound is a floor, not a test.

The adopted model's threshold, operating point and score model come from the same
out-of-fold predictions (never from the epochs a classifier was fitted on), so what the
agent is told about the refit decoder is a held-out measure, as after a calibration.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from decoder.classifiers import make_classifier, p_error
from decoder.epochs import EpochSettings, antialias_cutoff, decimation_factor
from decoder.errors import DecoderInputError
from decoder.metrics import auc_delong, choose_threshold, rates, score_model
from decoder.model import ErrPModel
from decoder.preprocessing import FilterSettings
from decoder.significance import operating_point

#: Classifier family of a first fit (no calibration chose one): two xDAWN filters on
#: tangent-space covariances, one fit per fold (the stack would cost three).
FIRST_CLASSIFIER = "xdawn2_ts"
#: Out-of-fold AUC a first fit must reach before its decodings are used.
FIRST_FIT_AUC = 0.6
#: Fewest labelled session epochs of each class a refit is tried on.
MIN_PER_CLASS = 8
#: Folds of the out-of-fold predictions (fewer when a class has fewer epochs).
FOLDS = 5
#: Fewest held-back epochs of each class for the comparison with the running model.
MIN_HELD_BACK = 4


def untrained_model(
    ch_names: list[str],
    sfreq: float,
    filter_settings: FilterSettings | None = None,
    epoch_settings: EpochSettings | None = None,
) -> ErrPModel:
    """A model with the chain a calibration would use but no classifier yet.

    The online decoder filters and cuts epochs with it (and keeps them) but decides every
    move ``"untrained"``, until :func:`refit` gives it a classifier. The chain is what
    :func:`decoder.calibration.calibrate` builds for the user's band with a common average
    reference; no mains notch (there are no data yet to detect the line frequency on).
    """
    fs = filter_settings or FilterSettings()
    es = epoch_settings or EpochSettings()
    sfreq = float(sfreq)
    decim = decimation_factor(sfreq, es.target_sfreq, fs.h_freq, fs.order)
    fs = replace(
        fs,
        notch=None,
        car=len(ch_names) > 1,
        antialias=antialias_cutoff(sfreq, decim, fs.h_freq),
    )
    return ErrPModel(
        pipeline=None,
        ch_names=list(ch_names),
        ch_types=["eeg"] * len(ch_names),
        sfreq=sfreq,
        filter=fs,
        epochs=es,
        error_marker="error",
        correct_marker="correct",
        threshold=0.5,
        classifier="untrained",
        metrics={},
    )


@dataclass
class Refit:
    """What one refit attempt gave.

    Attributes
    ----------
    model : ErrPModel or None
        The adopted model; ``None`` when the candidate was refused (:attr:`figures` says why).
    oof_p : ndarray of shape (n_epochs,)
        The candidate's out-of-fold P(error) of the session epochs (``nan`` where a fold
        could not be fitted).
    figures : dict
        ``epochs``, ``errors``, ``held_back``, ``candidate_auc``, ``running_auc``,
        ``adopted``, ``reason``, ``seconds``.
    """

    model: ErrPModel | None
    oof_p: np.ndarray
    figures: dict[str, Any]


def rank_auc(y: np.ndarray, p: np.ndarray) -> float:
    """Area under the ROC curve of scores ``p`` for labels ``y`` (``nan``: one class)."""
    return auc_delong(y, p)[0]


def _folds(y: np.ndarray) -> list[np.ndarray]:
    """Contiguous folds in time order, each holding epochs of both classes (as the
    calibration's single-recording folds: neighbouring epochs share slow drifts)."""
    k = int(min(FOLDS, np.bincount(y, minlength=2).min()))
    err = np.flatnonzero(y == 1)
    cuts = [err[round(i * len(err) / k)] for i in range(1, k)]
    edges = [0, *cuts, len(y)]
    return [np.arange(edges[i], edges[i + 1]) for i in range(k)]


def refit(
    model: ErrPModel,
    X: np.ndarray,
    y: np.ndarray,
    held_back: np.ndarray,
    epoch_rate: float,
    *,
    train: np.ndarray | None = None,
    base_X: np.ndarray | None = None,
    base_y: np.ndarray | None = None,
) -> Refit:
    """Fit a candidate on labelled session epochs; adopt it only if it beats the running model.

    Parameters
    ----------
    model : ErrPModel
        The running model (``pipeline`` ``None``: untrained).
    X : ndarray of shape (n_epochs, n_picks, n_times)
        Session epochs, in the order they were shown.
    y : ndarray of shape (n_epochs,)
        Their labels, 1 = error. They should not depend on the running model's decodings
        (the session gives the demonstration's labels), or the comparison favours it.
    held_back : ndarray of bool, shape (n_epochs,)
        Epochs the running model was not trained on: where the two are compared.
    epoch_rate : float
        Rate of the epochs' samples (after decimation), for the classifier's time bins.
    train : ndarray of bool, shape (n_epochs,), optional
        Epochs the candidate may learn from (default all): those whose label the session
        has settled. The others are still in the comparison, so the running model cannot
        win by leaving out the epochs it disagrees with.
    base_X, base_y : ndarray, optional
        Epochs the running model was calibrated on (the calibration block): in every
        training fold, never in the comparison.

    Returns
    -------
    Refit
        ``oof_p``: the candidate's P(error) of every epoch, out of fold for the ``train``
        epochs, from the fit on all of them for the others.
    """
    t0 = time.perf_counter()
    X = np.asarray(X, dtype=float)
    y = np.asarray(y).astype(int)
    held_back = np.asarray(held_back, dtype=bool)
    train = np.ones(len(y), bool) if train is None else np.asarray(train, dtype=bool)
    if not (X.ndim == 3 and y.shape == (len(X),) and held_back.shape == y.shape == train.shape):
        raise DecoderInputError("refit needs epochs (n, picks, times) and one label each")
    counts = np.bincount(y[train], minlength=2)
    figures: dict[str, Any] = {
        "epochs": int(train.sum()),
        "errors": int(counts[1]),
        "held_back": int(held_back.sum()),
        "candidate_auc": None,
        "running_auc": None,
        "adopted": False,
        "reason": "",
    }
    oof = np.full(len(y), np.nan)

    def done(reason: str, adopted: ErrPModel | None = None) -> Refit:
        figures["reason"] = reason
        figures["adopted"] = adopted is not None
        figures["seconds"] = time.perf_counter() - t0
        return Refit(adopted, oof, figures)

    if counts.min() < MIN_PER_CLASS:
        return done(f"fewer than {MIN_PER_CLASS} settled epochs of a class")
    trained = model.pipeline is not None
    if trained and min(int(y[held_back].sum()), int((1 - y[held_back]).sum())) < MIN_HELD_BACK:
        return done(f"fewer than {MIN_HELD_BACK} held-back epochs of a class")
    family = model.classifier if trained else FIRST_CLASSIFIER
    n_ch, tmin = X.shape[1], float(model.epochs.tmin)
    has_base = base_X is not None and base_y is not None and len(base_y) > 0

    def fit(Xf: np.ndarray, yf: np.ndarray):
        if has_base:
            Xf, yf = np.concatenate([base_X, Xf]), np.concatenate([base_y, yf])
        return make_classifier(family, n_ch, tmin, epoch_rate).fit(Xf, yf)

    idx = np.flatnonzero(train)
    Xt, yt = X[idx], y[idx]
    for test in _folds(yt):
        rest = np.setdiff1d(np.arange(len(yt)), test)
        if test.size == 0 or (not has_base and len(np.unique(yt[rest])) < 2):
            continue
        oof[idx[test]] = p_error(fit(Xt[rest], yt[rest]), Xt[test])
    pipeline = fit(Xt, yt)
    if (~train).any():
        oof[~train] = p_error(pipeline, X[~train])
    ok = np.isfinite(oof)
    fitted = ok & train
    if min(int(y[fitted].sum()), int((1 - y[fitted]).sum())) < MIN_HELD_BACK:
        return done(f"out-of-fold predictions of fewer than {MIN_HELD_BACK} epochs of a class")
    if trained:
        held = held_back & ok
        cand = rank_auc(y[held], oof[held])
        run = rank_auc(y[held], model.p_error(X[held]))
        figures["candidate_auc"], figures["running_auc"] = cand, run
        if not cand >= run:
            return done("the candidate scores below the running model on held-back epochs")
    else:
        cand, low, _ = auc_delong(y[ok], oof[ok])
        figures["candidate_auc"] = cand
        if not (cand >= FIRST_FIT_AUC and low > 0.5):
            return done(
                f"a first fit below AUC {FIRST_FIT_AUC} out of fold or not clear of chance"
            )
    threshold = choose_threshold(y[fitted], oof[fitted])
    scores = rates(y[fitted], oof[fitted], threshold)
    metrics = {
        **model.metrics,
        "threshold": threshold,
        **scores,
        "auc": rank_auc(y[fitted], oof[fitted]),
        "operating_point": operating_point(scores["confusion"], threshold),
        "score_model": score_model(y[fitted], oof[fitted]),
        "refit": {k: v for k, v in figures.items() if k != "reason"},
    }
    adopted = replace(
        model, pipeline=pipeline, threshold=threshold, classifier=family, metrics=metrics
    )
    return done("adopted", adopted)
