"""Causal preprocessing shared by calibration, replay and the online loop.

A band-pass (and optional mains notch) designed by MNE as IIR second-order sections, an
anti-alias low-pass for the decimation that follows, applied with ``scipy.signal.sosfilt``
carrying the filter state from one chunk to the next, then a common average reference over the
EEG channels. Because every step is causal and the state is carried, filtering a recording in
one call or sample by sample gives the same numbers, so a classifier is never trained on data
filtered differently from what it sees live.

A sample that is not finite on any channel (NaN, infinity, or beyond float32's range, which a
float32 stream would turn into infinity) is a gap: its output is NaN on every channel and the
filter restarts cleanly at the next finite sample. :meth:`CausalFilter.process_with_age` also
says how many samples each output lies after the last (re)start, so callers withhold epochs
while the high-pass is still ringing (:data:`WARMUP_SECONDS`).
"""

from __future__ import annotations

import mne
import numpy as np
from scipy import signal

from decoder.errors import DecoderInputError
from decoder.filter_settings import FilterSettings

#: Largest magnitude a float32 holds; a larger sample is treated as non-finite.
FLOAT32_MAX = float(np.finfo(np.float32).max)

#: Seconds after the filter (re)starts during which epochs are withheld as ``"warm-up"``: the
#: 0.1 Hz high-pass, started at the steady state of the first sample, still rings with the
#: signal's slow waves (the warm-up table in docs/benchmarks.md).
WARMUP_SECONDS = 5.0

#: Order of the anti-alias Butterworth low-pass at a third of the decimated rate.
ANTIALIAS_ORDER = 8


def warmup_seconds(settings: FilterSettings) -> float:
    """Warm-up of a chain: :data:`WARMUP_SECONDS` with a high-pass, else none."""
    return WARMUP_SECONDS if settings.l_freq is not None else 0.0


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
    if settings.antialias is not None:
        if settings.antialias >= nyq:
            raise DecoderInputError(
                f"anti-alias cut-off {settings.antialias} Hz must be below Nyquist ({nyq} Hz)"
            )
        sections.append(signal.butter(ANTIALIAS_ORDER, settings.antialias, fs=sfreq, output="sos"))
    if settings.notch is not None:
        if settings.notch + 1.0 >= nyq:
            raise DecoderInputError(f"notch {settings.notch} Hz is above Nyquist ({nyq} Hz)")
        # l_freq > h_freq makes MNE design a band-stop; ±1 Hz around the line frequency.
        design = mne.filter.create_filter(
            None, sfreq, settings.notch + 1.0, settings.notch - 1.0, method="iir",
            # order 1: one section (MNE doubles the order of a band-stop), enough for a notch
            iir_params=dict(order=1, ftype="butter", output="sos"), phase="forward",
            verbose=False,
        )  # fmt: skip
        sections.append(design["sos"])
    if not sections:
        return np.zeros((0, 6))
    return np.vstack(sections)


#: Chunks up to this many samples are filtered as one matrix product (CausalFilter._chunk_maps).
SMALL_CHUNK = 64


