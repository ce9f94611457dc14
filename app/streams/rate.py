"""Does a stream deliver the rate it declares? Measured on arrival, judged once.

A stream that declares 512 Hz but delivers 256 Hz would be epoched and filtered on the wrong
time base without any error. :class:`RateMonitor` counts the samples that arrive over the
first seconds of the session timeline (arrival, not the stream's own timestamps: a source
that stamps by its nominal rate would hide the problem) and judges the ratio once: more than
:data:`WARN_SHARE` off is a warning, more than :data:`REFUSE_SHARE` off a refusal (about
6 s after the stream connects: with the default 3 s lead-in, a few moves may be shown
before a refusal).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: Relative deviation from the nominal rate that is said (a warning).
WARN_SHARE = 0.02
#: Relative deviation from the nominal rate that ends the session before it shows a move.
REFUSE_SHARE = 0.10


@dataclass(frozen=True)
class RateVerdict:
    """The measured rate against the nominal one."""

    name: str
    nominal: float
    measured: float

    @property
    def deviation(self) -> float:
        """``|measured - nominal| / nominal``."""
        return abs(self.measured - self.nominal) / self.nominal

    @property
    def level(self) -> str:
        """``"ok"``, ``"warning"`` or ``"refused"``."""
        if self.deviation > REFUSE_SHARE:
            return "refused"
        if self.deviation > WARN_SHARE:
            return "warning"
        return "ok"

    @property
    def message(self) -> str:
        what = (
            f"EEG stream {self.name!r} delivers {self.measured:.1f} Hz but declares "
            f"{self.nominal:g} Hz ({100 * self.deviation:.1f} % off)"
        )
        if self.level == "refused":
            return f"{what}: fix the amplifier's rate setting or its LSL app; session refused"
        if self.level == "warning":
            return f"{what}: epochs may be misplaced, check the amplifier's rate setting"
        return what


class RateMonitor:
    """Measure a stream's delivered rate over its first seconds on the session timeline.

    Feed :meth:`update` with the session time and the stream's total sample count (from any
    thread that reads it); it returns a :class:`RateVerdict` once, and ``None`` otherwise.
    The rate is the slope of a least-squares line through (arrival time, samples so far),
    fitted over ``window`` seconds after a ``settle`` period (the first chunks of a new
    connection can arrive as a burst): robust to chunked, jittery delivery. A lost or
    stalled stretch restarts the measurement.
    """

    def __init__(self, name: str, nominal: float, window: float = 5.0, settle: float = 1.0):
        if not nominal > 0:
            raise ValueError("an irregular stream has no rate to check")
        self.name = name
        self.nominal = float(nominal)
        self.window = float(window)
        self.settle = float(settle)
        self.verdict: RateVerdict | None = None
        self._first: float | None = None
        self._points: list[tuple[float, int]] = []
        self._last_n = -1

    def restart(self) -> None:
        """Forget the measurement so far (the stream was lost or stalled)."""
        if self.verdict is None:
            self._first = None
            self._points = []

    def update(self, now: float, n_total: int) -> RateVerdict | None:
        """Judge once ``settle + window`` seconds have passed since the first arrival."""
        if self.verdict is not None or n_total == self._last_n:
            return None  # judged already, or no chunk since: no information
        self._last_n = n_total
        if self._first is None:
            self._first = now
        if now - self._first < self.settle:
            return None
        self._points.append((now, n_total))
        if now - self._points[0][0] < self.window or len(self._points) < 3:
            return None
        t = np.array([p[0] for p in self._points])
        n = np.array([p[1] for p in self._points], dtype=float)
        slope = float(np.polyfit(t - t[0], n, 1)[0])
        self.verdict = RateVerdict(self.name, self.nominal, slope)
        return self.verdict
