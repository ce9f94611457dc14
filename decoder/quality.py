"""Channel quality: flat, railed and noisy channels from a stretch of EEG in microvolts.

Each channel gets its RMS (after removing drift with a 1 Hz high-pass), its line-noise ratio
(power within ±1 Hz of the mains frequency over the power in 1–40 Hz) and robust z-scores of
both against the other channels (median and MAD, so one bad channel does not hide another).
A channel is

- ``"flat"``: RMS below :data:`FLAT_UV` (a disconnected input, a constant trigger channel typed
  EEG, a counter that steps once in a while);
- ``"railed"``: at least :data:`RAILED_FRACTION` of its samples sit on its own extreme value,
  or it holds one level of at least :data:`RAIL_DC_UV` without signal (the amplifier
  saturated: said with its level, "railed at 20 mV");
- ``"noisy"``: RMS above :data:`NOISY_UV`, a robust z-score of log-RMS above :data:`Z_LIMIT`,
  or a robust z-score of the line-noise ratio above :data:`Z_LIMIT` while mains makes up more
  than :data:`LINE_DOMINANT` of the channel's power (poor contact; mains alone on every
  channel, as on a Muse, is the room, not the electrode) — the z-scores only with at least
  :data:`MIN_CHANNELS_FOR_Z` channels;
- ``"ok"`` otherwise.

The same rule serves calibration (bad channels are excluded and stored in the model), the
online decoder's stream health and ``errp-irl check``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import signal

#: RMS (µV, drift removed) under which a channel is flat. Scalp EEG is 5–50 µV RMS.
FLAT_UV = 0.5

#: RMS (µV, drift removed) above which a channel is noisy whatever its neighbours do.
NOISY_UV = 100.0

#: Robust z-score (median / 1.4826·MAD) above which a channel is noisy.
Z_LIMIT = 5.0

#: Line-noise ratio above which a channel with an outlying line-noise z-score is noisy.
LINE_DOMINANT = 0.8

#: Fewest channels for the robust z-scores to flag anything: a median and MAD over a handful
#: of electrodes (a 4-channel Muse) are not a reference, so there only the absolute rules
#: (flat, railed, RMS above NOISY_UV) apply.
MIN_CHANNELS_FOR_Z = 8

#: Mean level (µV, 10 mV) from which a channel without signal is railed (an amplifier at
#: a rail), not flat (a disconnected input, at most a DC offset of a few mV).
RAIL_DC_UV = 10_000.0
#: Fraction of samples on the channel's own minimum or maximum that marks it railed.
RAILED_FRACTION = 0.05

#: Floor of the MAD scale of log10(RMS), so that near-identical channels (a simulation, a
#: handful of electrodes) do not turn tiny differences into large z-scores: a channel must be
#: about 3.2× the median RMS (0.5 decades) to score 5.
_LOG_RMS_SCALE_FLOOR = 0.1

#: Floor of the MAD scale of the line-noise ratio (a fraction of the 1–40 Hz power).
_LINE_SCALE_FLOOR = 0.05


@dataclass
class ChannelQuality:
    """Quality of each channel of one stretch of data.

    Attributes
    ----------
    ch_names : list of str
    rms_uv : ndarray, shape (n_channels,)
        RMS after a 1 Hz high-pass, in µV.
    line_noise_ratio : ndarray, shape (n_channels,)
        Power within ±1 Hz of ``line_freq`` over power in 1–40 Hz (``nan`` when the line
        frequency is unknown or above Nyquist).
    z_rms : ndarray, shape (n_channels,)
        Robust z-score of log10(``rms_uv``) across channels.
    z_line_noise : ndarray, shape (n_channels,)
        Robust z-score of ``line_noise_ratio`` across channels (``0`` where ``nan``).
    flags : list of str
        Per channel: ``"ok"``, ``"flat"``, ``"railed"`` or ``"noisy"``.
    line_freq : float or None
        Mains frequency used (given, or 50/60 Hz chosen from the data).
    """

    ch_names: list[str]
    rms_uv: np.ndarray
    line_noise_ratio: np.ndarray
    z_rms: np.ndarray
    z_line_noise: np.ndarray
    flags: list[str]
    line_freq: float | None
    dc_uv: np.ndarray | None = None  # mean level per channel (a railed channel's rail)

    @property
    def bad_channels(self) -> list[str]:
        """Names of the channels not flagged ``"ok"``."""
        return [n for n, f in zip(self.ch_names, self.flags, strict=True) if f != "ok"]

    def describe_bad(self) -> str:
        """``"C3 (flat, 0.02 µV), T8 (noisy, 160 µV)"`` for messages; ``""`` when none."""
        dc = self.dc_uv if self.dc_uv is not None else np.full(len(self.ch_names), np.nan)
        parts = [
            f"{n} (railed at {d / 1000:.3g} mV)"
            if f == "railed" and np.isfinite(d)
            else f"{n} ({f}, {r:.3g} µV)"
            for n, f, r, d in zip(self.ch_names, self.flags, self.rms_uv, dc, strict=True)
            if f != "ok"
        ]
        return ", ".join(parts)

    def to_dict(self) -> dict:
        """JSON-compatible form (one entry per channel)."""
        return {
            "line_freq": self.line_freq,
            "bad_channels": self.bad_channels,
            "channels": [
                {
                    "name": n,
                    "flag": f,
                    "rms_uv": float(r),
                    "line_noise_ratio": float(ln),
                    "z_rms": float(zr),
                    "z_line_noise": float(zl),
                }
                for n, f, r, ln, zr, zl in zip(
                    self.ch_names,
                    self.flags,
                    self.rms_uv,
                    self.line_noise_ratio,
                    self.z_rms,
                    self.z_line_noise,
                    strict=True,
                )
            ],
        }


def robust_z(x: np.ndarray, scale_floor: float = 0.0) -> np.ndarray:
    """``(x - median) / max(1.4826·MAD, scale_floor)``; ``0`` where ``x`` is ``nan``."""
    x = np.asarray(x, dtype=np.float64)
    ok = np.isfinite(x)
    z = np.zeros_like(x)
    if not ok.any():
        return z
    med = np.median(x[ok])
    scale = max(1.4826 * float(np.median(np.abs(x[ok] - med))), scale_floor, 1e-12)
    z[ok] = (x[ok] - med) / scale
    return z


def _psd(data: np.ndarray, sfreq: float) -> tuple[np.ndarray, np.ndarray]:
    """Welch power density per channel at 0.5 Hz resolution: ``(freqs, pxx)``."""
    nper = int(min(data.shape[1], max(8, round(2 * sfreq))))
    return signal.welch(data, fs=sfreq, nperseg=nper, axis=1)


def _line_ratio(psd: tuple[np.ndarray, np.ndarray], freq: float) -> np.ndarray:
    f, pxx = psd
    band = (f >= 1.0) & (f <= 40.0)
    line = np.abs(f - freq) <= 1.0
    total = pxx[:, band].sum(axis=1) + pxx[:, line & ~band].sum(axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(total > 0, pxx[:, line].sum(axis=1) / total, 0.0)


#: A mains frequency counts as present when the median channel's power density within 1 Hz of
#: it is at least this many times the density 2-6 Hz to either side (a peak, not a slope).
LINE_PEAK_RATIO = 3.0


def _line_peak(psd: tuple[np.ndarray, np.ndarray], freq: float) -> float:
    """Median over channels of the power density at ``freq`` ±1 Hz over that 2-6 Hz away."""
    f, pxx = psd
    at = np.abs(f - freq) <= 1.0
    side = (np.abs(f - freq) >= 2.0) & (np.abs(f - freq) <= 6.0)
    if not at.any() or not side.any():
        return float("nan")
    with np.errstate(invalid="ignore", divide="ignore"):
        r = pxx[:, at].mean(axis=1) / np.median(pxx[:, side], axis=1)
    return float(np.nanmedian(r)) if np.isfinite(r).any() else float("nan")


def assess_channels(
    data_uv: np.ndarray,
    sfreq: float,
    ch_names: list[str],
    line_freq: float | None = None,
) -> ChannelQuality:
    """Flag flat, railed and noisy channels.

    Parameters
    ----------
    data_uv : ndarray, shape (n_channels, n_times)
        Unfiltered data in microvolts (at least a few seconds). Non-finite samples are ignored.
    sfreq : float
        Sampling rate in Hz.
    ch_names : list of str
        Channel names, same order as the rows.
    line_freq : float or None
        Mains frequency (50 or 60 Hz); ``None`` chooses the one with more power in the data,
        and reports it as ``line_freq`` only when it is a peak (:data:`LINE_PEAK_RATIO`):
        data without mains, or already low-passed below it, report ``None``.

    Returns
    -------
    quality : ChannelQuality
    """
    x = np.asarray(data_uv, dtype=np.float64)
    if x.ndim != 2 or x.shape[0] != len(ch_names):
        raise ValueError(f"data of shape {x.shape} for {len(ch_names)} channel names")
    n_ch, n = x.shape
    finite = np.isfinite(x)
    # Hold the last finite value over non-finite samples (a gap) so the filters stay finite.
    if not finite.all():
        x = x.copy()
        for i in range(n_ch):
            bad = ~finite[i]
            if bad.all():
                x[i] = 0.0
                continue
            idx = np.where(~bad, np.arange(n), 0)
            np.maximum.accumulate(idx, out=idx)
            first = int(np.argmax(~bad))
            x[i] = x[i, idx]
            x[i, :first] = x[i, first]

    if n > 3 * 13 and sfreq > 4.0:
        sos = signal.butter(2, 1.0, btype="highpass", fs=sfreq, output="sos")
        hp = signal.sosfiltfilt(sos, x - x.mean(axis=1, keepdims=True), axis=1)
    else:
        hp = x - x.mean(axis=1, keepdims=True)
    rms = np.sqrt(np.mean(hp**2, axis=1))

    nyq = sfreq / 2.0
    candidates = [line_freq] if line_freq is not None else [50.0, 60.0]
    candidates = [f for f in candidates if f + 1.0 < nyq]
    ratio = np.full(n_ch, np.nan)
    chosen = line_freq
    if candidates and n >= 16:
        psd = _psd(hp, sfreq)  # one spectrum for every candidate and the peak test
        ratios = [_line_ratio(psd, f) for f in candidates]
        k = int(np.argmax([np.median(r) for r in ratios]))
        ratio, chosen = ratios[k], candidates[k]
        if line_freq is None and not _line_peak(psd, chosen) >= LINE_PEAK_RATIO:
            chosen = None

    with np.errstate(divide="ignore"):
        log_rms = np.log10(np.maximum(rms, 1e-12))
    z_rms = robust_z(log_rms, _LOG_RMS_SCALE_FLOOR)
    z_line = robust_z(ratio, _LINE_SCALE_FLOOR)

    use_z = n_ch >= MIN_CHANNELS_FOR_Z
    flags = []
    for i in range(n_ch):
        xi = x[i]
        lo, hi = xi.min(), xi.max()
        on_rail = max(np.mean(xi == lo), np.mean(xi == hi)) if hi > lo else 1.0
        if rms[i] < FLAT_UV and abs(float(np.mean(xi))) >= RAIL_DC_UV:
            flags.append("railed")  # stuck at a level no scalp signal holds: saturated
        elif rms[i] < FLAT_UV:
            flags.append("flat")
        elif on_rail >= RAILED_FRACTION:
            flags.append("railed")
        elif (
            rms[i] > NOISY_UV
            or (use_z and z_rms[i] > Z_LIMIT)
            or (use_z and z_line[i] > Z_LIMIT and ratio[i] > LINE_DOMINANT)
        ):
            flags.append("noisy")
        else:
            flags.append("ok")
    return ChannelQuality(
        ch_names=list(ch_names),
        rms_uv=rms,
        line_noise_ratio=ratio,
        z_rms=z_rms,
        z_line_noise=z_line,
        flags=flags,
        line_freq=chosen,
        dc_uv=x.mean(axis=1),
    )
