"""The active online learner: watched moves only, evidence memory, re-tests, stop rules."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from agent.decoder_belief import DecoderBelief
from agent.demonstrations import corrupt_demonstration, load_trajectory
from agent.errors import AgentInputError
from agent.errp_feature import MajorityErrPFeature
from agent.errp_models import TrajectoryErrPModel
from agent.errp_source import Move
from agent.evidence import EvidenceMemory
from agent.gridworld import FINAL, GridWorld
from agent.online import DEMO_SHARE, IterationResult, OnlineIRL, rollout_cap, run_online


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


def setup(traj=1, accuracy=1.0, seed=0, belief=None, demo=None, **kw):
    w = GridWorld()
    intended = load_trajectory(traj, w)
    src = TrajectoryErrPModel(
        w, [intended], accuracy=accuracy, rng=np.random.default_rng(seed + 50)
    )
    belief = belief or DecoderBelief.symmetric(accuracy)
    irl = OnlineIRL(w, [demo or intended], belief=belief, rng=np.random.default_rng(seed), **kw)
    return w, intended, src, irl


def test_step_wise_api_and_placement():
    w, demo, src, irl = setup(accuracy=0.8)
    moves = irl.plan_rollout()
    assert moves == irl.plan_rollout()
    # The first watched rollout measures the demonstration's own ErrPs.
    assert moves == list(demo.pairs) and irl.start_state == w.start_state
    for s, a in moves:
        irl.observe(s, a, src.p_error(Move(irl.next_move_id(), s, a, int(w.next_state[s, a]))))
    res = irl.end_iteration()
    assert isinstance(res, IterationResult) and res.iteration == 1 == irl.iteration
    assert res.kind == "expert" and res.watched == len(moves) and res.start_state == w.start_state
    assert irl.weights.shape == (26,) and irl.feature_names[-1] == "ErrP"
    assert irl.memory.counts.sum() == len(moves)
    # Later watched pieces may start anywhere on the planned path (a placement, not a move).
    nxt = irl.plan_rollout()
    assert nxt and nxt[0][0] == irl.start_state
    assert all(int(w.next_state[s, a]) == s2 for (s, a), (s2, _) in itertools.pairwise(nxt))


@pytest.mark.parametrize(
    ("traj", "accuracy", "max_mean"),
    [
        (1, 0.8, 120),
        (2, 0.8, 200),
        (1, 0.7, 260),
        pytest.param(3, 0.7, 800, marks=pytest.mark.slow),  # the longest cell, ~3 s of CPU
    ],
)
def test_converges_and_reproduces_with_realistic_decoders(traj, accuracy, max_mean):
    moves = []
    for seed in range(6):
        w, demo, src, irl = setup(traj, accuracy, seed=seed)
        counting = CountingSource(src)
        res = run_online(irl, counting, w)
        assert res.converged and res.stop_reason == "converged"
        assert res.reproduces_demo and res.final_path == list(demo.pairs)
        # Every pair of the final path is confidently correct (the stop rule's level).
        post = irl.memory.posterior()
        assert all(post[s, a] < irl.memory.accept for s, a in res.final_path)
        # Every decoding is of a watched move: nothing is simulated for the planner.
        assert counting.calls == res.watched_moves == irl.memory.counts.sum()
        moves.append(res.watched_moves)
    assert np.mean(moves) < max_mean


def test_misjudged_decoder_is_noticed_and_still_converges():
    # Told 0.8, really 0.7: the session's estimate moves toward the truth.
    for seed in range(3):
        w, _demo, src, irl = setup(3, 0.7, seed=seed, belief=DecoderBelief.symmetric(0.8))
        res = run_online(irl, src, w)
        assert res.converged and res.reproduces_demo
        assert (res.belief.sensitivity + res.belief.specificity) / 2 < 0.77
        assert res.belief.specificity < 0.75
        # Reported per iteration: the first re-estimate already leaves the told rates.
        first = res.iteration_results[0]
        assert first.sensitivity is not None and first.specificity < 0.8
        report = irl.belief_report()
        assert report["told"]["sensitivity"] == 0.8
        est = report["estimates"]
        assert len(est) == res.iterations and est[-1]["watched"] == res.watched_moves
        assert est[-1]["specificity"] == pytest.approx(res.belief.specificity, abs=1e-4)


def test_an_underrated_decoder_is_believed_better_in_the_session():
    # Told 0.62, really 0.85: the estimate rises, and the run needs fewer watched moves.
    watched = {}
    for told in (0.62, None):
        w, _demo, src, irl = setup(
            3, 0.85, seed=4, belief=DecoderBelief.symmetric(told) if told else None
        )
        res = run_online(irl, src, w)
        assert res.converged and res.reproduces_demo
        watched[told] = res.watched_moves
        if told:
            assert res.belief.specificity > 0.75 and res.belief.sensitivity > 0.7
    fixed = OnlineIRL(
        w,
        [load_trajectory(3, w)],
        memory=EvidenceMemory(
            w.n_states, w.n_actions, DecoderBelief.symmetric(0.62), estimate_accuracy=False
        ),
        rng=np.random.default_rng(4),
    )
    src = TrajectoryErrPModel(
        w, [load_trajectory(3, w)], accuracy=0.85, rng=np.random.default_rng(54)
    )
    assert run_online(fixed, src, w).watched_moves > watched[0.62]


def test_a_decoder_at_chance_never_converges_and_is_refused_by_its_estimate():
    class Coin:
        def __init__(self, seed):
            self.rng = np.random.default_rng(seed)

        def p_error(self, move):
            return float(self.rng.random() < 0.5)

    # Told 0.8: the told rates dominate the first decodings, so a short demonstration (10
    # pairs) is now and then accepted before the estimate has fallen — the demonstration is
    # what the person intends, but the coin confirmed nothing. Measured on seeds 1–12: 4
    # runs with the pooled label prior, 2 with every pair from 0.5; none on trajectory 3.
    reasons = []
    for seed in range(1, 7):
        w, _demo, _src, irl = setup(1, 0.8, seed=seed)
        res = run_online(irl, Coin(seed), w)
        reasons.append(res.stop_reason)
        if res.stop_reason == "chance":
            assert irl.memory.decodings >= irl.memory.chance_decodings
            assert irl.memory.youden_upper < 0.1
    assert reasons.count("converged") <= 2 and reasons.count("chance") >= 3


def test_confidently_correct_pairs_are_not_reshown():
    w, _demo, src, irl = setup(3, 0.7, seed=1)
    while not irl.done:
        for s, a in irl.plan_rollout():
            assert not irl.is_confident(s, a)
            irl.observe(s, a, src.p_error(Move(irl.next_move_id(), s, a, int(w.next_state[s, a]))))
        irl.end_iteration()
    assert irl.converged


def test_suboptimal_demonstration_ends_on_the_intended_path():
    w = GridWorld()
    intended = load_trajectory(1, w)
    for seed in range(4):
        demo = corrupt_demonstration(intended, 0.2, w, np.random.default_rng(seed))
        assert demo.pairs != intended.pairs
        _w, _i, src, irl = setup(1, 0.8, seed=seed, demo=demo)
        res = run_online(irl, src, w)
        assert res.converged and not res.reproduces_demo
        assert res.final_path == list(intended.pairs) == res.expert


def test_pooled_prior_cuts_watched_moves_and_still_learns_a_detour():
    w = GridWorld()
    watched = {True: [], False: []}
    for seed in range(3):
        for pooled in (True, False):
            _w, demo, src, irl = setup(2, 0.7, seed=seed, pooled_prior=pooled)
            res = run_online(irl, src, w)
            assert res.converged and res.final_path == list(demo.pairs)
            watched[pooled].append(res.watched_moves)
            # The share is reported per iteration (summary.json's belief estimates).
            shares = [e.get("demo_error_share") for e in irl.belief_report()["estimates"]]
            assert all(v is not None for v in shares) if pooled else not any(shares)
            assert irl.memory.pools_shares is pooled
            if pooled:
                # A clean demonstration: its pairs' share falls below the hyper-prior mean.
                assert shares[-1] < DEMO_SHARE - 0.05
    assert sum(watched[True]) < 0.7 * sum(watched[False])
    intended = load_trajectory(2, w)
    for seed in range(3):
        demo = corrupt_demonstration(intended, 0.2, w, np.random.default_rng(seed))
        _w, _i, src, irl = setup(2, 0.8, seed=seed, demo=demo)
        res = run_online(irl, src, w)
        assert res.converged and res.final_path == list(intended.pairs) == res.expert
        # Its detours are demonstrated pairs seen as errors: the share rises above the
        # hyper-prior mean, and the pooled prior trusts the demonstration less.
        assert irl.memory.shares[0] > DEMO_SHARE


def test_self_crossing_demo_aims_at_its_loop_free_part():
    w, demo, src, irl = setup("3x", 0.9, seed=0)
    res = run_online(irl, src, w)
    assert res.converged and not res.reproduces_demo
    cells = [w.coords(s) for s, _ in res.final_path]
    assert len(cells) == len(set(cells)) and set(res.final_path) <= set(demo.pairs)


def test_budget_stops_the_run():
    w, _demo, src, irl = setup(3, 0.7, seed=0, watched_budget=60)
    res = run_online(irl, src, w)
    assert res.stop_reason == "budget" and not res.converged and res.watched_moves == 60


def test_stall_is_detected_and_stated():
    # A decoder that never raises an alarm: every pair becomes "correct", the ErrP feature
    # separates nothing, and no policy reproduces trajectory 3 (see the LP test). The
    # learner must say so — re-tests first, then ``stalled`` — not burn its iteration cap.
    class Quiet:
        def p_error(self, move):
            return 0.0

    for seed in (1, 2):
        w = GridWorld()
        # Told rates kept (a decoder that never alarms would otherwise be judged by its
        # estimate, a stop of its own, tested above) and whole policy pieces shown (with
        # the cut, the pairs it leaves undecoded keep the prior's ErrP value, and that alone
        # can make the demonstration the greedy path).
        memory = EvidenceMemory(
            w.n_states, w.n_actions, DecoderBelief.symmetric(0.8), estimate_accuracy=False
        )
        w, _demo, _src, irl = setup(3, 0.8, seed=seed, memory=memory, off_expert_moves=0)
        res = run_online(irl, Quiet(), w)
        assert res.stop_reason == "stalled" and not res.converged
        assert irl.retests >= irl.max_retests and res.iterations < irl.max_iterations
        assert res.watched_moves < irl.watched_budget


def test_undecodable_and_nan_moves_are_tolerated():
    w, _demo, src, irl = setup(seed=3, accuracy=0.9)
    counting = CountingSource(src, undecodable_every=5)
    res = run_online(irl, counting, w)
    assert res.converged
    assert res.undecoded_moves == counting.calls // 5 > 0
    assert irl.memory.counts.sum() == res.watched_moves - res.undecoded_moves
    _w, _d, _s, irl2 = setup()
    s, a = irl2.plan_rollout()[0]
    irl2.observe(s, a, float("nan"))
    assert irl2.undecoded_moves == 1 and irl2.memory.counts.sum() == 0


def test_manual_driving_matches_run_online_and_is_reproducible():
    w, _demo, src, irl = setup(accuracy=0.8, seed=2)
    res = run_online(irl, src, w)
    w2, _, src2, irl2 = setup(accuracy=0.8, seed=2)
    while not irl2.done:
        for s, a in irl2.plan_rollout():
            m = Move(irl2.next_move_id(), s, a, int(w2.next_state[s, a]))
            irl2.observe(s, a, src2.p_error(m))
        irl2.end_iteration()
    assert irl2.t_history == res.t_history and irl2.watched_moves == res.watched_moves
    assert irl2.stop_reason == res.stop_reason


def test_rollout_cap_rule_and_pair_report():
    w, demo, src, irl = setup(accuracy=0.9)
    assert rollout_cap(demo) == len(demo.pairs) + 5 == irl.max_rollout_moves
    run_online(irl, src, w)
    report = irl.pair_report()
    assert sum(r["decodings"] for r in report) == irl.memory.counts.sum()
    final = [r for r in report if r["on_expert_path"]]
    assert len(final) == len(demo.pairs) and all(r["posterior"] < 0.05 for r in final)
    assert {"x", "y", "action", "alarms", "posterior"} <= set(report[0])


def test_bad_arguments():
    w = GridWorld()
    demo = load_trajectory(1, w)
    with pytest.raises(AgentInputError, match="EvidenceMemory"):
        OnlineIRL(w, [demo], memory=object(), rng=np.random.default_rng(0))
    with pytest.raises(AgentInputError, match="EvidenceMemory"):
        OnlineIRL(w, [demo], memory=MajorityErrPFeature(100, 5), rng=np.random.default_rng(0))
    with pytest.raises(AgentInputError, match="watched_budget"):
        OnlineIRL(w, [demo], watched_budget=0, rng=np.random.default_rng(0))
    mem = EvidenceMemory(w.n_states, w.n_actions, DecoderBelief.symmetric(0.9))
    irl = OnlineIRL(w, [demo], memory=mem, rng=np.random.default_rng(0))
    assert irl.memory is mem and irl.plan_rollout()[-1][1] == FINAL
