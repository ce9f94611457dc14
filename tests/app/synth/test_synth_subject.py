"""The synthetic subject in closed loop: it hears the agent's moves, labels them with the
trajectory ErrP model, and stamps the truth with the move marker's own timestamp."""

from __future__ import annotations

import time

import numpy as np
import pylsl
import pytest
from waiting import wait_until

from agent.gridworld import DOWN, LEFT, UP, GridWorld
from app.streams.clock import StreamClock
from app.streams.info import marker_info
from app.streams.markers import MoveMarker, format_move
from app.streams.receivers import MarkerReceiver, StreamReceiver
from app.synth.subject import SyntheticSubject

pytestmark = pytest.mark.lsl


def test_closed_loop_truth_matches_trajectory_model(source_id):
    world = GridWorld()
    moves_name = f"moves-{source_id[-8:]}"
    outlet = pylsl.StreamOutlet(marker_info(moves_name, f"{source_id}-moves"))
    subject = SyntheticSubject(
        np.random.default_rng(1),
        name=f"synth-{source_id[-8:]}",
        source_id=source_id,
        moves_stream=moves_name,
        trajectory=1,
        n_channels=16,
    )
    with subject:
        assert subject.connected_to_agent.wait(10.0)
        with (
            MarkerReceiver(source_id=f"{source_id}-truth") as truth,
            StreamReceiver(source_id=source_id, bufsize=5.0) as eeg,
        ):
            assert wait_until(outlet.have_consumers, 5.0)
            s0 = world.state_index(0, 0)
            s1 = world.state_index(0, 1)
            plan = [(s0, UP, False), (s1, LEFT, True), (s1, UP, False), (s1, DOWN, True)]
            stamps = []
            for move_id, (state, action, _) in enumerate(plan):
                x, y = world.coords(state)
                ts = pylsl.local_clock()
                outlet.push_sample([format_move(MoveMarker(move_id, state, action, x, y))], ts)
                stamps.append(ts)
                time.sleep(0.05)
            assert wait_until(lambda: len(subject.truth) == len(plan), 5.0)
            assert truth.wait_for_markers(len(plan), timeout=5.0)
            got = truth.read_new()
            assert eeg.wait_for_samples(256, timeout=5.0)
    # the subject's own record: exact marker timestamps, labels from the trajectory model
    assert [e.move_id for e in subject.truth] == [0, 1, 2, 3]
    assert [e.timestamp for e in subject.truth] == stamps
    assert [e.error for e in subject.truth] == [err for _, _, err in plan]
    # what a listener receives (same host: clock correction of microseconds)
    assert [text for _, text in got] == ["correct", "error", "correct", "error"]
    np.testing.assert_allclose([t for t, _ in got], stamps, atol=1e-3)


def test_open_loop_is_deterministic_per_seed(source_id):
    def run(seed: int) -> list[tuple[float, bool]]:
        subject = SyntheticSubject(
            np.random.default_rng(seed),
            open_loop=True,
            name=f"synth-{source_id[-8:]}",
            source_id=f"{source_id}-{seed}",
            n_channels=16,
            clock=StreamClock(100.0),  # the timeline, not the wall clock, paces the moves
            duration=40.0,
        )
        subject.start()
        assert subject.join(timeout=10.0)
        subject.stop()
        assert subject.n_pushed == 40 * 512 + 1
        return [(round(e.timestamp - subject.t0, 9), e.error) for e in subject.truth]

    a, b, c = run(3), run(3), run(4)
    assert a == b and a != c
    gaps = np.diff([t for t, _ in a])
    assert len(a) >= 18 and gaps.min() >= 1.5 and gaps.max() <= 2.0


def test_synth_command_runs_and_refuses_bad_arguments(capsys, source_id):
    from app.cli import main

    argv = ["synth", "--open-loop", "--channels", "16", "--source-id", source_id]
    assert main([*argv, "--duration", "3", "--clock-speed", "10"]) == 0
    assert "pushed 1537 samples" in capsys.readouterr().err
    assert main([*argv, "--channels", "99"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["errp-irl synth: error: synthetic subject: the synthetic subject has "
                   "16 to 64 channels, got 99"]  # fmt: skip
    assert main([*argv, "--clock-speed", "0"]) == 2


def test_closed_loop_follows_a_new_agent_outlet(source_id):
    world = GridWorld()
    moves_name = f"moves-{source_id[-8:]}"
    subject = SyntheticSubject(
        np.random.default_rng(2),
        name=f"synth-{source_id[-8:]}",
        source_id=source_id,
        moves_stream=moves_name,
        n_channels=16,
    )
    with subject:
        for session in range(2):  # a new session: same stream name, another source id
            outlet = pylsl.StreamOutlet(marker_info(moves_name, f"{source_id}-moves-{session}"))
            assert wait_until(outlet.have_consumers, 10.0)
            marker = MoveMarker(session, world.start_state, LEFT, *world.start)
            outlet.push_sample([format_move(marker)], pylsl.local_clock())
            assert wait_until(lambda n=session + 1: len(subject.truth) == n, 5.0)
            del outlet
            assert wait_until(lambda: not subject.connected_to_agent.is_set(), 5.0)
    assert [(e.move_id, e.error) for e in subject.truth] == [(0, True), (1, True)]
