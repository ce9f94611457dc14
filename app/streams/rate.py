"""Does a stream deliver the rate it declares? Measured on arrival, judged once.

A stream that declares 512 Hz but delivers 256 Hz would be epoched and filtered on the wrong
time base without any error. :class:`RateMonitor` counts the samples that arrive over the
first ``window`` seconds of the session timeline (arrival, not the stream's own timestamps:
a source that stamps by its nominal rate would hide the problem) and judges the ratio once:
more than :data:`WARN_SHARE` off is a warning, more than :data:`REFUSE_SHARE` off a
refusal.
"""

from __future__ import annotations

from dataclasses import dataclass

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
    """Measure a stream's delivered rate over its first ``window`` timeline seconds.

    Feed :meth:`update` with the session time and the stream's total sample count (from any
    thread that reads it); it returns a :class:`RateVerdict` once, when the window is full,
    and ``None`` otherwise. Time the stream was paused (lost or stalled) restarts the window.
    """

    def __init__(self, name: str, nominal: float, window: float = 2.5) -> None:
        if not nominal > 0:
            raise ValueError("an irregular stream has no rate to check")
        self.name = name
        self.nominal = float(nominal)
        self.window = float(window)
        self.verdict: RateVerdict | None = None
        self._start: tuple[float, int] | None = None
        self._last_n = -1

    def restart(self) -> None:
        """Forget the current window (the stream was lost or stalled)."""
        if self.verdict is None:
            self._start = None

    def update(self, now: float, n_total: int) -> RateVerdict | None:
        """Judge once ``window`` seconds have passed since the first arrival."""
        if self.verdict is not None:
            return None
        if n_total == self._last_n:
            return None  # measure from arrival to arrival: no chunk, no information
        self._last_n = n_total
        if self._start is None:
            self._start = (now, n_total)
            return None
        t0, n0 = self._start
        if now - t0 < self.window:
            return None
        self.verdict = RateVerdict(self.name, self.nominal, (n_total - n0) / (now - t0))
        return self.verdict
