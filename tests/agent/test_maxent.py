"""Maximum-causal-entropy IRL: its pieces, and recovery of a known reward's policy."""

from __future__ import annotations

import numpy as np

from agent.basis_features import make_features
from agent.demonstrations import demonstration_from_cells, loop_erased
from agent.errp_models import TrajectoryErrPModel
from agent.gridworld import FINAL, GridWorld
from agent.irl import drive
from agent.maxent import MaxEntIRL, soft_q, terminating_policy, visitation
from agent.value_iteration import solve_q
from agent.worlds import load_world


def _toy() -> GridWorld:
    return GridWorld(width=4, height=3, x_min=0, y_min=0, start=(0, 0), goal=(3, 2))


def test_visitation_matches_monte_carlo_free_sum():
    """D from the linear solve equals the forward sum Σ_t γ^t P(s_t, a_t)."""
    w = _toy()
    probs = np.random.default_rng(0).dirichlet(np.ones(5), size=w.n_states)
    d = visitation(probs, w.next_state, w.start_state, 0.9)
    p = np.zeros(w.n_states)
    p[w.start_state] = 1.0
    total = np.zeros_like(probs)
    for t in range(400):
        sa = p[:, None] * probs
        total += 0.9**t * sa
        p = np.zeros(w.n_states)
        for a in range(4):
            np.add.at(p, w.next_state[:, a], sa[:, a])
    assert np.allclose(d, total, atol=1e-10)


def test_soft_q_tends_to_hard_q_at_low_temperature():
    w = _toy()
    r = np.random.default_rng(1).normal(size=(w.n_states, w.n_actions)) * 50
    q_soft, _, _ = soft_q(r, w.next_state, 0.9, 1e-9)
    q_hard, _, _ = solve_q(r, w.next_state, 0.9, 1e-12, 100000)
    assert np.array_equal(q_soft.argmax(axis=1), q_hard.argmax(axis=1))


def _known_reward_demo():
    """A toy world and the optimal path of a known reward (a step cost with random
    preferences of cells, ``final`` worth it only at the goal)."""
    w = _toy()
    fmap = make_features("tabular", w, use_errp=False)
    true_w = 0.5 * np.random.default_rng(3).normal(size=fmap.n_base)
    r = fmap.base_reward(true_w) - 1.0
    r[:, FINAL] = -10.0
    r[w.goal_state, FINAL] = 20.0
    q, _, _ = solve_q(r, w.next_state, 0.9, 1e-12, 100000)
    path = w.rollout(q.argmax(axis=1), 50)
    assert path[-1] == (w.goal_state, FINAL)
    return w, fmap, demonstration_from_cells([w.coords(s) for s, _ in path], w, id=1)


def test_deep_maxent_recovers_a_known_rewards_optimal_policy():
    w, fmap, demo = _known_reward_demo()
    loop = MaxEntIRL(w, [demo], fmap=fmap, rng=np.random.default_rng(0), reward="mlp",
                     lr=0.1, max_iterations=300, max_rollout_moves=len(demo.pairs) + 5)
    rec = drive(loop, None)
    assert rec.converged and rec.reproduces_demo
    assert loop.stop_reason == "converged"


def test_a_maxent_loop_says_why_it_stopped():
    """As the online learner names its stops: the watched budget spent, the iterations."""
    spec = load_world("report")
    demo = spec.demonstration(3)
    src = TrajectoryErrPModel(spec.world, [demo], accuracy=0.8, rng=np.random.default_rng(5))
    kw = {"fmap": spec.feature_map(True), "reward": "linear", "max_rollout_moves": 40}
    budget = MaxEntIRL(spec.world, [demo], rng=np.random.default_rng(2), watched_budget=30, **kw)
    assert budget.stop_reason is None
    rec = drive(budget, src)
    assert not rec.converged and rec.watched_moves == 30 and budget.stop_reason == "budget"
    capped = MaxEntIRL(spec.world, [demo], rng=np.random.default_rng(2), max_iterations=3, **kw)
    drive(capped, src)
    assert capped.iteration == 3 and capped.stop_reason == "iterations"


def test_linear_maxent_matches_the_feature_expectations():
    """The linear reward cannot say "final only at the goal" with state + action features
    (the report's features share the limit), so its policy may stop one cell early; what
    MaxEnt guarantees is μ_π → μ_E."""
    w, fmap, demo = _known_reward_demo()
    loop = MaxEntIRL(w, [demo], fmap=fmap, rng=np.random.default_rng(0), reward="linear",
                     lr=0.5, max_iterations=300, max_rollout_moves=len(demo.pairs) + 5)
    rec = drive(loop, None)
    assert rec.t_history[-1] < 0.05 * np.linalg.norm(loop.mu_expert) < rec.t_history[0]


def test_deep_maxent_reproduces_trajectory_3_without_errp_and_with_a_noisy_decoder():
    spec = load_world("report")
    demo = spec.demonstration(3)
    for use_errp in (False, True):
        src = (TrajectoryErrPModel(spec.world, [demo], accuracy=0.8,
                                   rng=np.random.default_rng(5)) if use_errp else None)
        loop = MaxEntIRL(spec.world, [demo], fmap=spec.feature_map(use_errp),
                         rng=np.random.default_rng(2), reward="mlp", max_iterations=150,
                         max_rollout_moves=len(demo.pairs) + 5)
        rec = drive(loop, src)
        assert rec.converged and rec.reproduces_demo
        assert rec.watched_moves == sum(r.watched for r in loop.results)


def _first_visit_policy(demo, world):
    """The stationary policy that takes, in each demonstrated cell, its first demonstrated
    action (on 3x: up at the crossing (0, 3), into the loop)."""
    policy = np.full(world.n_states, FINAL)
    for s, a in reversed(demo.pairs):
        policy[s] = a
    return policy


def test_a_loop_through_a_crossing_is_cut_to_the_loop_erased_path():
    spec = load_world("report")
    w, demo = spec.world, spec.demonstration("3x")
    policy = _first_visit_policy(demo, w)
    assert len(w.rollout(policy, 100)) == 100  # circles the loop
    demonstrated = np.zeros((w.n_states, w.n_actions), dtype=bool)
    for s, a in demo.pairs:
        demonstrated[s, a] = True
    q = np.zeros((w.n_states, w.n_actions))
    q[np.arange(w.n_states), policy] = 1.0  # the looping action is the greedy one
    fixed = terminating_policy(policy, q, w, 100, demonstrated)
    assert w.rollout(fixed, 100) == list(loop_erased(demo, w).pairs)


def test_a_loop_elsewhere_is_left_to_the_reward():
    """Only a crossing of the demonstration is cut; a loop the reward makes is kept."""
    spec = load_world("report")
    w, demo = spec.world, spec.demonstration(1)
    policy = _first_visit_policy(demo, w)
    goal = demo.pairs[-1][0]
    policy[goal] = 3  # down at the goal, up again from (0, 8): a loop through demonstrated cells
    assert len(w.rollout(policy, 100)) == 100
    demonstrated = np.zeros((w.n_states, w.n_actions), dtype=bool)
    for s, a in demo.pairs:
        demonstrated[s, a] = True
    q = np.zeros((w.n_states, w.n_actions))
    fixed = terminating_policy(policy, q, w, 100, demonstrated)
    assert np.array_equal(fixed, policy)
