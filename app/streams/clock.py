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

#: Slowest and fastest timelines: below, a session or replay would wait for ages (1e-300
#: never ends); above, a step would cover more than a move's window.
MIN_SPEED, MAX_SPEED = 0.01, 100.0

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
        if not MIN_SPEED <= speed <= MAX_SPEED:
            from app.errors import UserError

            raise UserError(
                f"a speed of {speed:g} is out of range: use {MIN_SPEED:g} to {MAX_SPEED:g} "
                "(1: real time)"
            )
        self.speed = float(speed)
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
