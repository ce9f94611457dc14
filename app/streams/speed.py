"""The range of a timeline's speed (:class:`app.streams.clock.StreamClock`).

Kept apart from the clock, which loads liblsl, so the command line and the config check a
``--speed`` before anything heavy is imported.
"""

from __future__ import annotations

from app.errors import UserError

#: Slowest and fastest timelines: below, a session or replay would wait for ages (1e-300
#: never ends); above, a step would cover more than a move's window.
MIN_SPEED, MAX_SPEED = 0.01, 100.0


def check_speed(speed: float) -> float:
    """Return ``speed`` as a float, or raise :class:`~app.errors.UserError` out of range."""
    if not MIN_SPEED <= speed <= MAX_SPEED:
        raise UserError(
            f"a speed of {speed:g} is out of range: use {MIN_SPEED:g} to {MAX_SPEED:g} "
            "(1: real time)"
        )
    return float(speed)
