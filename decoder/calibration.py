"""Calibrate an ErrP model from recordings and evaluate it on others.

Calibration checks the channels (only good EEG enters the chain: non-EEG types, flat, railed
and noisy electrodes and ``info["bads"]`` are left out and recorded in the model) and their
amplitudes (a wrong unit is refused), runs the causal chain, cuts labelled epochs,
cross-validates every candidate (classifier family × band × reference), keeps the preferred
one unless another is significantly better by ROC-AUC (:func:`decoder.selection.best_of`),
chooses the threshold on its out-of-fold probabilities and refits it on all epochs.
With several recordings the folds leave whole recordings out (epochs of one recording are
correlated in time); with one recording they are contiguous blocks, never shuffled. Whether the
result is usable is decided by a permutation test of the whole selection plus an effect-size
rule (:mod:`decoder.significance`).
"""

from __future__ import annotations

import logging
import time
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path

import mne
import numpy as np

from decoder.channels import infer_types
from decoder.classifiers import AUTO_CLASSIFIERS, CLASSIFIERS, BinMeans
from decoder.dataset import COUNTERS, EpochSet, extract_epochs
from decoder.epochs import EpochSettings, antialias_cutoff, decimation_factor
from decoder.errors import DecoderInputError
from decoder.metrics import (
    auc_delong,
    auc_of_labels,
    choose_threshold,
    platt_fit,
    rates,
    score_model,
)
from decoder.model import ErrPModel, check_recording
from decoder.preprocessing import FilterSettings
from decoder.quality import assess_channels
from decoder.readers import check_window, read_recording
from decoder.selection import best_of, make_folds, nested_cv, oof_p, score_candidates
from decoder.selection import fit as fit_candidate
from decoder.significance import (
    USABLE_BALANCED_ACCURACY,
    balanced_accuracy_lower,
    linear_rotation_test,
    operating_point,
    permutation_p,
    status,
    threshold_drift,
)
from decoder.units import implausible_amplitude

logger = logging.getLogger(__name__)

#: Bands tried when calibration chooses the band (``bands="auto"``).
AUTO_BANDS = ((0.1, 25.0), (1.0, 12.0))

#: Fewest epochs per class calibration accepts.
MIN_PER_CLASS = 10


def cross_validated_p(name: str, es: EpochSet, y: np.ndarray | None = None) -> np.ndarray:
    """Out-of-fold P(error) of classifier ``name`` on ``es`` (labels ``y``, default ``es.y``)."""
    y = es.y if y is None else y
    folds = make_folds(es.groups, es.samples, y)
    if folds is None:
        return np.full(len(y), np.nan)
    return oof_p(name, es, np.arange(len(y)), y, folds)


#: Label rotations of the significance test at calibration: p can reach 1/1001. Each costs
#: two matrix products (:func:`decoder.significance.linear_rotation_test`), not a refit.
N_PERMUTATIONS = 1000

#: Reference candidates of ``reference="auto"``: common average, or the recording's own.
REFERENCES = {"car": True, "none": False}


