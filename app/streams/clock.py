"""The session timeline that every stream of a session stamps its samples with.

At ``speed == 1`` this is LSL's own clock (:func:`pylsl.local_clock`), so streams line up
with anything else on the network and LabRecorder records true times. At ``speed > 1``
(``errp-irl demo --fast``) the timeline runs faster than the wall clock: the synthetic subject
produces samples faster than real time, the session paces moves and epoch windows by the
same timeline, and so every waveform keeps its real shape and latency in stream time.

Two processes that build a :class:`StreamClock` with the same ``speed`` and ``origin`` share
one timeline, because :func:`pylsl.local_clock` is the machine's monotonic clock.
"""

from __future__ import annotations

import time

import pylsl

from app.streams.speed import check_speed


class StreamClock:
    """A (possibly accelerated) timeline in seconds.

    Parameters
    ----------
    speed : float
        How many timeline seconds pass per wall-clock second (1 = real time).
    origin : float | None
        The LSL local-clock time at which both timelines agree. Defaults to now.
    """

    def __init__(self, speed: float = 1.0, origin: float | None = None) -> None:
        self.speed = check_speed(speed)
        self.origin = pylsl.local_clock() if origin is None else float(origin)

    def now(self) -> float:
        """Current time on the timeline."""
        if self.speed == 1.0:
            return pylsl.local_clock()
        return self.origin + (pylsl.local_clock() - self.origin) * self.speed

    def to_wall_seconds(self, timeline_seconds: float) -> float:
        """Wall-clock duration of a timeline duration."""
        return timeline_seconds / self.speed

    def sleep(self, timeline_seconds: float) -> None:
        """Sleep for a duration measured on the timeline."""
        if timeline_seconds > 0:
            time.sleep(timeline_seconds / self.speed)

    def sleep_until(self, t: float) -> None:
        """Sleep until the timeline reaches ``t`` (returns at once if it has)."""
        self.sleep(t - self.now())

    def __repr__(self) -> str:
        return f"StreamClock(speed={self.speed}, origin={self.origin})"
