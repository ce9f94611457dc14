"""Labelled epochs from recordings through the causal chain (calibration and evaluation)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import mne
import numpy as np

from decoder.epochs import Epocher, EpochSettings
from decoder.errors import DecoderInputError
from decoder.preprocessing import FilterSettings, eeg_mask_of, filter_raw, warmup_seconds
from decoder.readers import GAP_ANNOTATION
from decoder.reasons import Undecodable

#: Per-class counters of :class:`EpochSet` and the reason each one counts.
COUNTERS = {
    "outside": Undecodable.OUTSIDE,
    "gap": Undecodable.GAP,
    "non_finite": Undecodable.NON_FINITE,
    "warm_up": Undecodable.WARM_UP,
    "flat_channel": Undecodable.FLAT_CHANNEL,
    "rejected": Undecodable.REJECTED,
}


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
        Per class (``"error"``, ``"correct"``): ``markers``, ``used``, ``rejected`` (amplitude),
        ``outside`` (window leaves the recording), ``gap`` (timestamp gap in the window),
        ``non_finite`` (a NaN/inf sample in the window), ``warm_up`` (too soon after the
        filter started) and ``flat_channel`` (a chain channel flat in the window).
    times : ndarray, shape (n_times,)
        Sample times relative to the marker.
    picks : list of str
    channels : list of str
        Channels that went through the chain (the average reference is over them).
    decim : int
        Decimation factor of the epochs.
    samples : ndarray of int, shape (n_epochs,)
        Marker sample of each epoch in its recording.
    """

    X: np.ndarray
    y: np.ndarray
    groups: np.ndarray
    counts: dict
    times: np.ndarray
    picks: list[str]
    channels: list[str]
    decim: int
    samples: np.ndarray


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


def marker_samples(raw: mne.io.BaseRaw, marker: str, exact: bool = False) -> np.ndarray:
    """Sample index (from the first sample) of every annotation matching ``marker``.

    ``exact`` compares the text only (for reserved descriptions such as ``BAD_gap``).
    """
    ann = raw.annotations
    onset = np.asarray(ann.onset, dtype=np.float64)
    if ann.orig_time is not None:
        onset = onset - raw.first_time
    marker = str(marker)
    if exact:
        sel = np.array([str(d) == marker for d in ann.description], dtype=bool)
    else:
        sel = np.array([marker_matches(str(d), marker) for d in ann.description], dtype=bool)
    return np.round(onset[sel.astype(bool)] * raw.info["sfreq"]).astype(int)


def good_eeg_channels(raw: mne.io.BaseRaw) -> list[str]:
    """EEG channels of ``raw`` not listed in ``info["bads"]``, in order."""
    mask = eeg_mask_of(raw.info)
    return [n for n, m in zip(raw.ch_names, mask, strict=True) if m]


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
    channels: Sequence[str] | None = None,
) -> EpochSet:
    """Filter each recording causally and cut labelled epochs at its markers.

    Parameters
    ----------
    raws : sequence of Raw
        Recordings holding ``channels`` at one rate (checked by the caller).
    filter_settings, epoch_settings
        The chain.
    error_marker, correct_marker : str
        Annotation descriptions of the two classes.
    channels : sequence of str or None
        Channels that enter the chain (and its average reference), in this order; other
        channels are ignored. ``None``: the good EEG channels of the first recording.

    Returns
    -------
    epochs : EpochSet
    """
    if marker_matches(str(error_marker), str(correct_marker)):
        raise DecoderInputError("--error-marker and --correct-marker must differ")
    if not raws:
        raise DecoderInputError("no recordings given")
    channels = list(channels) if channels is not None else good_eeg_channels(raws[0])
    if not channels:
        raise DecoderInputError(
            "the recordings hold no good EEG channel: check the channel types and info['bads']"
        )
    Xs, ys, gs, ss = [], [], [], []
    counts = {
        label: {"markers": 0, "used": 0, **dict.fromkeys(COUNTERS, 0)}
        for label in ("error", "correct")
    }
    epocher = None
    for g, raw in enumerate(raws):
        epocher = Epocher(
            epoch_settings,
            channels,
            raw.info["sfreq"],
            np.ones(len(channels), dtype=bool),
            h_freq=filter_settings.h_freq,
            warmup_seconds=warmup_seconds(filter_settings),
            lowpass_order=filter_settings.order,
        )
        data, age, raw_uv = filter_raw(raw, filter_settings, picks=channels)
        gaps = marker_samples(raw, GAP_ANNOTATION, exact=True)
        # Both classes together in time order, so that epochs of one recording keep their
        # sequence (contiguous folds and the label-rotation test rely on it).
        per_class = [marker_samples(raw, str(m)) for m in (error_marker, correct_marker)]
        samples = np.concatenate(per_class)
        labels = np.concatenate([np.ones(len(per_class[0]), int), np.zeros(len(per_class[1]), int)])
        order = np.argsort(samples, kind="stable")
        samples, labels = samples[order], labels[order]
        X, reasons = epocher.epochs_at(data, samples, age, gaps, raw_uv)
        keep = np.array([r is None for r in reasons], dtype=bool)
        for label, cls in (("error", 1), ("correct", 0)):
            mine = labels == cls
            c = counts[label]
            c["markers"] += int(mine.sum())
            for key, reason in COUNTERS.items():
                c[key] += int(sum(r == reason for r in reasons[mine]))
            c["used"] += int((keep & mine).sum())
        Xs.append(X[keep])
        ys.append(labels[keep])
        gs.append(np.full(int(keep.sum()), g))
        ss.append(samples[keep])
    for label, marker in (("error", error_marker), ("correct", correct_marker)):
        if counts[label]["markers"] == 0:
            found = [m for m in available_markers(raws) if m != GAP_ANNOTATION]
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
        channels=channels,
        decim=epocher.decim,
        samples=np.concatenate(ss).astype(int),
    )