class CausalFilter:
    """Chunk-wise causal band-pass + notch + anti-alias + common average reference.

    Parameters
    ----------
    settings : FilterSettings
        Filter design.
    sfreq : float
        Sampling rate in Hz.
    eeg_mask : array of bool, shape (n_channels,)
        Channels that enter the average reference (EEG, not bad): only they are re-referenced.

    Notes
    -----
    The state starts at the steady state for the first sample of the first chunk (``sosfilt_zi``
    scaled by that sample). That needs nothing from the future and avoids a multi-second
    transient from amplifier DC offsets, which can be thousands of microvolts. After a
    non-finite sample it starts again the same way.
    """

    def __init__(self, settings: FilterSettings, sfreq: float, eeg_mask: np.ndarray) -> None:
        self.settings = settings
        self.sfreq = float(sfreq)
        self.eeg_mask = np.asarray(eeg_mask, dtype=bool)
        self.sos = design_sos(settings, self.sfreq)
        self._zi_unit = signal.sosfilt_zi(self.sos) if len(self.sos) else None
        self._zi: np.ndarray | None = None
        self._car_idx = np.flatnonzero(self.eeg_mask)
        self._car_all = bool(self.eeg_mask.all())
        self._car = settings.car and self._car_idx.size > 1
        self._age = 0  # samples since the last (re)start
        self._after_bad = False  # the last sample seen was not finite
        self._maps: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        self._small_plans: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        self._car_weights = np.full(self.eeg_mask.size, 1.0 / max(1, self.eeg_mask.size))
        self._z: np.ndarray | None = None  # the state in the small-chunk layout
        self._z_car = False  # that state is re-referenced (the small-chunk path keeps it so)
        self.restarts = 0  # filter restarts after non-finite samples
        self.non_finite = 0  # samples that were not finite

    @property
    def n_channels(self) -> int:
        """Number of channels expected per chunk."""
        return int(self.eeg_mask.size)

    def reset(self) -> None:
        """Forget the filter state (the next chunk starts a new recording)."""
        self._zi = self._z = None
        self._age = 0
        self._after_bad = False

    def _restart(self) -> None:
        self._zi = self._z = None
        self._age = 0
        self.restarts += 1

    def process(self, chunk: np.ndarray) -> np.ndarray:
        """Filter one chunk and return it re-referenced.

        Parameters
        ----------
        chunk : ndarray, shape (n_channels, n_samples)
            Consecutive samples in microvolts.

        Returns
        -------
        out : ndarray, shape (n_channels, n_samples), float64
            NaN on every channel at non-finite samples.
        """
        return self.process_with_age(chunk)[0]

    def process_with_age(self, chunk: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Like :meth:`process`, also returning each sample's age.

        Returns
        -------
        out : ndarray, shape (n_channels, n_samples)
        age : ndarray of int, shape (n_samples,)
            Samples since the filter last (re)started at that sample (0 at the restart), ``-1``
            at non-finite samples.
        """
        x = np.asarray(chunk, dtype=np.float64)
        if x.ndim != 2 or x.shape[0] != self.n_channels:
            raise DecoderInputError(
                f"expected a chunk of shape ({self.n_channels}, n_samples), got {x.shape}"
            )
        n = x.shape[1]
        if n == 0:
            return x.copy(), np.full(0, -1, dtype=np.int64)
        if self._z is not None and n <= SMALL_CHUNK and not self._after_bad:
            fast = self._small_chunk(x, n)
            if fast is not None:
                return fast
        age = np.empty(n, dtype=np.int64)
        # Two reading passes, no temporary of the chunk's size: NaN propagates through max,
        # and the extremes catch inf and finite values beyond float32.
        clean = bool(x.max() <= FLOAT32_MAX) and bool(x.min() >= -FLOAT32_MAX)
        if clean:
            bad = np.zeros(n, dtype=bool)
        else:
            with np.errstate(invalid="ignore"):
                bad = ~(np.abs(x) <= FLOAT32_MAX).all(axis=0)  # NaN compares False
        if not bad.any():
            if self._after_bad:
                self._restart()
                self._after_bad = False
            return self._run(x, age, 0, n), age
        self.non_finite += int(bad.sum())
        age[bad] = -1
        y = np.full_like(x, np.nan)
        d = np.diff(np.r_[0, (~bad).astype(np.int8), 0])
        for start, stop in zip(np.flatnonzero(d == 1), np.flatnonzero(d == -1), strict=True):
            if start > 0 or self._after_bad:  # this finite run follows a non-finite sample
                self._restart()
            y[:, start:stop] = self._run(x[:, start:stop], age, start, stop)
        self._after_bad = bool(bad[-1])
        return y, age

    def _chunk_maps(self, n: int) -> tuple[np.ndarray, np.ndarray]:
        """The chain over ``n`` samples as two matrices (cached per ``n``).

        The sections are linear in (input, state), so for a chunk of ``n`` samples
        ``[y | z'] = x @ M[:n] + z @ M[n:]``, where ``z`` is sosfilt's state flattened per
        channel: one BLAS product instead of a Python-level filter call, which dominates the
        cost of small chunks.
        """
        maps = self._maps.get(n)
        if maps is None:
            n_state = self.sos.shape[0] * 2
            eye = np.eye(n + n_state)
            zi = eye[:, n:].reshape(-1, self.sos.shape[0], 2).transpose(1, 0, 2)
            y, zf = signal.sosfilt(self.sos, eye[:, :n], axis=1, zi=np.ascontiguousarray(zi))
            full = np.hstack([y, zf.transpose(1, 0, 2).reshape(len(eye), n_state)])
            maps = (np.ascontiguousarray(full[:n]), np.ascontiguousarray(full[n:]))
            if len(self._maps) < 64:
                self._maps[n] = maps
        return maps

    def _small_chunk(self, x: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray] | None:
        """A small chunk of finite samples, between two small chunks: ``[x | z] @ M`` in one
        product, CAR as one matrix-vector product; ``None`` (nothing changed) when a sample is
        not finite or beyond float32, for :meth:`process_with_age`'s checks to handle.

        The sum of squares of input and state (one BLAS pass) is below ``FLOAT32_MAX ** 2``
        only when every sample is finite and within float32 (NaN compares false); a chunk it
        refuses, including the rare one of many samples near float32's limit, goes through
        the exact checks.
        """
        if self._car and not self._car_all:
            return None
        plan = self._small_plans.get(n)
        if plan is None:
            from_x, from_z = self._chunk_maps(n)
            plan = (np.ascontiguousarray(np.vstack([from_x, from_z])), np.arange(n))
            if len(self._small_plans) < 64:
                self._small_plans[n] = plan
        stacked, steps = plan
        xz = np.empty((x.shape[0], stacked.shape[0]))
        if self._car:
            # The reference commutes with the filter (one linear filter per channel, CAR a
            # linear map across channels): re-reference the input and the state instead of
            # the output, in the copy that lays them side by side.
            np.subtract(x, (self._car_weights @ x)[None, :], out=xz[:, :n])
            if not self._z_car:
                self._z = self._z - (self._car_weights @ self._z)[None, :]
                self._z_car = True
        else:
            xz[:, :n] = x
        xz[:, n:] = self._z
        flat = xz.reshape(-1)
        if not float(flat @ flat) < FLOAT32_MAX**2:
            return None
        out = xz @ stacked
        y = out[:, :n]
        self._z = out[:, n:]
        age = self._age + steps
        self._age += n
        return y, age

    def _run(self, x: np.ndarray, age: np.ndarray, start: int, stop: int) -> np.ndarray:
        n = stop - start
        age[start:stop] = self._age + np.arange(n)
        self._age += n
        if self._zi_unit is not None:
            if self._zi is None and self._z is None:
                self._zi = self._zi_unit[:, None, :] * x[None, :, 0, None]
            if n <= SMALL_CHUNK:
                # state kept per channel, (n_channels, 2 * n_sections), between small chunks
                if self._z is None:
                    self._z = self._zi.transpose(1, 0, 2).reshape(x.shape[0], -1)
                    self._z_car = False
                from_x, from_z = self._chunk_maps(n)
                out = x @ from_x
                out += self._z @ from_z
                y = out[:, :n]
                self._z = out[:, n:]
                self._z_car = False
            else:
                if self._z is not None:
                    self._zi = self._z.reshape(x.shape[0], -1, 2).transpose(1, 0, 2)
                    self._z = None
                y, self._zi = signal.sosfilt(self.sos, x, axis=1, zi=self._zi)
        else:
            y = x.copy()
        if self._car:
            # Linear and per-sample, so it commutes with the filter and with chunking. Index
            # arrays, not boolean masks, and no copy when every channel takes part.
            if self._car_all:
                y -= y.mean(axis=0, keepdims=True)
            else:
                sub = y[self._car_idx]
                y[self._car_idx] = sub - sub.mean(axis=0, keepdims=True)
        return y


def eeg_mask_of(info: mne.Info) -> np.ndarray:
    """Boolean mask of the good EEG channels of ``info`` (``info["bads"]`` excluded)."""
    mask = np.zeros(len(info["ch_names"]), dtype=bool)
    mask[mne.pick_types(info, meg=False, eeg=True, exclude="bads")] = True
    return mask


def filter_raw(
    raw: mne.io.BaseRaw, settings: FilterSettings, picks: list[str] | None = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Run the causal chain over a whole recording (one chunk: chunking does not matter).

    Parameters
    ----------
    raw : Raw
        In volts (MNE's convention).
    settings : FilterSettings
    picks : list of str or None
        Channels to filter (all of them re-referenced to their average), in this order;
        ``None``: every channel, the good EEG ones re-referenced.

    Returns
    -------
    data : ndarray, shape (n_channels, n_times)
        Filtered, re-referenced data in microvolts.
    age : ndarray of int, shape (n_times,)
        Samples since the filter (re)started (-1 at non-finite samples).
    raw_uv : ndarray, shape (n_channels, n_times)
        The unfiltered input in microvolts.
    """
    if picks is None:
        mask = eeg_mask_of(raw.info)
        x = raw.get_data()
    else:
        mask = np.ones(len(picks), dtype=bool)
        x = raw.get_data(picks=list(picks))
    filt = CausalFilter(settings, raw.info["sfreq"], mask)
    with np.errstate(over="ignore", invalid="ignore"):
        x *= 1e6
    y, age = filt.process_with_age(x)
    return y, age, x
