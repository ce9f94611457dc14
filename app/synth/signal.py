"""Synthetic EEG with error-related potentials: pure numpy, no LSL, no threads.

The model of a person wearing a cap, in microvolts, on a standard 10-20 montage:

* background: 1/f ("pink") noise per cortical source, mixed across channels with a
  distance-based correlation (volume conduction) computed from MNE's 10-20 template
  positions, plus a little white sensor noise;
* a posterior 10 Hz alpha rhythm (narrow-band noise, so it waxes and wanes);
* occasional eye blinks, large on the frontopolar channels and fading towards the back;
* 50 Hz line noise with a different gain per electrode;
* optional move-locked eye movements (``saccade_amplitude`` > 0): the eyes follow the agent,
  so every move is followed ~200 ms later by a horizontal saccade (left or right) that drifts
  back over about half a second; an erroneous move, which lands somewhere unexpected, draws a
  larger one (``error_saccade_gain``). It shows on the frontal/temporal channels with opposite
  signs on the two sides, and on a bipolar ``HEOG`` channel when the generator has one
  (``eog=True``). A decoder that reads eye movements instead of ErrPs can so be caught;
* event responses: every move evokes a small visual ERP over occipital channels, and an
  erroneous move adds the ErrP — a fronto-central negativity near 250 ms followed by a
  positivity near 350 ms (report section 2.2), with trial-to-trial amplitude variability and
  latency jitter. ``snr`` scales the ErrP against the unchanged background.

:class:`EEGGenerator` produces consecutive chunks. Its output does not depend on how the
samples are chunked (random draws are made time-major and blinks are scheduled by their own
generator), so a live stream and an offline simulation with the same seed agree sample for
sample. :func:`simulate_calibration_raw` builds a whole calibration recording in one call.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, fields, replace

import numpy as np
from scipy import signal as sps

from app.synth.limits import MAX_SFREQ

#: Channel order of the synthetic cap: the first ``n`` names are used for ``n`` channels.
#: The first 32 are a common 32-channel 10-20 layout that includes FCz and Cz.
CHANNELS_64 = (
    # 32-channel layout
    "Fp1", "Fp2", "F7", "F3", "Fz", "F4", "F8",
    "FC5", "FC1", "FCz", "FC2", "FC6",
    "T7", "C3", "Cz", "C4", "T8",
    "CP5", "CP1", "CPz", "CP2", "CP6",
    "P7", "P3", "Pz", "P4", "P8",
    "PO3", "PO4", "O1", "Oz", "O2",
    # extension to 64 channels (10-10 positions)
    "Fpz", "AF7", "AF3", "AFz", "AF4", "AF8", "F5", "F1", "F2", "F6",
    "FT7", "FC3", "FC4", "FT8", "C5", "C1", "C2", "C6",
    "TP7", "CP3", "CP4", "TP8", "P5", "P1", "P2", "P6",
    "PO7", "POz", "PO8", "FT9", "FT10", "Iz",
)  # fmt: skip

MIN_CHANNELS = 16
MAX_CHANNELS = len(CHANNELS_64)

#: The montage the positions come from (``colin27_1020`` is MNE's new name for
#: ``standard_1020``; same template positions, without the deprecation warning).
_MONTAGE_NAMES = ("colin27_1020", "standard_1020")

# Julius O. Smith's 4-pole approximation of a -10 dB/decade (1/f power) filter.
_PINK_B = np.array([0.049922035, -0.095993537, 0.050612699, -0.004408786])
_PINK_A = np.array([1.0, -2.494956002, 2.017265875, -0.522189400])


def channel_names(n_channels: int = 32) -> list[str]:
    """Names of the synthetic cap's first ``n_channels`` electrodes.

    Parameters
    ----------
    n_channels : int
        Between 16 and 64; every choice includes FCz and Cz.
    """
    if not MIN_CHANNELS <= n_channels <= MAX_CHANNELS:
        raise ValueError(
            f"the synthetic subject has {MIN_CHANNELS} to {MAX_CHANNELS} channels, got {n_channels}"
        )
    return list(CHANNELS_64[:n_channels])


def make_montage():
    """MNE's template 10-20 montage (``mne.channels.DigMontage``)."""
    import mne

    available = set(mne.channels.get_builtin_montages())
    name = next(n for n in _MONTAGE_NAMES if n in available)
    return mne.channels.make_standard_montage(name)


