"""Display timing from a light sensor: when did each move's light change, relative to its marker.

The participant window's photodiode patch toggles on every move, so the sensor's signal
crosses the midpoint between its dark and bright levels once per move. Each marker is matched
to the first crossing after it (within a search window); the lag's median is the static
display offset to put into ``display.offset_ms`` and its spread the jitter that no offset
can remove.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from app.errors import UserError


@dataclass(frozen=True)
class DisplayTiming:
    """Marker-to-light lags of one check.

    Attributes
    ----------
    n_markers, n_matched : int
        Markers sent, and those with a light change in their search window.
    offset_ms_median : float
        Median lag (light minus marker): the static display offset.
    jitter_ms_median, jitter_ms_p95, jitter_ms_p99 : float
        Median, 95th and 99th percentile of ``|lag - median lag|``.
    lag_ms_min, lag_ms_max : float
        Extremes of the lag.
    """

    n_markers: int
    n_matched: int
    offset_ms_median: float
    jitter_ms_median: float
    jitter_ms_p95: float
    jitter_ms_p99: float
    lag_ms_min: float
    lag_ms_max: float

    def to_dict(self) -> dict[str, float | int]:
        return asdict(self)


def light_changes(times: np.ndarray, values: np.ndarray, max_bracket: float = 0.01) -> np.ndarray:
    """Times where the sensor crosses the midpoint of its dark and bright levels.

    The change happened between the last sample before the midpoint and the first after; it
    is placed halfway (half a sampling interval of error at most for a regular sensor). A
    crossing bracketed by more than ``max_bracket`` seconds is dropped: the sensor was not
    looking (a polling sensor descheduled by a busy machine), so its time is unknown.

    Parameters
    ----------
    times : ndarray, shape (n_samples,)
        Sample times, increasing.
    values : ndarray, shape (n_samples,)
        Sensor readings.
    max_bracket : float
        Longest interval (s) between the samples around a change for it to count.
    """
    times = np.asarray(times, dtype=float)
    values = np.asarray(values, dtype=float)
    ok = np.isfinite(values)
    times, values = times[ok], values[ok]
    if values.size < 2:
        return np.zeros(0)
    low, high = np.percentile(values, [2, 98])
    if not high - low > 0:
        return np.zeros(0)
    bright = values > (low + high) / 2
    idx = np.flatnonzero(bright[1:] != bright[:-1]) + 1
    bracket = times[idx] - times[idx - 1]
    keep = bracket <= max_bracket
    return (times[idx - 1] + bracket / 2)[keep]


def match_lags(
    markers: np.ndarray, changes: np.ndarray, window: tuple[float, float] = (-0.05, 0.25)
) -> np.ndarray:
    """Lag (s) from each marker to the first light change in ``marker + window``; NaN if none."""
    markers = np.asarray(markers, dtype=float)
    changes = np.sort(np.asarray(changes, dtype=float))
    lags = np.full(markers.size, np.nan)
    for i, t in enumerate(markers):
        j = np.searchsorted(changes, t + window[0])
        if j < changes.size and changes[j] <= t + window[1]:
            lags[i] = changes[j] - t
    return lags


def summarize_lags(lags_s: np.ndarray) -> DisplayTiming:
    """Offset and jitter of matched lags (seconds in, milliseconds out)."""
    lags = np.asarray(lags_s, dtype=float)
    ok = lags[np.isfinite(lags)] * 1000.0
    if ok.size == 0:
        raise UserError(
            "the sensor saw no light change near any marker: check that it sits on the "
            "participant window's photodiode patch (bottom-left) and that the window is shown"
        )
    median = float(np.median(ok))
    dev = np.abs(ok - median)
    return DisplayTiming(
        n_markers=int(lags.size),
        n_matched=int(ok.size),
        offset_ms_median=median,
        jitter_ms_median=float(np.median(dev)),
        jitter_ms_p95=float(np.percentile(dev, 95)),
        jitter_ms_p99=float(np.percentile(dev, 99)),
        lag_ms_min=float(ok.min()),
        lag_ms_max=float(ok.max()),
    )
