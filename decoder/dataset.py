"""Labelled epochs from recordings through the causal chain (calibration and evaluation)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import mne
import numpy as np

from decoder.epochs import Epocher, EpochSettings
from decoder.errors import DecoderInputError
from decoder.preprocessing import FilterSettings, eeg_mask_of, filter_raw


@dataclass
class EpochSet:
    """Epochs of several recordings with labels and bookkeeping.

    Attributes
    ----------
    X : ndarray, shape (n_epochs, n_picks, n_times)
        Kept epochs in microvolts.
    y : ndarray of int, shape (n_epochs,)
        1 = error, 0 = correct.
    groups : ndarray of int, shape (n_epochs,)
        Index of the recording each epoch comes from.
    counts : dict
        Per class (``"error"``, ``"correct"``): ``markers``, ``used``, ``rejected`` (amplitude)
        and ``outside`` (window leaves the recording).
    times : ndarray, shape (n_times,)
        Sample times relative to the marker.
    picks : list of str
    """

    X: np.ndarray
    y: np.ndarray
    groups: np.ndarray
    counts: dict
    times: np.ndarray
    picks: list[str]


def _as_number(text: str) -> float | None:
    try:
        return float(text)
    except ValueError:
        return None


def marker_matches(description: str, marker: str) -> bool:
    """Same text, or the same number (``"2"`` matches ``"2.0"``)."""
    if description == marker:
        return True
    a, b = _as_number(description), _as_number(marker)
    return a is not None and b is not None and a == b


def marker_samples(raw: mne.io.BaseRaw, marker: str) -> np.ndarray:
    """Sample index (from the first sample) of every annotation matching ``marker``."""
    ann = raw.annotations
    onset = np.asarray(ann.onset, dtype=np.float64)
    if ann.orig_time is not None:
        onset = onset - raw.first_time
    marker = str(marker)
    sel = np.array([marker_matches(str(d), marker) for d in ann.description], dtype=bool)
    return np.round(onset[sel] * raw.info["sfreq"]).astype(int)


def available_markers(raws: Sequence[mne.io.BaseRaw]) -> list[str]:
    """Distinct annotation descriptions over recordings (for error messages)."""
    seen: dict[str, None] = {}
    for raw in raws:
        for d in raw.annotations.description:
            seen.setdefault(str(d), None)
    return list(seen)


def extract_epochs(
    raws: Sequence[mne.io.BaseRaw],
    filter_settings: FilterSettings,
    epoch_settings: EpochSettings,
    error_marker: str,
    correct_marker: str,
) -> EpochSet:
    """Filter each recording causally and cut labelled epochs at its markers.

    Parameters
    ----------
    raws : sequence of Raw
        Same channels and rate (checked by the caller).
    filter_settings, epoch_settings
        The chain.
    error_marker, correct_marker : str
        Annotation descriptions of the two classes.

    Returns
    -------
    epochs : EpochSet
    """
    if marker_matches(str(error_marker), str(correct_marker)):
        raise DecoderInputError("--error-marker and --correct-marker must differ")
    Xs, ys, gs = [], [], []
    counts = {
        label: {"markers": 0, "used": 0, "rejected": 0, "outside": 0}
        for label in ("error", "correct")
    }
    epocher = None
    for g, raw in enumerate(raws):
        epocher = Epocher(epoch_settings, raw.ch_names, raw.info["sfreq"], eeg_mask_of(raw.info))
        data = filter_raw(raw, filter_settings)
        for label, marker, cls in (
            ("error", error_marker, 1),
            ("correct", correct_marker, 0),
        ):
            samples = marker_samples(raw, str(marker))
            X, rejected, outside = epocher.epochs_at(data, samples)
            keep = ~rejected & ~outside
            c = counts[label]
            c["markers"] += len(samples)
            c["rejected"] += int(rejected.sum())
            c["outside"] += int(outside.sum())
            c["used"] += int(keep.sum())
            Xs.append(X[keep])
            ys.append(np.full(int(keep.sum()), cls))
            gs.append(np.full(int(keep.sum()), g))
    if epocher is None:
        raise DecoderInputError("no recordings given")
    for label, marker in (("error", error_marker), ("correct", correct_marker)):
        if counts[label]["markers"] == 0:
            found = available_markers(raws)
            raise DecoderInputError(
                f"no {label} marker {marker!r} in the recordings (markers found: "
                f"{', '.join(repr(m) for m in found[:10]) or 'none'}): check --{label}-marker"
            )
    return EpochSet(
        X=np.concatenate(Xs),
        y=np.concatenate(ys).astype(int),
        groups=np.concatenate(gs).astype(int),
        counts=counts,
        times=epocher.times,
        picks=list(epocher.picks),
    )