@functools.cache
def _template_positions() -> dict[str, np.ndarray]:
    return dict(make_montage().get_positions()["ch_pos"])


def channel_positions(names: list[str]) -> np.ndarray:
    """3-D positions in metres, shape (n_channels, 3), from the template montage."""
    pos = _template_positions()
    return np.array([pos[n] for n in names], dtype=float)


@dataclass(frozen=True, slots=True)
class SignalParams:
    """Every knob of the synthetic EEG (amplitudes in µV, times in seconds).

    With the defaults, decoders such as xDAWN + shrinkage LDA or xDAWN covariances + tangent
    space + logistic regression on 1–10 Hz, 0.1–0.6 s epochs reach 0.73–0.82 balanced
    accuracy (5-fold CV) on a 10-minute, 20 %-error calibration run (``docs/benchmarks.md``).
    ``snr`` scales the ErrP amplitudes (``snr=0`` removes it, 2 makes it easy). The ErrP
    amplitudes are at FCz, where the background is ~6 µV RMS in the 1–10 Hz band.
    """

    snr: float = 1.0
    # ErrP at FCz (negativity then positivity), before snr scaling
    errp_neg_amplitude: float = 10.0
    errp_pos_amplitude: float = 12.0
    errp_neg_latency: float = 0.25
    errp_pos_latency: float = 0.35
    errp_neg_width: float = 0.035
    errp_pos_width: float = 0.055
    errp_latency_jitter: float = 0.025
    errp_amplitude_variability: float = 0.3
    errp_spread: float = 0.06
    # generic visual ERP evoked by every move (occipital P1/N1)
    visual_erp_amplitude: float = 1.5
    # background
    background_rms: float = 10.0
    correlation_length: float = 0.06
    sensor_noise_rms: float = 1.0
    alpha_rms: float = 6.0
    alpha_freq: float = 10.0
    blink_rate: float = 0.12
    blink_amplitude: float = 120.0
    line_freq: float = 50.0
    line_rms: float = 2.0
    # move-locked horizontal saccades (0 = none), µV at the HEOG channel
    saccade_amplitude: float = 0.0
    saccade_latency: float = 0.2
    error_saccade_gain: float = 2.0

    def __post_init__(self) -> None:
        for f in fields(self):
            if not np.isfinite(getattr(self, f.name)) or getattr(self, f.name) < 0:
                raise ValueError(f"signal parameter {f.name} must be >= 0")


def _gauss(t: np.ndarray, mu: float, sigma: float) -> np.ndarray:
    return np.exp(-0.5 * ((t - mu) / sigma) ** 2)


