"""The session core, driven step by step with made-up timeline times (no threads, no LSL)."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from agent.demonstrations import load_trajectory
from agent.gridworld import GridWorld
from app.session.core import Pacing, SessionCore
from app.session.planners import CalibrationPlanner
from app.session.summary import build_summary, decoder_scores
from app.streams.markers import MoveMarker


def _calibration_core(rng: np.random.Generator, n_moves: int = 40):
    world = GridWorld()
    demo = load_trajectory(1, world)
    planner = CalibrationPlanner(world, list(demo.pairs), n_moves, n_moves // 5, rng)
    sent: list[tuple[MoveMarker, float]] = []
    clock = {"now": 0.0}

    def send(marker: MoveMarker) -> float:
        sent.append((marker, clock["now"]))
        return clock["now"]

    core = SessionCore(
        world, planner, Pacing(lead_in=0.0), send, mode="calibration", demonstration=demo.pairs
    )
    return core, sent, clock, planner


def test_moves_are_paced_and_never_decided_before_their_window(rng: np.random.Generator) -> None:
    core, sent, clock, _ = _calibration_core(rng)
    core.start(0.0)
    t = 0.0
    while not core.finished and t < 200:
        clock["now"] = t
        core.tick(t)
        # The decoder answers 5 ms after each window ends.
        for rec in core.records():
            if not rec.resolved and t >= rec.window_end + 0.005:
                core.deliver(rec.move_id, 0.3, t)
        t = round(t + 0.005, 6)
    assert core.finished
    times = np.array([ts for _, ts in sent])
    gaps = np.diff(times)
    assert gaps.min() >= 1.5 - 1e-9
    assert len(sent) == 40
    s = build_summary(core).to_dict()
    assert s["moves"] == s["decoded_moves"] == 40
    assert s["unaccounted_moves"] == []
    assert s["latency_ms_p50"] == pytest.approx(5.0, abs=5.1)
    assert all(r.latency_ms >= 0 for r in core.records())


def test_scripted_error_share_and_ids(rng: np.random.Generator) -> None:
    core, sent, clock, planner = _calibration_core(rng, n_moves=400)
    core.start(0.0)
    t = 0.0
    while not core.finished:
        clock["now"] = t
        core.tick(t)
        # copies of the records only when a window has ended (400 moves: ~6000 ticks)
        if any(t >= end for end in core.pending_window_ends()):
            for rec in core.records():
                if not rec.resolved and t >= rec.window_end:
                    core.deliver(rec.move_id, 0.5, t)
        t += 0.1
    ids = [m.move_id for m, _ in sent]
    assert ids == list(range(400))
    errors = [planner.scripted_error(m.state, m.action) for m, _ in sent]
    assert 0.13 < np.mean(errors) < 0.27
    # After an erroneous move the agent continues from the demonstrated cell.
    demo_states = {s for s, _ in planner.demonstration}
    assert all(m.state in demo_states for m, _ in sent)


def test_missing_decisions_time_out_and_stream_loss_pauses(rng: np.random.Generator) -> None:
    core, sent, clock, _ = _calibration_core(rng, n_moves=10)
    core.start(0.0)
    clock["now"] = 0.0
    core.tick(0.0)
    assert len(sent) == 1
    core.set_stream_state(0.5, False, "EEG stream 'x' lost")
    assert core.status == "stream-lost" and "agent paused" in core.message
    for t in np.arange(0.5, 10, 0.1):
        clock["now"] = t
        core.tick(float(t))
    assert len(sent) == 1  # no move while the stream is lost
    rec = core.records()[0]
    assert rec.p_error is None and rec.reason == "stream-lost"
    core.set_stream_state(10.0, True)
    assert core.status == "running" and "resumed" in core.message
    clock["now"] = 11.6
    core.tick(11.6)
    assert len(sent) == 2
    # A late, repeated or unknown decision is refused, not double-counted.
    assert not core.deliver(0, 0.9, 12.0)
    assert not core.deliver(99, 0.9, 12.0)
    core.abort(12.0)
    s = build_summary(core).to_dict()
    assert s["moves"] == 2 and s["undecoded_moves"] == 2 and s["unaccounted_moves"] == []
    assert s["undecoded_reasons"] == {"stream-lost": 1, "stopped": 1}


def test_truth_markers_match_moves_by_id_and_score(rng: np.random.Generator) -> None:
    core, _sent, clock, planner = _calibration_core(rng, n_moves=60)
    core.start(0.0)
    # Truth for a move not shown yet waits for it; a stray id is ignored.
    core.add_truth(0, True)
    core.add_truth(10_000, False)
    t = 0.0
    while not core.finished:
        clock["now"] = t
        core.tick(t)
        for rec in core.records():
            if rec.truth is None and rec.move_id > 0:
                err = planner.scripted_error(rec.state, rec.action)
                core.add_truth(rec.move_id, err)
            if not rec.resolved and t >= rec.window_end:
                p = 0.8 if planner.scripted_error(rec.state, rec.action) else 0.2
                core.deliver(rec.move_id, p, t)
        t += 0.1
    s = build_summary(core).to_dict()
    assert s["truth_moves"] == 60 and core.records()[0].truth is True
    assert s["ending"] == "calibration-done"
    auc, bacc, n = decoder_scores(core.records()[1:])
    assert (auc, bacc, n) == (1.0, 1.0, 59)


def test_online_irl_driven_by_decisions_in_any_order_converges(rng: np.random.Generator) -> None:
    from agent.errp_models import TrajectoryErrPModel
    from agent.online import OnlineIRL
    from app.session.planners import OnlineIRLPlanner

    world = GridWorld()
    demo = load_trajectory(1, world)
    oracle = TrajectoryErrPModel(world, demo)
    planner = OnlineIRLPlanner(OnlineIRL(world, [demo], rng=rng, max_iterations=40), 40)
    clock = {"now": 0.0}
    core = SessionCore(
        world,
        planner,
        # Moves faster than their windows: several decisions are in flight at once.
        Pacing(move_interval=0.3, window_end=0.8, lead_in=0.0, iteration_pause=0.0),
        lambda marker: clock["now"],
        mode="online",
        demonstration=demo.pairs,
    )
    core.start(0.0)
    t = 0.0
    while not core.finished and t < 2000:
        clock["now"] = t
        core.tick(t)
        ready = [r for r in core.records() if not r.resolved and t >= r.window_end]
        # Arrival order is scrambled; the agent must still see each move's own P(error).
        for k in rng.permutation(len(ready)):
            r = ready[k]
            core.deliver(r.move_id, 1.0 if oracle.is_error(r.state, r.action) else 0.0, t)
        t = round(t + 0.05, 6)
    s = build_summary(core).to_dict()
    assert s["irl_converged"] is True
    # Every iteration the learner evaluated is logged, also those with nothing left to show
    # (here the last: the evidence had settled every pair of the demonstration).
    assert s["irl_iterations"] == len(core.irl_t) == len(planner.irl.results) >= 1
    assert s["unaccounted_moves"] == [] and s["decoded_moves"] == s["moves"]
    assert planner.results[-1].reproduces_demo


@pytest.mark.parametrize(("n_moves", "n_errors"), [(80, 25), (30, 15), (40, 0)])
def test_calibration_script_has_exactly_the_set_number_of_errors(n_moves, n_errors) -> None:
    world = GridWorld()
    demo = list(load_trajectory(3, world).pairs)
    for seed in range(3):
        planner = CalibrationPlanner(world, demo, n_moves, n_errors, np.random.default_rng(seed))
        moves = []
        while (rollout := planner.next_rollout()) is not None:
            moves += rollout
        wrong = [planner.scripted_error(s, a) for s, a in moves]
        assert len(moves) == n_moves and sum(wrong) == n_errors
        # Every wrong move is followed by the demonstrated step it stood in front of.
        assert not any(a and b for a, b in itertools.pairwise(wrong))
    with pytest.raises(ValueError, match="n_errors"):
        CalibrationPlanner(world, demo, 20, 11, np.random.default_rng(0))
