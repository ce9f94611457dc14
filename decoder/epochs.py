"""Epochs at markers from causally filtered data: window, baseline, picks, decimation, rejection.

The same :class:`Epocher` cuts epochs from a filtered recording (calibration, evaluation) and
from the online decoder's buffer, so both see the same samples. The window of a marker at time
``t`` starts at the sample nearest ``t + tmin`` and holds ``n_samples`` consecutive samples.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from decoder.errors import DecoderInputError

#: Fronto-central electrodes where the ErrP is largest, used when present (10-10 names).
FRONTO_CENTRAL = (
    "Fz", "FCz", "Cz", "FC1", "FC2", "C1", "C2", "F1", "F2", "FC3", "FC4", "C3", "C4",
    "CPz", "CP1", "CP2",
)  # fmt: skip

#: Sampling rate the epochs are decimated to (about; an integer factor is used).
TARGET_SFREQ = 64.0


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
    """

    tmin: float = 0.0
    tmax: float = 0.8
    baseline: tuple[float, float] | None = None
    picks: tuple[str, ...] | None = None
    reject_uv: float | None = 150.0
    target_sfreq: float = TARGET_SFREQ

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
        self, settings: EpochSettings, ch_names: list[str], sfreq: float, eeg_mask: np.ndarray
    ) -> None:
        if settings.tmax <= settings.tmin:
            raise DecoderInputError(
                f"epoch window tmin={settings.tmin} tmax={settings.tmax}: tmax must exceed tmin"
            )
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
        # Decimating only picks samples: the causal low-pass (h_freq, 25 Hz by default) already
        # removed most power above the new Nyquist (32 Hz at 64 Hz), and a second anti-alias
        # filter would add delay and a second code path. What aliases is the Butterworth's
        # tail above 32 Hz (≥ 15 dB down at 39 Hz for order 4), small against ERP power.
        self.decim = max(1, round(self.sfreq / settings.target_sfreq))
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

    def cut(self, segment: np.ndarray) -> tuple[np.ndarray, bool]:
        """Turn one undecimated window into an epoch.

        Parameters
        ----------
        segment : ndarray, shape (n_channels, n_samples)
            Filtered data of all channels for this window.

        Returns
        -------
        epoch : ndarray, shape (n_picks, n_times)
            Decimated epoch (baseline-corrected if asked).
        rejected : bool
            Peak-to-peak amplitude on the picked channels exceeded ``reject_uv``.
        """
        x = segment[self.pick_idx]
        if self._baseline is not None:
            x = x - x[:, self._baseline].mean(axis=1, keepdims=True)
        limit = self.settings.reject_uv
        rejected = bool(limit is not None and np.ptp(x, axis=1).max() > limit)
        return x[:, :: self.decim], rejected

    def epochs_at(
        self, data: np.ndarray, marker_samples: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Cut epochs from a whole filtered recording.

        Parameters
        ----------
        data : ndarray, shape (n_channels, n_total)
            Filtered recording.
        marker_samples : ndarray of int, shape (n_markers,)
            Sample index of each marker.

        Returns
        -------
        X : ndarray, shape (n_markers, n_picks, n_times)
            Epochs (rows of markers whose window leaves the recording are zeros).
        rejected : ndarray of bool, shape (n_markers,)
            Amplitude rejection.
        outside : ndarray of bool, shape (n_markers,)
            Window not fully inside the recording (epoch unusable).
        """
        n = len(marker_samples)
        X = np.zeros((n, len(self.picks), self.n_times))
        rejected = np.zeros(n, dtype=bool)
        outside = np.zeros(n, dtype=bool)
        for i, m in enumerate(np.asarray(marker_samples, dtype=int)):
            s = self.start_index(m)
            if s < 0 or s + self.n_samples > data.shape[1]:
                outside[i] = True
                continue
            X[i], rejected[i] = self.cut(data[:, s : s + self.n_samples])
        return X, rejected, outside