class EEGGenerator:
    """Stateful source of synthetic EEG chunks with event responses.

    Time is "signal time": sample ``k`` is at ``k / sfreq`` seconds. Callers that stamp
    samples on a clock add their own origin.

    Parameters
    ----------
    rng : numpy.random.Generator
        The only source of randomness; the same seed gives the same samples.
    n_channels : int
        16 to 64 channels named by :func:`channel_names`.
    sfreq : float
        Sampling rate in Hz (> 2 × line frequency).
    params : SignalParams | None
        Signal knobs; keyword arguments override single fields (``snr=0.5``).
    eog : bool
        Append a bipolar horizontal EOG channel ``HEOG`` (type ``eog``, see :attr:`ch_types`).
    """

    def __init__(
        self,
        rng: np.random.Generator,
        n_channels: int = 32,
        sfreq: float = 512.0,
        params: SignalParams | None = None,
        eog: bool = False,
        **overrides: float,
    ) -> None:
        if not 0 < sfreq <= MAX_SFREQ:
            raise ValueError(f"sampling rate must be > 0 and at most {MAX_SFREQ:g} Hz, got {sfreq}")
        self.params = replace(params or SignalParams(), **overrides)
        if sfreq <= 2 * self.params.line_freq:
            raise ValueError(
                f"sampling rate {sfreq} Hz is too low for {self.params.line_freq} Hz line noise"
            )
        self.ch_names = channel_names(n_channels) + (["HEOG"] if eog else [])
        self.ch_types = ["eeg"] * n_channels + (["eog"] if eog else [])
        self.n_channels = n_channels
        self._n_out = n_channels + int(eog)
        self.sfreq = float(sfreq)
        self.n_generated = 0

        # independent streams so that event order and chunking do not interact
        seeds = rng.integers(0, 2**63 - 1, size=4)
        self._noise_rng = np.random.default_rng(seeds[0])
        self._blink_rng = np.random.default_rng(seeds[1])
        self._trial_rng = np.random.default_rng(seeds[2])
        layout_rng = np.random.default_rng(seeds[3])
        # derived, not drawn from ``rng``: the other streams stay what they were
        self._saccade_rng = np.random.default_rng([int(seeds[2]), 1])
        self._eog_rng = np.random.default_rng([int(seeds[0]), 2])

        p = self.params
        pos = channel_positions(self.ch_names[:n_channels])
        self._pos = pos
        dist = np.linalg.norm(pos[:, None, :] - pos[None, :, :], axis=-1)
        # exponential kernel: positive definite in 3-D, neighbours correlate ~0.5-0.7
        corr = np.exp(-dist / max(p.correlation_length, 1e-6))
        self._mix = np.linalg.cholesky(corr + 1e-9 * np.eye(n_channels)).T  # (src, ch)

        self._pink_zi = np.zeros((len(_PINK_A) - 1, n_channels))
        self._pink_gain = 1.0 / self._filter_rms(_PINK_B, _PINK_A)
        b, a = sps.iirpeak(p.alpha_freq, Q=4.0, fs=self.sfreq)
        self._alpha_ba = (b, a)
        self._alpha_zi = np.zeros((len(a) - 1, 2))
        self._alpha_gain = 1.0 / self._filter_rms(b, a)

        def topo(centre: str | np.ndarray, spread: float) -> np.ndarray:
            c = self._template_pos(centre) if isinstance(centre, str) else centre
            return np.exp(-0.5 * (np.linalg.norm(pos - c, axis=1) / spread) ** 2)

        self._alpha_topo = np.stack([topo("O1", 0.05), topo("O2", 0.05)], axis=1).T  # (2, ch)
        eyes = self._template_pos("Fpz") + np.array([0.0, 0.01, -0.03])
        blink = np.exp(-np.linalg.norm(pos - eyes, axis=1) / 0.03)
        self._blink_topo = blink / blink[:2].max()
        # horizontal eye dipole: each eye's corneo-retinal potential seen from the scalp, the
        # two sides with opposite signs (µV at a frontal-temporal electrode per µV of HEOG)
        side = np.array([0.035, 0.0, 0.0])
        left = np.exp(-np.linalg.norm(pos - (eyes - side), axis=1) / 0.04)
        right = np.exp(-np.linalg.norm(pos - (eyes + side), axis=1) / 0.04)
        heog = 0.5 * (left - right) / max(float(np.max(np.abs(left - right))), 1e-12)
        self._saccade_topo = np.r_[heog, [1.0]] if eog else heog
        self._blink_topo = np.r_[self._blink_topo, [0.1]] if eog else self._blink_topo

        self._errp_topo = topo("FCz", p.errp_spread)
        self._visual_topo = topo("Oz", 0.05)
        if eog:  # the EOG electrodes see no cortical response
            self._errp_topo = np.r_[self._errp_topo, [0.0]]
            self._visual_topo = np.r_[self._visual_topo, [0.0]]
        self._line_gain = p.line_rms * np.sqrt(2) * layout_rng.uniform(0.3, 1.7, n_channels)
        self._line_phase = layout_rng.uniform(0, 2 * np.pi)

        self._pending: list[tuple[int, np.ndarray]] = []  # (start sample, (n, ch) response)
        self._next_blink = self._draw_blink_gap()

    # -- helpers -----------------------------------------------------------------------
    @staticmethod
    def _template_pos(name: str) -> np.ndarray:
        return channel_positions([name])[0]

    @staticmethod
    def _filter_rms(b: np.ndarray, a: np.ndarray) -> float:
        impulse = np.zeros(1 << 15)
        impulse[0] = 1.0
        return float(np.sqrt(np.sum(sps.lfilter(b, a, impulse) ** 2)))

    def _draw_blink_gap(self) -> float:
        rate = self.params.blink_rate
        if rate <= 0:
            return np.inf
        # at least 1 s between blinks; exponential beyond that
        return 1.0 + self._blink_rng.exponential(max(1.0 / rate - 1.0, 0.1))

    def _add_response(self, start: float, response: np.ndarray) -> None:
        """Queue a (n, ch) response starting at signal time ``start`` seconds."""
        first = int(np.ceil(start * self.sfreq))
        self._pending.append((first, response))

    def _times_from(self, start: float, length_s: float) -> np.ndarray:
        first = int(np.ceil(start * self.sfreq))
        n = int(np.ceil(length_s * self.sfreq))
        return (first + np.arange(n)) / self.sfreq - start

    # -- public API --------------------------------------------------------------------
    @property
    def time(self) -> float:
        """Signal time of the next sample to be generated, in seconds."""
        return self.n_generated / self.sfreq

    def add_event(self, t: float, error: bool) -> None:
        """Evoke the response to a move shown at signal time ``t``.

        Parts of the response that fall before :attr:`time` (already generated) are lost,
        as for a marker arriving late; the ErrP starts ~150 ms after the move, so a marker
        a few tens of milliseconds late loses nothing that matters.

        Parameters
        ----------
        t : float
            Move onset in signal seconds.
        error : bool
            Whether the subject perceives the move as an error (adds the ErrP).
        """
        p = self.params
        rel = self._times_from(t, 0.9)
        vis = p.visual_erp_amplitude * (0.7 * _gauss(rel, 0.11, 0.02) - _gauss(rel, 0.17, 0.03))
        response = vis[:, None] * self._visual_topo[None, :]
        if error and p.snr > 0:
            gain = p.snr * max(0.0, 1.0 + p.errp_amplitude_variability * self._trial_rng.normal())
            shift = p.errp_latency_jitter * self._trial_rng.normal()
            wave = gain * (
                -p.errp_neg_amplitude * _gauss(rel, p.errp_neg_latency + shift, p.errp_neg_width)
                + p.errp_pos_amplitude * _gauss(rel, p.errp_pos_latency + shift, p.errp_pos_width)
            )
            response = response + wave[:, None] * self._errp_topo[None, :]
        if p.saccade_amplitude > 0:
            # The eyes follow the agent: a saccade to the new position, then a slow return.
            # Drawn from its own generator so that turning it on leaves the ErrP draws alone.
            gain = p.error_saccade_gain if error else 1.0
            sign = 1.0 if self._saccade_rng.random() < 0.5 else -1.0
            amp = sign * gain * p.saccade_amplitude * self._saccade_rng.uniform(0.7, 1.3)
            onset = rel - p.saccade_latency
            step = np.where(onset > 0, np.exp(-np.clip(onset, 0, None) / 0.3), 0.0)
            step *= np.clip(onset / 0.03, 0, 1)  # a saccade takes ~30 ms
            response = response + (amp * step)[:, None] * self._saccade_topo[None, :]
        self._add_response(t, response)

    def generate(self, n_samples: int) -> np.ndarray:
        """Produce the next ``n_samples`` samples.

        Returns
        -------
        data : ndarray, shape (n_channels, n_samples)
            EEG in microvolts (float64).
        """
        n = int(n_samples)
        if n <= 0:
            return np.zeros((self._n_out, 0))
        p = self.params
        c = self.n_channels
        start = self.n_generated
        stop = start + n

        # time-major draws: consecutive chunks concatenate to the same stream of numbers
        z = self._noise_rng.standard_normal((n, 2 * c + 2))
        pink, self._pink_zi = sps.lfilter(_PINK_B, _PINK_A, z[:, :c], axis=0, zi=self._pink_zi)
        x = (p.background_rms * self._pink_gain) * (pink @ self._mix)
        x += p.sensor_noise_rms * z[:, c : 2 * c]
        b, a = self._alpha_ba
        alpha, self._alpha_zi = sps.lfilter(b, a, z[:, 2 * c :], axis=0, zi=self._alpha_zi)
        x += (p.alpha_rms * self._alpha_gain) * (alpha @ self._alpha_topo)
        k = np.arange(start, stop)
        line = np.sin(2 * np.pi * p.line_freq * k / self.sfreq + self._line_phase)
        x += line[:, None] * self._line_gain[None, :]
        if self._n_out > c:  # the bipolar EOG channel: its own sensor noise only
            x = np.hstack([x, 3.0 * p.sensor_noise_rms * self._eog_rng.standard_normal((n, 1))])

        # blinks scheduled on their own generator: independent of chunking
        while self._next_blink * self.sfreq < stop:
            dur = self._blink_rng.uniform(0.25, 0.4)
            amp = p.blink_amplitude * self._blink_rng.uniform(0.6, 1.2)
            rel = self._times_from(self._next_blink, dur)
            wave = amp * np.sin(np.pi * np.clip(rel / dur, 0, 1)) ** 2
            self._add_response(self._next_blink, wave[:, None] * self._blink_topo[None, :])
            self._next_blink += self._draw_blink_gap()

        keep = []
        for first, resp in self._pending:
            lo, hi = max(first, start), min(first + len(resp), stop)
            if lo < hi:
                x[lo - start : hi - start] += resp[lo - first : hi - first]
            if first + len(resp) > stop:
                keep.append((first, resp))
        self._pending = keep
        self.n_generated = stop
        return x.T


