"""Calibrate an ErrP model from recordings and evaluate it on others.

Calibration runs the causal chain, cuts labelled epochs, cross-validates every candidate
(classifier family × band), keeps the best by ROC-AUC, chooses the threshold on its
out-of-fold probabilities and refits it on all epochs. With several recordings the folds leave
whole recordings out (epochs of one recording are correlated in time); with one recording
they are contiguous blocks, never shuffled.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path

import mne
import numpy as np
from sklearn.model_selection import GroupKFold, LeaveOneGroupOut, StratifiedKFold

from decoder.classifiers import AUTO_CLASSIFIERS, CLASSIFIERS, make_classifier, p_error
from decoder.dataset import EpochSet, extract_epochs
from decoder.epochs import EpochSettings
from decoder.errors import DecoderInputError
from decoder.metrics import auc_delong, choose_threshold, rates
from decoder.model import ErrPModel, check_recording
from decoder.preprocessing import FilterSettings
from decoder.readers import read_recording

logger = logging.getLogger(__name__)

#: Bands tried when calibration chooses the band (``bands="auto"``).
AUTO_BANDS = ((0.1, 25.0), (1.0, 12.0))

#: Fewest epochs per class calibration accepts.
MIN_PER_CLASS = 10


def _splitter(y: np.ndarray, groups: np.ndarray):
    n_groups = len(np.unique(groups))
    if n_groups >= 2:
        # Every recording must hold both classes in training folds; LOGO does that for
        # few recordings, GroupKFold bounds the fit count for many.
        return (LeaveOneGroupOut() if n_groups <= 8 else GroupKFold(5)), groups
    n_splits = int(min(5, np.bincount(y).min()))
    return StratifiedKFold(n_splits=n_splits, shuffle=False), None


def cross_validated_p(name: str, es: EpochSet) -> np.ndarray:
    """Out-of-fold P(error) of classifier ``name`` on ``es``."""
    splitter, groups = _splitter(es.y, es.groups)
    p = np.full(len(es.y), np.nan)
    for train, test in splitter.split(es.X, es.y, groups):
        if len(np.unique(es.y[train])) < 2:
            continue
        clf = make_classifier(name, es.X.shape[1]).fit(es.X[train], es.y[train])
        p[test] = p_error(clf, es.X[test])
    return p


def _check_same_montage(raws: Sequence[mne.io.BaseRaw], names: Sequence[str]) -> None:
    first = raws[0]
    for raw, name in zip(raws[1:], names[1:], strict=True):
        check_recording(first.ch_names, first.info["sfreq"], raw, name)


def calibrate(
    raws: Sequence[mne.io.BaseRaw],
    error_marker: str,
    correct_marker: str,
    *,
    filter_settings: FilterSettings | None = None,
    epoch_settings: EpochSettings | None = None,
    classifier: str = "auto",
    bands: str | Sequence[tuple[float | None, float | None]] | None = None,
    target_specificity: float | None = None,
    names: Sequence[str] | None = None,
) -> tuple[ErrPModel, dict]:
    """Calibrate a model from in-memory recordings.

    Parameters
    ----------
    raws : sequence of Raw
        Recordings with the same channels and rate; annotations carry the markers.
    error_marker, correct_marker : str
        Marker texts (``"2"``, ``"error"``...). Numbers are compared as text.
    filter_settings, epoch_settings
        The chain (defaults: 0.1–25 Hz + CAR; 0–0.8 s, fronto-central picks).
    classifier : {"auto", "all", "lda", "xdawn2_ts", "xdawn4_ts"}
        ``"auto"`` cross-validates the xDAWN pipelines and keeps the better, ``"all"`` also
        tries shrinkage LDA; a name fixes the pipeline.
    bands : None, "auto" or sequence of (l_freq, h_freq)
        Candidate bands; ``None`` uses ``filter_settings`` only, ``"auto"`` tries
        :data:`AUTO_BANDS`.
    target_specificity : float or None
        Threshold for this specificity instead of the best balanced accuracy.
    names : sequence of str or None
        Names of the recordings for messages and the report.

    Returns
    -------
    model : ErrPModel
        Fitted on all epochs.
    report : dict
        JSON-compatible figures (see ``docs/decoder.md``), plus ``"_erp"`` arrays for the
        figure (removed before writing JSON).
    """
    t_start = time.perf_counter()
    raws = list(raws)
    if not raws:
        raise DecoderInputError("no recordings to calibrate on")
    names = list(names) if names is not None else [f"recording {i + 1}" for i in range(len(raws))]
    _check_same_montage(raws, names)
    base_filter = filter_settings or FilterSettings()
    epoch_settings = epoch_settings or EpochSettings()
    if classifier == "auto":
        families = list(AUTO_CLASSIFIERS)
    elif classifier == "all":
        families = list(CLASSIFIERS)
    elif classifier in CLASSIFIERS:
        families = [classifier]
    else:
        raise DecoderInputError(
            f"unknown classifier {classifier!r}: choose auto, all, {', '.join(CLASSIFIERS)}"
        )
    if bands is None:
        band_list = [(base_filter.l_freq, base_filter.h_freq)]
    elif bands == "auto":
        band_list = list(AUTO_BANDS)
    else:
        band_list = [tuple(b) for b in bands]
    error_marker, correct_marker = str(error_marker), str(correct_marker)

    candidates = []
    sets: dict[tuple, EpochSet] = {}
    for band in band_list:
        fs = replace(base_filter, l_freq=band[0], h_freq=band[1])
        es = extract_epochs(raws, fs, epoch_settings, error_marker, correct_marker)
        counts = np.bincount(es.y, minlength=2)
        if counts.min() < MIN_PER_CLASS:
            raise DecoderInputError(
                f"only {counts[1]} error and {counts[0]} correct epochs survived (need "
                f"{MIN_PER_CLASS} of each): record more or relax --reject"
            )
        sets[band] = es
        for family in families:
            p = cross_validated_p(family, es)
            ok = np.isfinite(p)
            auc, lo, hi = auc_delong(es.y[ok], p[ok])
            candidates.append(
                {"classifier": family, "l_freq": band[0], "h_freq": band[1], "cv_auc": auc,
                 "_p": p, "_ok": ok}
            )  # fmt: skip
            logger.info("candidate %s %s: CV AUC %.3f", family, band, auc)
    best = max(candidates, key=lambda c: -np.inf if np.isnan(c["cv_auc"]) else c["cv_auc"])
    band = (best["l_freq"], best["h_freq"])
    es = sets[band]
    p, ok = best["_p"], best["_ok"]
    auc, lo, hi = auc_delong(es.y[ok], p[ok])
    threshold = choose_threshold(es.y[ok], p[ok], target_specificity)
    scores = rates(es.y[ok], p[ok], threshold)
    pipeline = make_classifier(best["classifier"], es.X.shape[1]).fit(es.X, es.y)

    fs = replace(base_filter, l_freq=band[0], h_freq=band[1])
    raw0 = raws[0]
    usable = bool(np.isfinite(lo) and lo > 0.5)
    metrics = {
        "cv": "leave-one-recording-out"
        if len(raws) >= 2 and len(raws) <= 8
        else ("grouped 5-fold" if len(raws) > 8 else "5 contiguous folds"),
        "auc": auc,
        "auc_ci95": [lo, hi],
        "usable": usable,
        "threshold": threshold,
        **scores,
    }
    model = ErrPModel(
        pipeline=pipeline,
        ch_names=list(raw0.ch_names),
        ch_types=list(raw0.get_channel_types()),
        sfreq=float(raw0.info["sfreq"]),
        filter=fs,
        epochs=replace(epoch_settings, picks=tuple(es.picks)),
        error_marker=error_marker,
        correct_marker=correct_marker,
        threshold=threshold,
        classifier=best["classifier"],
        metrics=metrics,
    )
    report = {
        "recordings": names,
        "epochs": es.counts,
        "classifier": best["classifier"],
        "filter": fs.to_dict(),
        "epoch_settings": model.epochs.to_dict(),
        "candidates": [{k: v for k, v in c.items() if not k.startswith("_")} for c in candidates],
        **metrics,
        "calibration_seconds": time.perf_counter() - t_start,
        "_erp": {"X": es.X, "y": es.y, "times": es.times, "picks": es.picks, "p": p, "ok": ok},
    }
    if not usable:
        report["warning"] = (
            f"the classifier is not usable: the AUC 95% interval [{lo:.2f}, {hi:.2f}] "
            "includes 0.5 (chance); record more calibration data or check the markers"
        )
    return model, report


def evaluate(
    model: ErrPModel, raws: Sequence[mne.io.BaseRaw], names: Sequence[str] | None = None
) -> dict:
    """Apply a model to recordings through the same causal chain.

    Returns
    -------
    result : dict
        ``auc``, ``auc_ci95``, ``balanced_accuracy``, ``sensitivity``, ``specificity`` (at the
        model's threshold), ``confusion``, ``epochs`` (used per class) and ``rejected``.
    """
    raws = list(raws)
    names = list(names) if names is not None else [f"recording {i + 1}" for i in range(len(raws))]
    for raw, name in zip(raws, names, strict=True):
        model.check_raw(raw, name)
    es = extract_epochs(raws, model.filter, model.epochs, model.error_marker, model.correct_marker)
    p = model.p_error(es.X) if len(es.y) else np.zeros(0)
    auc, lo, hi = auc_delong(es.y, p)
    return {
        "recordings": names,
        "auc": auc,
        "auc_ci95": [lo, hi],
        **rates(es.y, p, model.threshold),
        "threshold": model.threshold,
        "epochs": {k: v["used"] for k, v in es.counts.items()},
        "rejected": {k: v["rejected"] for k, v in es.counts.items()},
        "outside": {k: v["outside"] for k, v in es.counts.items()},
    }


def read_all(paths: Sequence[str | Path], eeg_stream: str | None = None) -> list[mne.io.BaseRaw]:
    """Read recordings with :func:`~decoder.readers.read_recording`."""
    return [read_recording(p, eeg_stream=eeg_stream) for p in paths]


def calibrate_files(
    paths: Sequence[str | Path], error_marker: str, correct_marker: str, **kwargs
) -> tuple[ErrPModel, dict]:
    """:func:`calibrate` from files (see it for the keyword arguments)."""
    eeg_stream = kwargs.pop("eeg_stream", None)
    raws = read_all(paths, eeg_stream)
    return calibrate(
        raws, error_marker, correct_marker, names=[Path(p).name for p in paths], **kwargs
    )
