"""The montage check before a session: is every EEG channel usable, is the stream sane?

:func:`check_stream` records a few seconds of an LSL EEG stream and judges it:

- per EEG channel, :func:`decoder.quality.assess_channels`: RMS, line-noise ratio, robust z,
  and a flag (``ok``, ``flat``, ``railed``, ``noisy``);
- the sampling rate measured from the timestamps against the nominal one (drift beyond
  :data:`app.streams.rate.REFUSE_SHARE` fails, beyond ``WARN_SHARE`` warns — the session's own
  rule: a stream that does not deliver what it promises shifts every epoch window) and
  samples lost;
- units: data declared in µV whose median RMS is below :data:`decoder.quality.FLAT_UV` while
  being far from zero is a stream in volts labelled µV (every channel would read "flat").

``errp-irl check`` prints the table; a session runs the same check at its start and refuses
to calibrate on a failing montage unless told to.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass

import numpy as np

from app.config import MAX_CHECK_SECONDS
from app.errors import UserError
from app.streams.rate import RateVerdict
from decoder.quality import FLAT_UV, ChannelQuality, assess_channels

logger = logging.getLogger(__name__)

#: Unit strings that mean microvolts (as LSL sources write them).
_MICROVOLTS = {"microvolts", "microvolt", "µv", "uv", "μv"}
_SCALE_TO_UV = {"volts": 1e6, "volt": 1e6, "v": 1e6, "millivolts": 1e3, "mv": 1e3}
_SCALE_TO_UV.update({"nanovolts": 1e-3, "nv": 1e-3})


@dataclass
class SignalCheck:
    """The verdict on one stretch of a stream.

    Attributes
    ----------
    stream : str
    seconds : float
        Length recorded (stream time).
    nominal_rate, measured_rate : float
        Hz.
    rate_drift : float
        ``measured / nominal - 1``.
    lost_samples : int
        Samples the acquisition counted as missing.
    quality : ChannelQuality
        Per EEG channel.
    skipped : dict of str to str
        Channels not judged (not EEG), with their type.
    units : str
        ``"ok"`` or what is wrong with them.
    problems : list of str
        One line per reason to fail (empty: passed).
    """

    stream: str
    seconds: float
    nominal_rate: float
    measured_rate: float
    rate_drift: float
    lost_samples: int
    quality: ChannelQuality
    skipped: dict[str, str]
    units: str
    problems: list[str]

    @property
    def passed(self) -> bool:
        return not self.problems

    def verdict(self) -> str:
        """One line: ``PASS (32 EEG channels)`` or ``FAIL: bad channels: T8 (noisy, ...)``."""
        if self.passed:
            return f"PASS ({len(self.quality.ch_names)} EEG channels)"
        return "FAIL: " + "; ".join(self.problems)

    def table(self) -> str:
        """The pass/fail table, one line per channel, then the stream's verdict."""
        q = self.quality
        # line %: the share of 1-40 Hz power within ±1 Hz of mains; z: robust z of the RMS
        # across channels. One precision per column, so the column reads down.
        lines = [f"{'channel':<8} {'RMS µV':>9} {'line %':>7} {'z RMS':>6}  verdict"]
        for i, name in enumerate(q.ch_names):
            line = q.line_noise_ratio[i]
            lines.append(
                f"{name:<8} {q.rms_uv[i]:>9.1f} "
                f"{'-' if not np.isfinite(line) else f'{100 * line:.1f}':>7} {q.z_rms[i]:>6.1f}  "
                f"{'ok' if q.flags[i] == 'ok' else 'FAIL ' + q.flags[i]}"
            )
        for name, kind in self.skipped.items():
            lines.append(f"{name:<8} {'':>9} {'':>7} {'':>6}  not checked (type {kind})")
        lines.append(
            f"rate: {self.measured_rate:.3f} Hz measured, {self.nominal_rate:g} nominal "
            f"({self.rate_drift * 100:+.3f} %), lost samples {self.lost_samples}; "
            f"line {q.line_freq or '?'} Hz; units: {self.units}"
        )
        verdict = "PASS" if self.passed else "FAIL: " + "; ".join(self.problems)
        lines.append(f"{self.stream}: {verdict}")
        return "\n".join(lines)

    def to_dict(self) -> dict:
        return {
            "stream": self.stream,
            "passed": self.passed,
            "problems": list(self.problems),
            "seconds": self.seconds,
            "nominal_rate": self.nominal_rate,
            "measured_rate": self.measured_rate,
            "rate_drift": self.rate_drift,
            "lost_samples": self.lost_samples,
            "units": self.units,
            "skipped": dict(self.skipped),
            **self.quality.to_dict(),
        }


