"""Does a stream deliver the rate it declares? Measured on its own timestamps, judged once.

A stream that declares 512 Hz but delivers 256 Hz would be epoched and filtered on the wrong
time base without any error. :class:`RateMonitor` fits the samples received against their
timestamps (the source's time base, which no pause of this process can bend) over the first
seconds of the stream, and checks that those timestamps keep up with the clock they arrive
on: a source that stamps every sample by its nominal rate but sends fewer is judged on
arrival instead. More than :data:`WARN_SHARE` off is a warning, more than
:data:`REFUSE_SHARE` off a refusal (about 6 s after the stream connects: with the default
3 s lead-in, a few moves may be shown before a refusal). A stretch in which this process
did not look at the stream for :data:`MAX_SILENCE` seconds (it was stopped, or starved of
CPU) restarts the measurement: what arrives after it is a backlog, not a rate.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

#: Relative deviation from the nominal rate that is said (a warning).
WARN_SHARE = 0.02
#: Relative deviation from the nominal rate that ends the session before it shows a move.
REFUSE_SHARE = 0.10
#: Seconds between two looks at the stream beyond which the measurement starts again.
MAX_SILENCE = 1.0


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
    """Measure a stream's delivered rate over its first seconds.

    Feed :meth:`update` with the session time, the samples read so far and the timestamp of
    the last of them; it returns a :class:`RateVerdict` once, and ``None`` otherwise. The
    rate is the slope of a least-squares line through (timestamp, samples so far), fitted
    over ``window`` seconds after a ``settle`` period (the first chunks of a new connection
    can arrive as a burst). When the timestamps do not advance with the session clock (off
    by more than :data:`WARN_SHARE`: a source that stamps by its nominal rate) the slope
    against arrival time is used. Without timestamps, arrival only. A lost or stalled
    stretch, or :data:`MAX_SILENCE` seconds without an update, restarts the measurement.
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
        self._points: list[tuple[float, int, float]] = []
        self._last_n = -1
        self._last_seen: float | None = None

    def restart(self) -> None:
        """Forget the measurement so far (the stream was lost or stalled)."""
        if self.verdict is None:
            self._first = None
            self._points = []

    def update(
        self,
        now: float,
        n_total: int,
        last_timestamp: float | None = None,
        wall: float | None = None,
    ) -> RateVerdict | None:
        """Judge once ``settle + window`` seconds have passed since the first arrival.

        ``now`` is the session timeline (the clock the stream's timestamps share), ``wall``
        this process's monotonic clock (default: read now) for :data:`MAX_SILENCE`.
        """
        if self.verdict is not None:
            return None
        wall = time.monotonic() if wall is None else float(wall)
        if self._last_seen is not None and wall - self._last_seen > MAX_SILENCE:
            self.restart()  # this process was away: a backlog follows, not a rate
        self._last_seen = wall
        if n_total == self._last_n:
            return None  # no chunk since: no information
        self._last_n = n_total
        if self._first is None:
            self._first = now
        if now - self._first < self.settle:
            return None
        ts = math.nan if last_timestamp is None else float(last_timestamp)
        self._points.append((now, n_total, ts))
        if now - self._points[0][0] < self.window or len(self._points) < 3:
            return None
        t = np.array([p[0] for p in self._points])
        n = np.array([p[1] for p in self._points], dtype=float)
        stamps = np.array([p[2] for p in self._points])
        measured = float(np.polyfit(t - t[0], n, 1)[0])  # on arrival
        if np.all(np.isfinite(stamps)) and np.ptp(stamps) > 0:
            keeps_up = float(np.polyfit(t - t[0], stamps - stamps[0], 1)[0])
            if abs(keeps_up - 1.0) <= WARN_SHARE:
                measured = float(np.polyfit(stamps - stamps[0], n, 1)[0])
        self.verdict = RateVerdict(self.name, self.nominal, measured)
        return self.verdict