def choose_channels(
    raws: Sequence[mne.io.BaseRaw], names: Sequence[str], line_freq: float | None = None
) -> tuple[list[str], list[str], list[str], dict]:
    """The EEG channels the chain uses, and why the others are left out.

    Every recording is checked with :func:`decoder.quality.assess_channels` on its EEG
    channels; a channel flagged in any recording, or listed in any ``info["bads"]``, is bad.

    Returns
    -------
    channels : list of str
        Good EEG channels of the first recording present in every recording, in order.
    bad : list of str
        EEG channels excluded as bad.
    ignored : list of str
        Channels of the first recording that are not EEG.
    quality : dict
        Per recording name, :meth:`~decoder.quality.ChannelQuality.to_dict`.

    Raises
    ------
    DecoderInputError
        No EEG channel, a channel set that differs between recordings, another rate, or
        amplitudes that are not EEG in microvolts (a wrong unit).
    """
    first = raws[0]
    # The name rules apply to in-memory recordings too (a Raw built from a stream types every
    # channel EEG, its sample counter included).
    types = infer_types(first.ch_names, first.get_channel_types())
    eeg = [n for n, t in zip(first.ch_names, types, strict=True) if t == "eeg"]
    if not eeg:
        raise DecoderInputError(
            f"{names[0]} has no EEG channel (types: {', '.join(sorted(set(types)))}): check "
            "the channel types"
        )
    bad: dict[str, None] = {}
    quality = {}
    for raw, name in zip(raws, names, strict=True):
        check_recording(eeg, first.info["sfreq"], raw, name)
        for b in raw.info["bads"]:
            if b in eeg:
                bad.setdefault(b, None)
        q = assess_channels(raw.get_data(picks=eeg) * 1e6, raw.info["sfreq"], eeg, line_freq)
        warning = implausible_amplitude(q.rms_uv, eeg)
        if warning is not None:
            raise DecoderInputError(f"{name}: {warning}")
        quality[name] = q.to_dict()
        for b in q.bad_channels:
            bad.setdefault(b, None)
    good = [n for n in eeg if n not in bad]
    if not good:
        raise DecoderInputError(
            f"every EEG channel is flat, railed or noisy ({', '.join(bad)}): check the cap"
        )
    ignored = [n for n in first.ch_names if n not in eeg]
    return good, list(bad), ignored, quality


#: |Spearman r| between out-of-fold P(error) and EOG amplitude above which calibration warns
#: that the decoder may be reading eye movements.
EOG_WARN_R = 0.3


#: RMS range (µV, after a 1 Hz high-pass) of a channel that can be an EOG electrode.
EOG_RMS_UV = (1.0, 2000.0)

#: Fewest distinct values of an EOG channel (a trigger column holds a handful).
EOG_MIN_LEVELS = 32


def implausible_eog(raws: Sequence[mne.io.BaseRaw], name: str) -> str | None:
    """Why channel ``name`` typed EOG is not an EOG signal (``None`` when it may be one).

    A trigger or status column typed EOG holds a few levels; a disconnected input is flat; a
    channel in the wrong unit is far outside the range of eye movements.
    """
    from decoder.quality import assess_channels

    for raw in raws:
        x = raw.get_data(picks=[name])[0] * 1e6
        x = x[np.isfinite(x)]
        if x.size < 16:
            return "no finite samples"
        levels = len(np.unique(x[:100_000]))
        if levels < EOG_MIN_LEVELS:
            return f"only {levels} distinct values (a trigger or status column?)"
        rms = float(assess_channels(x[None, :], raw.info["sfreq"], [name]).rms_uv[0])
        if not EOG_RMS_UV[0] <= rms <= EOG_RMS_UV[1]:
            return (
                f"RMS {rms:.3g} µV outside the {EOG_RMS_UV[0]:g}-{EOG_RMS_UV[1]:g} µV of eye "
                "movements (flat, or another unit)"
            )
    return None