def calibration_schedule(
    duration_s: float,
    rng: np.random.Generator,
    error_rate: float = 0.2,
    interval: tuple[float, float] = (1.5, 2.0),
    start_s: float = 1.0,
) -> tuple[np.ndarray, np.ndarray]:
    """Open-loop move times and labels: one move every ``interval`` s, ``error_rate`` errors.

    Returns
    -------
    onsets : ndarray, shape (n_moves,)
        Move times in seconds, the last one at least 1 s before ``duration_s``.
    is_error : ndarray of bool, shape (n_moves,)
    """
    if not 0 <= error_rate <= 1:
        raise ValueError(f"error_rate must be in [0, 1], got {error_rate}")
    lo, hi = interval
    if not 0 < lo <= hi:
        raise ValueError(f"interval must be 0 < low <= high, got {interval}")
    onsets = []
    t = start_s
    while t < duration_s - 1.0:
        onsets.append(t)
        t += rng.uniform(lo, hi)
    onsets_a = np.array(onsets, dtype=float)
    return onsets_a, rng.random(len(onsets_a)) < error_rate


def simulate_calibration_raw(
    duration_s: float,
    rng: np.random.Generator,
    n_channels: int = 32,
    sfreq: float = 512.0,
    error_rate: float = 0.2,
    interval: tuple[float, float] = (1.5, 2.0),
    eog: bool = False,
    **signal_kwargs: float,
):
    """Simulate an open-loop calibration recording as an MNE Raw.

    Parameters
    ----------
    duration_s : float
        Length of the recording in seconds.
    rng : numpy.random.Generator
        Source of all randomness (schedule and signal).
    n_channels, sfreq : int, float
        Cap size and sampling rate (see :class:`EEGGenerator`).
    error_rate : float
        Fraction of erroneous moves.
    interval : (float, float)
        Uniform range of the time between moves, in seconds.
    eog : bool
        Add the bipolar ``HEOG`` channel (type ``eog``).
    **signal_kwargs
        Fields of :class:`SignalParams` (``snr=...``, ``saccade_amplitude=...``).

    Returns
    -------
    raw : mne.io.RawArray
        EEG in volts with the template montage and annotations ``"error"`` / ``"correct"``
        (zero duration) at the move onsets.
    """
    import mne

    from app.streams.markers import CORRECT_LABEL, ERROR_LABEL

    onsets, is_error = calibration_schedule(duration_s, rng, error_rate, interval)
    gen = EEGGenerator(rng, n_channels=n_channels, sfreq=sfreq, eog=eog, **signal_kwargs)
    for t, err in zip(onsets, is_error, strict=True):
        gen.add_event(float(t), bool(err))
    data = gen.generate(round(duration_s * sfreq))
    info = mne.create_info(gen.ch_names, sfreq, ch_types=gen.ch_types)
    raw = mne.io.RawArray(data * 1e-6, info, verbose="error")
    raw.set_montage(make_montage(), verbose="error", on_missing="ignore")
    labels = [ERROR_LABEL if e else CORRECT_LABEL for e in is_error]
    raw.set_annotations(mne.Annotations(onsets, np.zeros(len(onsets)), labels))
    return raw
