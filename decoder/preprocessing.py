"""Causal preprocessing shared by calibration, replay and the online loop.

A band-pass (and optional notch) designed by MNE as IIR second-order sections, applied with
``scipy.signal.sosfilt`` carrying the filter state from one chunk to the next, then a common
average reference over the EEG channels. Because every step is causal and the state is carried,
filtering a recording in one call or sample by sample gives the same numbers, so a classifier
is never trained on data filtered differently from what it sees live.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import mne
import numpy as np
from scipy import signal

from decoder.errors import DecoderInputError


@dataclass(frozen=True)
class FilterSettings:
    """Settings of the causal chain.

    Parameters
    ----------
    l_freq, h_freq : float or None
        Band-pass edges in Hz (``None`` drops that edge). Default 0.1–25 Hz.
    notch : float or None
        Line frequency to remove (50 or 60 Hz) with a narrow band-stop, or ``None``.
    order : int
        Butterworth order of each edge.
    car : bool
        Re-reference EEG channels to their common average.
    """

    l_freq: float | None = 0.1
    h_freq: float | None = 25.0
    notch: float | None = None
    order: int = 4
    car: bool = True

    def to_dict(self) -> dict:
        """JSON-compatible form."""
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> FilterSettings:
        """Inverse of :meth:`to_dict`."""
        return cls(**d)


def design_sos(settings: FilterSettings, sfreq: float) -> np.ndarray:
    """Design the second-order sections of the band-pass and notch with MNE.

    Returns
    -------
    sos : ndarray, shape (n_sections, 6)
        Empty (0, 6) when no filtering was asked for.
    """
    nyq = sfreq / 2.0
    l_freq, h_freq = settings.l_freq, settings.h_freq
    if h_freq is not None and h_freq >= nyq:
        raise DecoderInputError(
            f"high cut-off {h_freq} Hz must be below Nyquist ({nyq} Hz): lower --h-freq"
        )
    if l_freq is not None and h_freq is not None and l_freq >= h_freq:
        raise DecoderInputError(f"--l-freq {l_freq} must be below --h-freq {h_freq}")
    iir = dict(order=settings.order, ftype="butter", output="sos")
    sections = []
    if l_freq is not None or h_freq is not None:
        design = mne.filter.create_filter(
            None, sfreq, l_freq, h_freq, method="iir", iir_params=iir, phase="forward",
            verbose=False,
        )  # fmt: skip
        sections.append(design["sos"])
    if settings.notch is not None:
        if settings.notch + 1.0 >= nyq:
            raise DecoderInputError(f"notch {settings.notch} Hz is above Nyquist ({nyq} Hz)")
        # l_freq > h_freq makes MNE design a band-stop; ±1 Hz around the line frequency.
        design = mne.filter.create_filter(
            None, sfreq, settings.notch + 1.0, settings.notch - 1.0, method="iir",
            iir_params=dict(order=2, ftype="butter", output="sos"), phase="forward",
            verbose=False,
        )  # fmt: skip
        sections.append(design["sos"])
    if not sections:
        return np.zeros((0, 6))
    return np.vstack(sections)


class CausalFilter:
    """Chunk-wise causal band-pass + notch + common average reference.

    Parameters
    ----------
    settings : FilterSettings
        Filter design.
    sfreq : float
        Sampling rate in Hz.
    eeg_mask : array of bool, shape (n_channels,)
        Channels that are EEG: only they are re-referenced (and enter the average).

    Notes
    -----
    The state starts at the steady state for the first sample of the first chunk (``sosfilt_zi``
    scaled by that sample). That needs nothing from the future and avoids a multi-second
    transient from amplifier DC offsets, which can be thousands of microvolts.
    """

    def __init__(self, settings: FilterSettings, sfreq: float, eeg_mask: np.ndarray) -> None:
        self.settings = settings
        self.sfreq = float(sfreq)
        self.eeg_mask = np.asarray(eeg_mask, dtype=bool)
        self.sos = design_sos(settings, self.sfreq)
        self._zi: np.ndarray | None = None
        self._car = settings.car and int(self.eeg_mask.sum()) > 1

    @property
    def n_channels(self) -> int:
        """Number of channels expected per chunk."""
        return int(self.eeg_mask.size)

    def reset(self) -> None:
        """Forget the filter state (the next chunk starts a new recording)."""
        self._zi = None

    def process(self, chunk: np.ndarray) -> np.ndarray:
        """Filter one chunk and return it re-referenced.

        Parameters
        ----------
        chunk : ndarray, shape (n_channels, n_samples)
            Consecutive samples, any unit (the decoder uses microvolts).

        Returns
        -------
        out : ndarray, shape (n_channels, n_samples), float64
        """
        x = np.asarray(chunk, dtype=np.float64)
        if x.ndim != 2 or x.shape[0] != self.n_channels:
            raise DecoderInputError(
                f"expected a chunk of shape ({self.n_channels}, n_samples), got {x.shape}"
            )
        if x.shape[1] == 0:
            return x.copy()
        if len(self.sos):
            if self._zi is None:
                zi0 = signal.sosfilt_zi(self.sos)  # (n_sections, 2)
                self._zi = zi0[:, None, :] * x[None, :, 0, None]
            y, self._zi = signal.sosfilt(self.sos, x, axis=1, zi=self._zi)
        else:
            y = x.copy()
        if self._car:
            # Linear and per-sample, so it commutes with the filter and with chunking.
            y[self.eeg_mask] -= y[self.eeg_mask].mean(axis=0, keepdims=True)
        return y


def eeg_mask_of(info: mne.Info) -> np.ndarray:
    """Boolean mask of the EEG channels of ``info``."""
    mask = np.zeros(len(info["ch_names"]), dtype=bool)
    mask[mne.pick_types(info, meg=False, eeg=True, exclude=[])] = True
    return mask


def filter_raw(raw: mne.io.BaseRaw, settings: FilterSettings) -> np.ndarray:
    """Run the causal chain over a whole recording (one chunk: chunking does not matter).

    Returns
    -------
    data : ndarray, shape (n_channels, n_times)
        Filtered, re-referenced data in microvolts.
    """
    filt = CausalFilter(settings, raw.info["sfreq"], eeg_mask_of(raw.info))
    return filt.process(raw.get_data() * 1e6)
