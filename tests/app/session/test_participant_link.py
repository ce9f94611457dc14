"""The participant link, thread-free: placements and breaks between epoch windows."""

from __future__ import annotations

from itertools import pairwise

import numpy as np


def test_placements_and_breaks_fall_between_epoch_windows(rng: np.random.Generator) -> None:
    """The participant link, thread-free: a calibration block driven offline, a break."""
    from dataclasses import replace

    from app.config import SessionConfig
    from app.session.assembly import make_core
    from app.session.display import NoDisplay, ParticipantLink
    from app.session.loop import SessionLoop
    from app.session.ports import NoDecisions
    from app.streams.markers import parse_move

    config = SessionConfig()
    config = replace(config, task=replace(config.task, calibration_moves=40))
    core = make_core(config, "calibration", None, rng)
    clock = {"now": 0.0}
    published: list[tuple[str, float]] = []
    w = core.world
    link = ParticipantLink(
        NoDisplay(lambda: clock["now"]),
        lambda text, t: published.append((text, t)),
        w.coords,
        lambda s, a: int(w.next_state[s, a]),
        start=w.start,
    )
    loop = SessionLoop(core, eeg=None, decisions=NoDecisions(), presenter=link)
    core.start(0.0)
    t = 0.0
    while not core.finished:
        clock["now"] = t
        if 20.0 <= t < 20.01:
            core.pause(t, True)
        if 30.0 <= t < 30.01:
            core.pause(t, False)
        loop.step(t)
        t = round(t + 0.01, 6)
    moves = {r.move_id: r for r in core.records()}
    windows = [(r.marker_time, r.window_end) for r in moves.values()]
    others = [(text, ts) for text, ts in published if parse_move(text) is None]
    for _, ts in others:  # never inside a move's epoch window
        assert not any(t0 <= ts < t1 for t0, t1 in windows)
    placed = [ts for text, ts in others if '"placement"' in text]
    # Each time the next move starts elsewhere than the last one ended (after a scripted
    # error, at each new pass along the trajectory): one placement, before that move.
    recs = [moves[i] for i in sorted(moves)]
    jumps = sum(a.next_state != b.state for a, b in pairwise(recs))
    assert 0 < len(placed) == link.placements == jumps
    assert [text for text, _ in others if "event" in text] == [
        '{"event":"pause"}',
        '{"event":"resume"}',
    ]
    pause_t = next(ts for text, ts in others if text == '{"event":"pause"}')
    assert pause_t >= 20.0 and not any(20.0 <= r.marker_time < 30.0 for r in moves.values())
    # The move markers are the display's times (NoDisplay: the step's time).
    assert [m for m, _, _ in link.presented] == sorted(moves)