def eog_control(
    raws: Sequence[mne.io.BaseRaw], es: EpochSet, p: np.ndarray, fs: FilterSettings, n_samples: int
) -> dict | None:
    """Correlation of P(error) with the EOG amplitude in each epoch's window.

    Returns ``None`` when the recordings have no EOG channel in common. Else ``channels``,
    ``spearman_r`` (P(error) vs the peak-to-peak EOG amplitude, through the same band-pass,
    no reference), ``eog_auc`` (how well the EOG amplitude alone separates the classes) and
    ``n`` epochs.
    """
    from scipy import stats

    from decoder.preprocessing import filter_raw

    eog = [
        n for n, t in zip(raws[0].ch_names, raws[0].get_channel_types(), strict=True)
        if t == "eog" and all(n in r.ch_names for r in raws)
    ]  # fmt: skip
    skipped = {n: why for n in eog if (why := implausible_eog(raws, n)) is not None}
    eog = [n for n in eog if n not in skipped]
    if not eog:
        return {"skipped": skipped} if skipped else None
    amp = np.full(len(es.y), np.nan)
    settings = replace(fs, car=False)
    for g, raw in enumerate(raws):
        data, _, _ = filter_raw(raw, settings, picks=eog)
        for i in np.flatnonzero(es.groups == g):
            s = es.samples[i] + round(es.times[0] * raw.info["sfreq"])
            w = data[:, s : s + n_samples]
            if w.shape[1] == n_samples and np.isfinite(w).all():
                amp[i] = float(np.ptp(w, axis=1).max())
    ok = np.isfinite(amp) & np.isfinite(p)
    if ok.sum() < 10:
        return {"skipped": skipped} if skipped else None
    r = float(stats.spearmanr(p[ok], amp[ok]).statistic)
    return {
        "skipped": skipped,
        "channels": eog,
        "spearman_r": r,
        "eog_auc": auc_delong(es.y[ok], amp[ok])[0],
        "n": int(ok.sum()),
    }


def too_few_epochs(es: EpochSet, error_marker: str, correct_marker: str) -> str | None:
    """Why calibration cannot go on with these epochs (``None`` when it can).

    Names the real cause: too few markers of a class in the recordings, or markers enough but
    too many of their epochs not used (and which reason took most).
    """
    parts, fixes = [], set()
    for label, marker in (("error", error_marker), ("correct", correct_marker)):
        c = es.counts[label]
        if c["used"] >= MIN_PER_CLASS:
            continue
        if c["markers"] < MIN_PER_CLASS:
            parts.append(f"only {c['markers']} {label} markers ({marker!r}) in the recordings")
            fixes.add("record more (or check --error-marker/--correct-marker)")
            continue
        lost = {k: c[k] for k in COUNTERS if c[k]}
        why = ", ".join(f"{v} {COUNTERS[k]}" for k, v in lost.items())
        parts.append(f"only {c['used']} of {c['markers']} {label} epochs usable ({why})")
        worst = max(lost, key=lost.get) if lost else None
        fixes.add(
            {
                "rejected": "relax --reject or clean the artefacts",
                "outside": "shorten the window (--tmin/--tmax) or record past the last marker",
                "warm_up": "start the markers later in the recording",
            }.get(worst, "check the recording (gaps, non-finite or flat samples)")
        )
    if not parts:
        return None
    return f"{'; '.join(parts)} (need {MIN_PER_CLASS} of each): {'; '.join(sorted(fixes))}"


