"""Epochs at markers from causally filtered data: window, baseline, picks, decimation, rejection.

The same :class:`Epocher` cuts epochs from a filtered recording (calibration, evaluation) and
from the online decoder's buffer, so both see the same samples. The window of a marker at time
``t`` starts at the sample nearest ``t + tmin`` and holds ``n_samples`` consecutive samples.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from decoder.errors import DecoderInputError
from decoder.quality import FLAT_UV
from decoder.reasons import Undecodable

#: Why an epoch is not decoded, in the order they are checked.
REASONS = ("outside", "gap", "non-finite", "warm-up", "flat channel", "rejected: amplitude")

#: Longest epoch window accepted, in seconds (a window longer than the online buffer could
#: never be decided).
MAX_WINDOW_SECONDS = 10.0

#: Fronto-central electrodes where the ErrP is largest, used when present (10-10 names).
FRONTO_CENTRAL = (
    "Fz", "FCz", "Cz", "FC1", "FC2", "C1", "C2", "F1", "F2", "FC3", "FC4", "C3", "C4",
    "CPz", "CP1", "CP2",
)  # fmt: skip

#: Lowest rate the epochs are decimated to (about; an integer factor is used).
TARGET_SFREQ = 64.0

#: Attenuation (dB) the chain reaches at every frequency that decimation folds into the band.
ALIAS_DB = 60.0


def decimation_factor(
    sfreq: float, target_sfreq: float, h_freq: float | None, order: int = 4
) -> int:
    """Integer decimation that keeps aliasing below :data:`ALIAS_DB`.

    The band's own Butterworth low-pass (``order`` at ``h_freq``) is the anti-alias filter: it
    is :data:`ALIAS_DB` down at ``h_freq * 10**(ALIAS_DB / (20 * order))`` (140.6 Hz for
    25 Hz, order 4), and the first frequency that folds into 0–``h_freq`` is
    ``new_rate - h_freq``, so the new rate stays at least their sum (165.6 Hz: 512 Hz is
    decimated by 3, 256 Hz not at all), at least three times ``h_freq`` and at least
    ``target_sfreq``. Without a low-pass edge, :func:`antialias_cutoff` adds one.
    """
    if h_freq is None:
        floor_rate = target_sfreq
    else:
        stop = h_freq * 10.0 ** (ALIAS_DB / (20.0 * order))
        floor_rate = max(target_sfreq, 3.0 * h_freq, stop + h_freq)
    return max(1, int(sfreq // floor_rate))


def antialias_cutoff(sfreq: float, decim: int, h_freq: float | None) -> float | None:
    """Cut-off of an extra anti-alias low-pass (a third of the new rate), or ``None``.

    Only a chain without a low-pass edge needs one; otherwise the band's low-pass does it
    (:func:`decimation_factor`).
    """
    return None if decim <= 1 or h_freq is not None else sfreq / decim / 3.0


@dataclass(frozen=True)
class EpochSettings:
    """How epochs are cut.

    Parameters
    ----------
    tmin, tmax : float
        Window relative to the marker in seconds (default 0–0.8 s).
    baseline : tuple of float or None
        ``(start, end)`` in seconds within the window whose mean is subtracted, or ``None``.
    picks : tuple of str or None
        Channel names; ``None`` means fronto-central channels where present, else all EEG.
    reject_uv : float or None
        Peak-to-peak amplitude in microvolts above which an epoch is rejected.
    target_sfreq : float
        Rate to decimate to (by an integer factor).
    flat_uv : float or None
        A chain channel whose standard deviation in the (unfiltered) window is below this is
        flat, and the epoch is not decoded; ``None`` turns the check off.
    """

    tmin: float = 0.0
    tmax: float = 0.8
    baseline: tuple[float, float] | None = None
    picks: tuple[str, ...] | None = None
    reject_uv: float | None = 150.0
    target_sfreq: float = TARGET_SFREQ
    flat_uv: float | None = FLAT_UV

    def __post_init__(self) -> None:
        for name in ("tmin", "tmax"):
            if not np.isfinite(getattr(self, name)):
                raise DecoderInputError(f"--{name} must be a number of seconds")
        if self.tmax <= self.tmin:
            raise DecoderInputError(
                f"epoch window tmin={self.tmin} tmax={self.tmax}: tmax must exceed tmin"
            )
        if abs(self.tmin) > MAX_WINDOW_SECONDS or self.tmax - self.tmin > MAX_WINDOW_SECONDS:
            raise DecoderInputError(
                f"epoch window {self.tmin}-{self.tmax} s is longer than "
                f"{MAX_WINDOW_SECONDS:g} s (or starts that far from the marker): ErrPs last "
                "under a second, use e.g. --tmin 0 --tmax 0.8"
            )
        if self.reject_uv is not None and not (np.isfinite(self.reject_uv) and self.reject_uv > 0):
            raise DecoderInputError(f"--reject {self.reject_uv} must be a positive µV or 'none'")
        if not (np.isfinite(self.target_sfreq) and self.target_sfreq > 0):
            raise DecoderInputError(f"target rate {self.target_sfreq} must be positive")

    def to_dict(self) -> dict:
        """JSON-compatible form."""
        d = asdict(self)
        d["baseline"] = list(self.baseline) if self.baseline is not None else None
        d["picks"] = list(self.picks) if self.picks is not None else None
        return d

    @classmethod
    def from_dict(cls, d: dict) -> EpochSettings:
        """Inverse of :meth:`to_dict`."""
        d = dict(d)
        d["baseline"] = tuple(d["baseline"]) if d.get("baseline") is not None else None
        d["picks"] = tuple(d["picks"]) if d.get("picks") is not None else None
        return cls(**d)


def default_picks(ch_names: list[str], eeg_mask: np.ndarray) -> list[str]:
    """Fronto-central channels present in the montage, else every EEG channel."""
    eeg = [n for n, m in zip(ch_names, eeg_mask, strict=True) if m]
    lower = {n.lower(): n for n in eeg}
    found = [lower[n.lower()] for n in FRONTO_CENTRAL if n.lower() in lower]
    return found if found else eeg


class Epocher:
    """Cut, baseline-correct, decimate and check epochs from filtered data.

    Parameters
    ----------
    settings : EpochSettings
        Window, baseline, picks, rejection.
    ch_names : list of str
        Channels of the filtered data, in order.
    sfreq : float
        Sampling rate of the filtered data.
    eeg_mask : array of bool
        Which channels are EEG (for the default picks).
    h_freq : float or None
        Low-pass edge of the chain (sets the decimation: :func:`decimation_factor`).
    lowpass_order : int
        Butterworth order of that edge.
    warmup_seconds : float
        Windows starting sooner than this after the filter (re)started are ``"warm-up"``.

    Attributes
    ----------
    picks : list of str
        Channels kept, in order.
    decim : int
        Decimation factor.
    n_samples : int
        Samples of the undecimated window.
    """

    def __init__(
        self,
        settings: EpochSettings,
        ch_names: list[str],
        sfreq: float,
        eeg_mask: np.ndarray,
        h_freq: float | None = None,
        warmup_seconds: float = 0.0,
        lowpass_order: int = 4,
    ) -> None:
        self.settings = settings
        self.sfreq = float(sfreq)
        names = list(ch_names)
        if settings.picks is None:
            self.picks = default_picks(names, np.asarray(eeg_mask, dtype=bool))
        else:
            missing = [p for p in settings.picks if p not in names]
            if missing:
                raise DecoderInputError(
                    f"picked channels {', '.join(missing)} are not in the recording "
                    f"(channels: {', '.join(names)})"
                )
            self.picks = list(settings.picks)
        if not self.picks:
            raise DecoderInputError("no EEG channels to epoch: pass --picks NAMES")
        self.pick_idx = np.array([names.index(p) for p in self.picks])
        # Decimation only picks samples: the chain's low-pass already removed what would fold
        # back (decimation_factor; FilterSettings.antialias when there is no low-pass edge).
        self.decim = decimation_factor(self.sfreq, settings.target_sfreq, h_freq, lowpass_order)
        self.warmup = round(warmup_seconds * self.sfreq)
        self.offset = round(settings.tmin * self.sfreq)
        self.n_samples = round((settings.tmax - settings.tmin) * self.sfreq)
        if settings.baseline is not None:
            b0, b1 = settings.baseline
            if not (settings.tmin <= b0 < b1 <= settings.tmax):
                raise DecoderInputError(
                    f"baseline {settings.baseline} must lie within the epoch window "
                    f"[{settings.tmin}, {settings.tmax}]"
                )
            i0 = round((b0 - settings.tmin) * self.sfreq)
            i1 = max(i0 + 1, round((b1 - settings.tmin) * self.sfreq))
            self._baseline = slice(i0, i1)
        else:
            self._baseline = None

    @property
    def n_times(self) -> int:
        """Samples per decimated epoch."""
        return len(range(0, self.n_samples, self.decim))

    @property
    def times(self) -> np.ndarray:
        """Times of the decimated samples relative to the marker, in seconds."""
        return (self.offset + np.arange(0, self.n_samples, self.decim)) / self.sfreq

    def start_index(self, marker_sample: int) -> int:
        """First sample of the window of a marker at sample ``marker_sample``."""
        return int(marker_sample) + self.offset

    def cut(
        self, segment: np.ndarray, age: int | None = None, raw_segment: np.ndarray | None = None
    ) -> tuple[np.ndarray, str | None]:
        """Turn one undecimated window into an epoch.

        Parameters
        ----------
        segment : ndarray, shape (n_channels, n_samples)
            Filtered data of all channels for this window.
        age : int or None
            Samples since the filter (re)started, at the window's first sample (``None``: do
            not check the warm-up).
        raw_segment : ndarray, shape (n_channels, n_samples) or None
            The same window unfiltered, in µV: a channel whose standard deviation in it is
            below ``settings.flat_uv`` went flat (a lost electrode or a dead input
            poisons the average reference), making the epoch ``"flat channel"``.

        Returns
        -------
        epoch : ndarray, shape (n_picks, n_times)
            Decimated epoch (baseline-corrected if asked).
        reason : str or None
            ``"non-finite"`` (the window touches a non-finite sample), ``"warm-up"`` (it starts
            less than ``warmup_seconds`` after the filter started), ``"flat channel"``,
            ``"rejected: amplitude"`` (peak-to-peak on a picked channel above ``reject_uv``),
            or ``None`` for a good epoch.
        """
        x = segment[self.pick_idx]
        if not np.isfinite(x).all():
            return np.zeros((len(self.picks), self.n_times)), Undecodable.NON_FINITE
        if age is not None and age < self.warmup:
            return x[:, :: self.decim], Undecodable.WARM_UP
        flat = self.settings.flat_uv
        if raw_segment is not None and flat is not None and (raw_segment.std(axis=1) < flat).any():
            return x[:, :: self.decim], Undecodable.FLAT_CHANNEL
        if self._baseline is not None:
            x = x - x[:, self._baseline].mean(axis=1, keepdims=True)
        limit = self.settings.reject_uv
        if limit is not None and np.ptp(x, axis=1).max() > limit:
            return x[:, :: self.decim], Undecodable.REJECTED
        return x[:, :: self.decim], None

    def epochs_at(
        self,
        data: np.ndarray,
        marker_samples: np.ndarray,
        age: np.ndarray | None = None,
        gap_samples: np.ndarray | None = None,
        raw_data: np.ndarray | None = None,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Cut epochs from a whole filtered recording.

        Parameters
        ----------
        data : ndarray, shape (n_channels, n_total)
            Filtered recording.
        marker_samples : ndarray of int, shape (n_markers,)
            Sample index of each marker.
        age : ndarray of int, shape (n_total,) or None
            Samples since the filter (re)started (from :func:`~decoder.preprocessing.filter_raw`).
        gap_samples : ndarray of int or None
            First sample after each timestamp gap: a window spanning one is a ``"gap"``.
        raw_data : ndarray, shape (n_channels, n_total) or None
            The recording unfiltered in µV, for the flat-channel check.

        Returns
        -------
        X : ndarray, shape (n_markers, n_picks, n_times)
            Epochs (rows that are not good hold whatever was cut, or zeros).
        reasons : ndarray of object, shape (n_markers,)
            ``None`` for a good epoch, else one of :data:`REASONS`.
        """
        n = len(marker_samples)
        X = np.zeros((n, len(self.picks), self.n_times))
        reasons = np.full(n, None, dtype=object)
        gaps = np.sort(np.asarray(gap_samples if gap_samples is not None else [], dtype=int))
        for i, m in enumerate(np.asarray(marker_samples, dtype=int)):
            s = self.start_index(m)
            if s < 0 or s + self.n_samples > data.shape[1]:
                reasons[i] = Undecodable.OUTSIDE
                continue
            k = np.searchsorted(gaps, s, side="right")
            if k < gaps.size and gaps[k] < s + self.n_samples:
                reasons[i] = Undecodable.GAP
                continue
            X[i], reasons[i] = self.cut(
                data[:, s : s + self.n_samples],
                None if age is None else int(age[s]),
                None if raw_data is None else raw_data[:, s : s + self.n_samples],
            )
        return X, reasons