def judge(
    stream: str,
    data: np.ndarray,
    times: np.ndarray,
    ch_names: list[str],
    units: list[str],
    types: list[str],
    nominal_rate: float,
    lost_samples: int = 0,
    line_freq: float | None = None,
    short: str | None = None,
) -> SignalCheck:
    """Judge recorded data (the part of :func:`check_stream` that needs no stream).

    Parameters
    ----------
    data : ndarray, shape (n_channels, n_samples)
        As the stream delivered it, in its declared ``units``.
    times : ndarray, shape (n_samples,)
        Timestamps (seconds).
    ch_names, units, types : list of str
        Per channel, from the stream description.
    short : str, optional
        Why fewer samples than asked were judged (the check then fails).
    """
    if data.shape[1] < 2 or not times[-1] > times[0]:
        raise UserError(f"stream {stream!r} delivered no data to check: is it streaming?")
    measured = (times.size - 1) / (times[-1] - times[0])
    rate = nominal_rate if nominal_rate > 0 else measured
    drift = measured / rate - 1.0
    eeg = [i for i, t in enumerate(types) if t.upper() == "EEG"] or list(range(len(ch_names)))
    skipped = {ch_names[i]: types[i] for i in range(len(ch_names)) if i not in eeg}
    scale = np.ones(len(eeg))
    unknown = []
    for k, i in enumerate(eeg):
        u = units[i].strip().lower()
        if u in _SCALE_TO_UV:
            scale[k] = _SCALE_TO_UV[u]
        elif u not in _MICROVOLTS:
            unknown.append(units[i] or "none")
    data_uv = data[eeg].astype(np.float64) * scale[:, None]
    quality = assess_channels(data_uv, rate, [ch_names[i] for i in eeg], line_freq)
    problems = []
    units_verdict = "ok"
    med_rms = float(np.median(quality.rms_uv))
    peak = float(np.nanmax(np.abs(data_uv))) if data_uv.size else 0.0
    if unknown:
        units_verdict = f"unknown unit {sorted(set(unknown))[0]!r} (read as µV)"
        problems.append(f"units {units_verdict}: declare microvolts in the stream description")
    if med_rms < FLAT_UV and peak > 0:
        units_verdict = (
            f"implausible: median RMS {med_rms:.3g} µV (scalp EEG is 5–50 µV); "
            f"×1e6 gives {med_rms * 1e6:.3g} µV — volts labelled µV?"
        )
        problems.append(f"units {units_verdict}")
    elif med_rms > 1e4:
        units_verdict = f"implausible: median RMS {med_rms:.3g} µV — raw counts or nV?"
        problems.append(f"units {units_verdict}")
    if units_verdict == "ok" or not units_verdict.startswith("implausible"):
        bad = quality.describe_bad()
        if bad:
            problems.append(f"bad channels: {bad}")
    # One rule for a stream's delivered rate, the session's own (app.streams.rate): more than
    # 2 % off is a warning, more than 10 % fails the check as it would refuse the session.
    rate_verdict = RateVerdict(name=stream, nominal=float(rate), measured=float(measured))
    if rate_verdict.level == "refused":
        problems.append(rate_verdict.message)
    elif rate_verdict.level == "warning":
        logger.warning("check: %s", rate_verdict.message)
    if lost_samples:
        problems.append(f"{lost_samples} samples lost in {times[-1] - times[0]:.1f} s")
    if short:
        problems.append(short)
    invalid = ~np.isfinite(data[eeg].astype(np.float64))
    if invalid.any():
        worst = invalid.sum(axis=1)
        names = [f"{ch_names[eeg[k]]} ({n / rate:.2f} s)" for k, n in enumerate(worst) if n]
        problems.append(
            f"NaN or infinite samples on {', '.join(names)}: the amplifier marks them invalid "
            "(a lost electrode, a saturated input)"
        )
    return SignalCheck(
        stream=stream,
        seconds=float(times[-1] - times[0]),
        nominal_rate=float(nominal_rate),
        measured_rate=float(measured),
        rate_drift=float(drift),
        lost_samples=int(lost_samples),
        quality=quality,
        skipped=skipped,
        units=units_verdict,
        problems=problems,
    )


#: Seconds without a new sample after which a check stops waiting for the rest.
_SILENT_FOR = 2.0


def check_receiver(receiver, seconds: float, line_freq: float | None = None) -> SignalCheck:
    """Judge the next ``seconds`` of a connected :class:`~app.streams.receivers.StreamReceiver`.

    The samples stay in the receiver's buffer (a session goes on with the same inlet).
    """
    if not 2 <= seconds <= MAX_CHECK_SECONDS:
        raise UserError(
            f"check seconds must be 2 (line noise needs it) to {MAX_CHECK_SECONDS:g}, got "
            f"{seconds:g}"
        )
    rate = receiver.sfreq or 1000.0
    start = receiver.n_samples
    want = start + int(seconds * rate)
    end = time.monotonic() + seconds * 3 + receiver.timeout
    last_n, last_new = start, time.monotonic()
    while receiver.n_samples < want and time.monotonic() < end:
        receiver.check()
        if receiver.n_samples != last_n:
            last_n, last_new = receiver.n_samples, time.monotonic()
        elif time.monotonic() - last_new > _SILENT_FOR:
            break  # the source stopped (it exited, or the stream was lost)
        time.sleep(0.05)
    got = receiver.n_samples - start
    data, times = receiver.get_data(seconds)
    short = None
    if got < want - start:
        short = (
            f"the stream delivered {got / rate:.1f} s of the {seconds:g} s asked "
            f"({receiver.status}): is its source still running?"
        )
    return judge(
        receiver.info.name if receiver.info is not None else "?",
        data,
        times,
        list(receiver.ch_names),
        list(receiver.units),
        list(receiver.ch_types) or ["EEG"] * receiver.n_channels,
        receiver.sfreq,
        receiver.n_missing,
        line_freq,
        short=short,
    )


def check_stream(
    name: str,
    seconds: float = 10.0,
    *,
    timeout: float = 10.0,
    line_freq: float | None = None,
    clock=None,
    stype: str = "EEG",
) -> SignalCheck:
    """Record ``seconds`` of the EEG stream ``name`` and judge it (``errp-irl check``)."""
    from app.streams.receivers import StreamReceiver

    if not 2 <= seconds <= MAX_CHECK_SECONDS:
        raise UserError(
            f"--seconds must be 2 (line noise needs it) to {MAX_CHECK_SECONDS:g}, got {seconds:g}"
        )
    receiver = StreamReceiver(
        name=name,
        stype=stype,
        bufsize=seconds + 5.0,
        timeout=timeout,
        dejitter=False,
        clock=clock,
    )
    receiver.connect()
    try:
        return check_receiver(receiver, seconds, line_freq)
    finally:
        receiver.disconnect()