def detected_line_freq(quality: dict) -> float | None:
    """The mains frequency most recordings show (``None`` when none could tell)."""
    found = [q["line_freq"] for q in quality.values() if q["line_freq"] is not None]
    return max(set(found), key=found.count) if found else None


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
    reference: str = "car",
    notch: str | float | None = "auto",
    n_permutations: int = N_PERMUTATIONS,
    rng: np.random.Generator | None = None,
) -> tuple[ErrPModel, dict]:
    """Calibrate a model from in-memory recordings.

    Parameters
    ----------
    raws : sequence of Raw
        Recordings with the same EEG channels and rate; annotations carry the markers. Other
        channels (EOG, triggers, auxiliary inputs) may differ and are ignored.
    error_marker, correct_marker : str
        Marker texts (``"2"``, ``"error"``...). Numbers are compared as text.
    filter_settings, epoch_settings
        The chain (defaults: 0.1–25 Hz + CAR; 0–0.8 s, fronto-central picks).
    classifier : {"auto", "all", "stack", "bins_lda", "lda", "xdawn2_ts", "xdawn4_ts"}
        ``"auto"`` cross-validates :data:`~decoder.classifiers.AUTO_CLASSIFIERS` and keeps the
        stack unless another is significantly better, ``"all"`` also tries shrinkage LDA on
        whole epochs; a name fixes the pipeline.
    bands : None, "auto" or sequence of (l_freq, h_freq)
        Candidate bands; ``None`` uses ``filter_settings`` only, ``"auto"`` tries
        :data:`AUTO_BANDS`.
    target_specificity : float or None
        Threshold for this specificity instead of the best balanced accuracy.
    names : sequence of str or None
        Names of the recordings for messages and the report.
    reference : {"car", "none", "auto"}
        Common average reference, the recording's own, or the better of both by CV.
        ``filter_settings.car`` is overridden.
    notch : "auto", float or None
        Mains notch: ``"auto"`` the line frequency the data show (50 or 60 Hz) unless
        ``filter_settings.notch`` is set, a frequency, or ``None`` for none.
    n_permutations : int
        Label rotations of the significance test (0 skips it: ``"status"`` is then decided on
        the DeLong interval alone and says so).
    rng : numpy.random.Generator or None
        For the permutations (default: seeded from the data, so a calibration is repeatable).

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
    base_filter = filter_settings or FilterSettings()
    epoch_settings = epoch_settings or EpochSettings()
    check_window(raws, names, epoch_settings.tmin, epoch_settings.tmax)
    channels, bad, ignored, quality = choose_channels(
        raws, names, base_filter.notch if isinstance(base_filter.notch, float) else None
    )
    detected = False
    if notch == "auto":
        notch_hz = base_filter.notch if base_filter.notch is not None else None
        if notch_hz is None:
            notch_hz, detected = detected_line_freq(quality), True
    else:
        notch_hz = None if notch is None else float(notch)
    sfreq = float(raws[0].info["sfreq"])
    if notch_hz is not None and notch_hz + 1.0 >= sfreq / 2:
        if not detected:  # asked for: said, as --h-freq above Nyquist is
            raise DecoderInputError(
                f"--notch {notch_hz:g} Hz must be more than 1 Hz below Nyquist "
                f"({sfreq / 2:g} Hz): give the mains frequency (50 or 60) or --notch none"
            )
        notch_hz = None  # a line frequency the recording's rate cannot carry anyway
    lowpassed = min(float(r.info["lowpass"] or np.inf) for r in raws)
    if notch == "auto" and notch_hz is not None and lowpassed < notch_hz:
        notch_hz = None  # the recording was low-passed below the mains already
    if classifier == "auto":
        families = list(AUTO_CLASSIFIERS)
    elif classifier == "all":
        families = [*AUTO_CLASSIFIERS, *(c for c in CLASSIFIERS if c not in AUTO_CLASSIFIERS)]
    elif classifier in CLASSIFIERS:
        families = [classifier]
    else:
        raise DecoderInputError(
            f"unknown classifier {classifier!r}: choose auto, all, {', '.join(CLASSIFIERS)}"
        )
    if reference == "auto":
        references = list(REFERENCES)
    elif reference in REFERENCES:
        references = [reference]
    else:
        raise DecoderInputError(f"unknown reference {reference!r}: choose car, none or auto")
    if bands is None:
        band_list = [(base_filter.l_freq, base_filter.h_freq)]
    elif bands == "auto":
        band_list = list(AUTO_BANDS)
    else:
        band_list = [tuple(b) for b in bands]
    error_marker, correct_marker = str(error_marker), str(correct_marker)

    settings: dict[tuple, FilterSettings] = {}
    sets: dict[tuple, EpochSet] = {}
    for band in band_list:
        for ref in references:
            decim = decimation_factor(
                sfreq, epoch_settings.target_sfreq, band[1], base_filter.order
            )
            fs = replace(
                base_filter,
                l_freq=band[0],
                h_freq=band[1],
                notch=notch_hz,
                car=REFERENCES[ref] and len(channels) > 1,
                antialias=antialias_cutoff(sfreq, decim, band[1]),
            )
            es = extract_epochs(raws, fs, epoch_settings, error_marker, correct_marker, channels)
            logger.info(
                "filtered %g-%g Hz (%s reference), cut %d error and %d correct epochs",
                *band, ref, es.counts["error"]["used"], es.counts["correct"]["used"],
            )  # fmt: skip
            too_few = too_few_epochs(es, error_marker, correct_marker)
            if too_few is not None:
                raise DecoderInputError(too_few)
            settings[(band, ref)] = fs
            sets[(band, ref)] = es

    logger.info(
        "cross-validating %d candidate(s) on %d epoch set(s)…", len(families), len(sets)
    )
    candidates = score_candidates(
        sets,
        families,
        on_candidate=lambda c: logger.info(
            "candidate %s %s: CV AUC %.3f", c["classifier"], c["key"], c["cv_auc"]
        ),
    )
    best = best_of(candidates)
    key = best["key"]
    es, fs = sets[key], settings[key]
    p = np.full(len(es.y), np.nan)
    p[best["_idx"]] = best["_p"]
    ok = np.isfinite(p)
    threshold = choose_threshold(es.y[ok], p[ok], target_specificity)
    pipeline = fit_candidate(best["classifier"], es, es.X, es.y)
    platt = platt_fit(es.y[ok], p[ok])

    # The figures reported are the nested ones: candidate and threshold chosen again inside
    # every outer fold, so they predict a new recording instead of flattering the choice.
    logger.info("nested cross-validation: the choice redone inside each outer fold…")
    nested = nested_cv(sets, families, target_specificity)
    if nested is not None:
        auc, (lo, hi) = nested["auc"], nested["auc_ci95"]
        scores = {k: nested[k] for k in ("balanced_accuracy", "sensitivity", "specificity",
                                         "confusion")}  # fmt: skip
    else:
        auc, lo, hi = auc_delong(es.y[ok], p[ok])
        scores = rates(es.y[ok], p[ok], threshold)
    point = operating_point(scores["confusion"], threshold)
    ba_lo = balanced_accuracy_lower(scores["confusion"])

    base = sets[next(iter(sets))]  # the user's band and reference: chosen without labels
    if n_permutations > 0:
        seed = int(np.sum(base.y * np.arange(base.y.size)) % (2**32))
        rng = rng if rng is not None else np.random.default_rng(seed)
        logger.info("significance test: %d label rotations…", n_permutations)
        p_value = _rotation_p_value(base, n_permutations, rng)
        logger.info("significance test: p = %.3f", p_value)
        test = (
            f"{n_permutations} within-recording label rotations of a cross-validated "
            "time-domain discriminant"
        )
    else:
        p_value = float("nan") if not np.isfinite(lo) else (0.0 if lo > 0.5 else 1.0)
        test = "none (DeLong interval only; anti-conservative)"
    verdict = status(p_value, ba_lo)
    metrics = {
        "cv": nested["folds"] if nested is not None else "none",
        "nested_cv": nested is not None,
        "auc": auc,
        "auc_ci95": [lo, hi],
        "p_value": p_value,
        "significance_test": test,
        "status": verdict,
        "usable": verdict == "usable",
        "threshold": threshold,
        **scores,
        "balanced_accuracy_lo95": ba_lo,
        "selection_cv_auc": best["cv_auc"],
        "operating_point": point,
        "platt": platt,
        "score_model": score_model(es.y[ok], p[ok]),
        "called_error_rate": float(np.mean(p[ok] >= threshold)),
        "reference": "car" if fs.car else "none",
    }
    model = ErrPModel(
        pipeline=pipeline,
        ch_names=list(channels),
        ch_types=["eeg"] * len(channels),
        sfreq=sfreq,
        filter=fs,
        epochs=replace(epoch_settings, picks=tuple(es.picks)),
        error_marker=error_marker,
        correct_marker=correct_marker,
        threshold=threshold,
        classifier=best["classifier"],
        metrics=metrics,
        bad_channels=bad,
        ignored_channels=ignored,
    )
    report = {
        "recordings": names,
        "epochs": es.counts,
        "classifier": best["classifier"],
        "filter": fs.to_dict(),
        "epoch_settings": model.epochs.to_dict(),
        "channels": list(channels),
        "bad_channels": bad,
        "ignored_channels": ignored,
        "channel_quality": quality,
        "candidates": [
            {
                "classifier": c["classifier"],
                "l_freq": c["key"][0][0],
                "h_freq": c["key"][0][1],
                "reference": c["key"][1],
                "cv_auc": c["cv_auc"],
            }
            for c in candidates
        ],
        **metrics,
        "calibration_seconds": time.perf_counter() - t_start,
        "_erp": {
            **erp_epochs(raws, fs, model.epochs, error_marker, correct_marker, channels, es),
            "picks": es.picks,
            "p": p,
            "ok": ok,
            "y_cv": es.y,
        },
    }
    erp_y = report["_erp"]["y"]  # the figure's ERP: the used epochs that have a baseline
    report["erp_epochs"] = {"error": int((erp_y == 1).sum()), "correct": int((erp_y == 0).sum())}
    n_win = round((epoch_settings.tmax - epoch_settings.tmin) * sfreq)
    eog = eog_control(raws, es, p, fs, n_win)
    if eog is not None and eog["skipped"]:
        report["eog_skipped"] = eog["skipped"]
    if eog is not None and "spearman_r" not in eog:
        eog = None
    if eog is not None:
        report["eog_control"] = {k: v for k, v in eog.items() if k != "skipped"}
    bal = scores["balanced_accuracy"]
    if eog is not None and abs(eog["spearman_r"]) > EOG_WARN_R:
        report["eog_warning"] = (
            f"P(error) follows the eye movements (Spearman r = {eog['spearman_r']:.2f} with the "
            f"{', '.join(eog['channels'])} amplitude): the decoder may read the eyes, not the "
            "brain; remove EOG first (mne.preprocessing.EOGRegression) or check the picks"
        )
    if verdict == "unusable":
        report["warning"] = (
            f"the classifier is not usable: no better than chance (permutation p = "
            f"{p_value:.3f}, AUC {auc:.2f}); record more calibration data or check the markers"
        )
    elif verdict == "weak":
        report["warning"] = (
            f"the classifier is weak: better than chance (p = {p_value:.3f}) but its balanced "
            f"accuracy {bal:.2f} (95% lower bound {ba_lo:.2f}) is not surely above "
            f"{USABLE_BALANCED_ACCURACY:.2f}; record more calibration data"
        )
    return model, report


#: Pre-stimulus baseline of the report's ERP (seconds).
ERP_BASELINE = (-0.2, 0.0)


def erp_epochs(
    raws: Sequence[mne.io.BaseRaw],
    fs: FilterSettings,
    epoch_settings: EpochSettings,
    error_marker: str,
    correct_marker: str,
    channels: Sequence[str],
    es: EpochSet,
) -> dict:
    """Epochs for the report's ERP, corrected by the mean of a pre-stimulus baseline.

    An ERP is read against what came before the marker, so the figure's window starts at
    :data:`ERP_BASELINE`'s start (-200 ms) even when the model's window starts later (the
    default 0-0.8 s has no pre-stimulus part): the same chain cut once more from the same
    recordings, with the baseline subtracted. Should that leave a class without epochs (very
    short recordings), the model's own epochs are drawn, with the window's pre-stimulus part
    as baseline if it has one, else none; ``"baseline"`` says which.
    """
    b0, b1 = ERP_BASELINE
    b1 = min(b1, epoch_settings.tmax)
    wide = replace(epoch_settings, tmin=min(epoch_settings.tmin, b0), baseline=(b0, b1))
    erp = extract_epochs(raws, fs, wide, error_marker, correct_marker, channels)
    # Only the model's epochs, and of those only the ones whose baseline is in the recording
    # (its 200 ms before the marker may fall in the filter's warm-up or before the start):
    # the figure can draw a few fewer epochs than were used, never others.
    used = set(zip(es.groups.tolist(), es.samples.tolist(), strict=True))
    pairs = zip(erp.groups.tolist(), erp.samples.tolist(), strict=True)
    keep = np.array([k in used for k in pairs], bool)
    if keep.any() and np.bincount(erp.y[keep], minlength=2).min() > 0:
        return {"X": erp.X[keep], "y": erp.y[keep], "times": erp.times, "baseline": (b0, b1)}
    X, baseline = es.X, None
    pre = es.times < 0
    if pre.any():  # the window's own pre-stimulus part
        X = X - X[:, :, pre].mean(axis=2, keepdims=True)
        baseline = (float(es.times[0]), 0.0)
    return {"X": X, "y": es.y, "times": es.times, "baseline": baseline}


def _rotation_p_value(es: EpochSet, n_permutations: int, rng: np.random.Generator) -> float:
    """Label-rotation p of :func:`decoder.significance.linear_rotation_test` on ``es``."""
    folds = make_folds(es.groups, es.samples, es.y)
    if folds is None:
        return float("nan")
    sfreq = 1.0 / float(es.times[1] - es.times[0]) if len(es.times) > 1 else 1.0
    F = BinMeans(tmin=float(es.times[0]), sfreq=sfreq).fit_transform(es.X)
    fold = folds.of(es.groups, es.samples)
    return linear_rotation_test(F, es.y, es.groups, fold, n_permutations, rng)[0]


#: Label rotations of the significance test in :func:`evaluate` (no refitting: cheap).
N_EVAL_PERMUTATIONS = 1000


def evaluate(
    model: ErrPModel,
    raws: Sequence[mne.io.BaseRaw],
    names: Sequence[str] | None = None,
    rng: np.random.Generator | None = None,
    adapt_epochs: int | None = None,
) -> dict:
    """Apply a model to recordings through the same causal chain.

    With ``adapt_epochs``, the first that many epochs (in time order, labels unused) adapt the
    model to the recordings first (:func:`decoder.adaptation.adapt`: re-centring and a
    threshold that follows P(error)); all epochs are then scored.

    Returns
    -------
    result : dict
        ``auc``, ``auc_ci95``, ``p_value`` (label rotations within recordings), ``status``
        (:func:`decoder.significance.status`), ``balanced_accuracy``, ``sensitivity``,
        ``specificity`` (at the model's threshold), ``operating_point``, ``confusion``,
        ``epochs`` (used per class), ``rejected`` and the other not-decoded counts, and
        ``warning`` when the threshold no longer fits.

    Raises
    ------
    DecoderInputError
        A recording lacks the model's channels or rate, or no epoch could be decoded.
    """
    raws = list(raws)
    names = list(names) if names is not None else [f"recording {i + 1}" for i in range(len(raws))]
    for raw, name in zip(raws, names, strict=True):
        model.check_raw(raw, name)
    check_window(raws, names, model.epochs.tmin, model.epochs.tmax)
    es = extract_epochs(
        raws, model.filter, model.epochs, model.error_marker, model.correct_marker,
        list(model.ch_names),
    )  # fmt: skip
    if len(es.y) == 0:
        lost = {k: v for k, v in es.counts["error"].items() if k not in ("markers", "used")}
        for k, v in es.counts["correct"].items():
            if k in lost:
                lost[k] += v
        why = ", ".join(f"{v} {k.replace('_', '-')}" for k, v in lost.items() if v)
        raise DecoderInputError(
            f"every epoch was rejected ({why}): check the recording (units, artefacts, "
            "non-finite samples) or relax --reject at calibration"
        )
    adapted = None
    if adapt_epochs:
        from decoder.adaptation import adapt

        first = np.argsort(es.groups, kind="stable")[:adapt_epochs]  # recordings in order
        model = adapt(model, es.X[first])
        adapted = model.metrics["adapted"]
    p = model.p_error(es.X)
    auc, lo, hi = auc_delong(es.y, p)
    scores = rates(es.y, p, model.threshold)
    point = operating_point(scores["confusion"], model.threshold)
    rng = rng if rng is not None else np.random.default_rng(0)
    if len(np.unique(es.y)) == 2:
        p_value = permutation_p(auc_of_labels(p), es.y, es.groups, N_EVAL_PERMUTATIONS, rng)[0]
    else:
        p_value = float("nan")
    result = {
        "recordings": names,
        "auc": auc,
        "auc_ci95": [lo, hi],
        "p_value": p_value,
        "status": status(p_value, balanced_accuracy_lower(scores["confusion"])),
        "balanced_accuracy_lo95": balanced_accuracy_lower(scores["confusion"]),
        **scores,
        "threshold": model.threshold,
        "operating_point": point,
        "epochs": {k: v["used"] for k, v in es.counts.items()},
        **{
            key: {k: v[key] for k, v in es.counts.items()}
            for key in ("rejected", "outside", "gap", "non_finite", "warm_up", "flat_channel")
        },
    }
    if adapted is not None:
        result["adapted"] = adapted
    calibrated = model.metrics.get("operating_point")
    reference = model.metrics.get("score_model")
    if adapted is None:  # an adapted model's scores are no longer calibration's
        from decoder.drift import labelled_drift, labelled_drift_warning

        warning = None
        if reference:
            tests = labelled_drift(p, es.y, reference)
            result["score_drift"] = {k: t.to_dict() for k, t in tests.items()}
            warning = labelled_drift_warning(p, es.y, reference, model.threshold)
        if warning is None and calibrated:
            warning = threshold_drift(calibrated, point)
        if warning:
            result["warning"] = warning
    return result


def read_all(paths: Sequence[str | Path], **kwargs) -> list[mne.io.BaseRaw]:
    """Read recordings with :func:`~decoder.readers.read_recording` (same keywords).

    The same recording twice (the same file, or a copy of it) is refused: its epochs would
    count twice and cross-validation would test on copies of its training data.
    """
    _refuse_repeats([Path(p) for p in paths])
    raws = []
    for k, path in enumerate(paths, 1):
        raw = read_recording(path, **kwargs)
        logger.info(
            "read %d/%d %s: %.0f s, %d channels at %g Hz",
            k, len(paths), Path(path).name, raw.times[-1] if raw.n_times else 0.0,
            len(raw.ch_names), raw.info["sfreq"],
        )  # fmt: skip
        raws.append(raw)
    return raws


def _refuse_repeats(paths: list[Path]) -> None:
    import hashlib

    files = [p for p in paths if p.is_file()]  # the reader says what is missing
    sizes = [p.stat().st_size for p in files]
    seen: dict[tuple[int, str], Path] = {}
    for path, size in zip(files, sizes, strict=True):
        if sizes.count(size) < 2:
            continue  # only files of equal size can be copies: hash those alone
        digest = hashlib.blake2b()
        with path.open("rb") as f:
            for block in iter(lambda f=f: f.read(1 << 20), b""):
                digest.update(block)
        key = (size, digest.hexdigest())
        if key in seen:
            first = seen[key]
            same = "is given twice" if first.resolve() == path.resolve() else f"repeats {first}"
            raise DecoderInputError(
                f"recording {path} {same}: give each recording once (its epochs would count "
                "twice and be cross-validated on their own copies)"
            )
        seen[key] = path


def calibrate_files(
    paths: Sequence[str | Path], error_marker: str, correct_marker: str, **kwargs
) -> tuple[ErrPModel, dict]:
    """:func:`calibrate` from files (see it for the keyword arguments)."""
    read_keys = ("eeg_stream", "marker_stream", "allow_truncated")
    raws = read_all(paths, **{k: kwargs.pop(k) for k in read_keys if k in kwargs})
    return calibrate(
        raws, error_marker, correct_marker, names=[Path(p).name for p in paths], **kwargs
    )
