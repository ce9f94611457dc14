"""The step-wise online IRL: watched moves only, memory of decoded ErrPs."""

from __future__ import annotations

import numpy as np

from agent.demonstrations import load_trajectory
from agent.errp_models import TrajectoryErrPModel
from agent.errp_source import Move
from agent.gridworld import FINAL, GridWorld
from agent.online import ErrPMemory, IterationResult, OnlineIRL, run_online


class CountingSource:
    """Wraps an oracle; counts decodings and makes some moves undecodable."""

    def __init__(self, inner, undecodable_every=0):
        self.inner = inner
        self.calls = 0
        self.every = undecodable_every

    def p_error(self, move: Move):
        self.calls += 1
        if self.every and self.calls % self.every == 0:
            return None
        return self.inner.p_error(move)


def setup(traj=1, accuracy=1.0, seed=0, **kw):
    w = GridWorld()
    demo = load_trajectory(traj, w)
    src = TrajectoryErrPModel(w, [demo], accuracy=accuracy, rng=np.random.default_rng(seed + 50))
    irl = OnlineIRL(w, [demo], rng=np.random.default_rng(seed), **kw)
    return w, demo, src, irl


def test_step_wise_api():
    w, _demo, src, irl = setup(max_rollout_moves=12)
    moves = irl.plan_rollout()
    assert moves == irl.plan_rollout()
    assert moves[-1][1] == FINAL or len(moves) == 12
    for s, a in moves:
        irl.observe(s, a, src.p_error(Move(irl.next_move_id(), s, a, int(w.next_state[s, a]))))
    res = irl.end_iteration()
    assert isinstance(res, IterationResult) and res.iteration == 1 == irl.iteration
    assert irl.t_history == [res.t] and res.moves == len(moves)
    assert irl.weights.shape == (26,) and irl.feature_names[-1] == "ErrP"
    assert isinstance(irl.memory, ErrPMemory) and irl.memory.counts.sum() == len(moves)


def test_converges_on_trajectory1_in_hundreds_of_watched_moves():
    for accuracy in (1.0, 0.9):
        moves = []
        for seed in range(5):
            w, _demo, src, irl = setup(accuracy=accuracy, seed=seed)
            counting = CountingSource(src)
            res = run_online(irl, counting, w)
            assert res.converged and res.reproduces_demo
            # Every decoding is of a watched move: nothing is simulated for the planner.
            assert counting.calls == res.watched_moves == irl.memory.counts.sum()
            moves.append(res.watched_moves)
        assert np.median(moves) < 500


def test_undecodable_moves_are_tolerated():
    w, _demo, src, irl = setup(seed=3)
    counting = CountingSource(src, undecodable_every=5)
    res = run_online(irl, counting, w)
    assert res.converged
    assert res.undecoded_moves == counting.calls // 5 > 0
    assert irl.memory.counts.sum() == res.watched_moves - res.undecoded_moves


def test_nan_is_undecodable():
    _w, _demo, _src, irl = setup()
    s, a = irl.plan_rollout()[0]
    irl.observe(s, a, float("nan"))
    assert irl.undecoded_moves == 1 and irl.memory.counts.sum() == 0


def test_manual_driving_matches_run_online():
    w, _demo, src, irl = setup(accuracy=0.9, seed=2)
    res = run_online(irl, src, w)
    w2, _, src2, irl2 = setup(accuracy=0.9, seed=2)
    while not irl2.done:
        for s, a in irl2.plan_rollout():
            m = Move(irl2.next_move_id(), s, a, int(w2.next_state[s, a]))
            irl2.observe(s, a, src2.p_error(m))
        irl2.end_iteration()
    assert irl2.t_history == res.t_history and irl2.watched_moves == res.watched_moves


def test_plain_mean_memory_is_pluggable():
    w, demo, src, _ = setup()
    mem = ErrPMemory(w.n_states, w.n_actions, prior=0.5)
    irl = OnlineIRL(w, [demo], memory=mem, rng=np.random.default_rng(0))
    res = run_online(irl, src, w)
    assert irl.memory is mem and res.converged and mem.counts.sum() == res.watched_moves
