"""Soft and hard policy iteration agree with value iteration, and the visitation with its sum."""

from __future__ import annotations

import numpy as np

from agent.gridworld import GridWorld
from agent.maxent import soft_q, visitation
from agent.policy_iteration import (
    evaluate_deterministic,
    hard_policy_iteration,
    soft_policy_iteration,
)
from agent.value_iteration import solve_q
from agent.worlds import load_world


def _world() -> GridWorld:
    return GridWorld(width=6, height=5, x_min=0, y_min=0, start=(0, 0), goal=(5, 4),
                     obstacles={(2, 1), (2, 2), (3, 3)})


def _reward(world: GridWorld, seed: int, scale: float = 1.0) -> np.ndarray:
    return scale * np.random.default_rng(seed).normal(size=(world.n_states, world.n_actions))


def test_soft_policy_iteration_solves_the_soft_bellman_equation():
    w = _world()
    r = _reward(w, 0)
    sol = soft_policy_iteration(r, w.next_state, 0.95, tol=1e-10)
    q_vi, v_vi, _ = soft_q(r, w.next_state, 0.95, 1e-13, 100000)
    assert np.abs(sol.v - v_vi).max() < 1e-8
    assert np.abs(sol.q - q_vi).max() < 1e-8
    assert np.allclose(sol.probs.sum(axis=1), 1.0)


def test_soft_policy_iteration_from_any_start_policy_reaches_the_same_fixed_point():
    w = _world()
    r = _reward(w, 1, scale=5.0)
    cold = soft_policy_iteration(r, w.next_state, 0.9, tol=1e-10)
    start = np.random.default_rng(2).dirichlet(np.ones(w.n_actions), size=w.n_states)
    warm = soft_policy_iteration(r, w.next_state, 0.9, tol=1e-10, probs0=start)
    assert np.abs(cold.v - warm.v).max() < 1e-8


def test_the_solutions_visitation_is_the_linear_solves():
    w = _world()
    # The visitation is the last evaluated policy's; ``probs`` is its soft-greedy
    # improvement, within KL ≤ tol of it (probabilities within √(2 tol) ≈ 1.4e-6).
    sol = soft_policy_iteration(_reward(w, 3), w.next_state, 0.9, tol=1e-12)
    d = sol.visitation(w.start_state)
    assert np.abs(d - visitation(sol.probs, w.next_state, w.start_state, 0.9)).max() < 1e-7
    plain = soft_policy_iteration(_reward(w, 3), w.next_state, 0.9, tol=1e-12, sweeps=0)
    d = plain.visitation(w.start_state)
    assert np.abs(d - visitation(plain.probs, w.next_state, w.start_state, 0.9)).max() < 1e-9


def test_sweeps_between_evaluations_reach_plain_policy_iterations_solution():
    # Modified policy iteration (the default) against plain policy iteration on a world
    # whose long corridor makes plain policy iteration take many steps: same values
    # within 1e-8, same policy within 1e-8, same visitation within 1e-7 (tol 1e-8).
    w = load_world("maze50").world
    r = _reward(w, 6)
    plain = soft_policy_iteration(r, w.next_state, 0.99, tol=1e-8, sweeps=0)
    fast = soft_policy_iteration(r, w.next_state, 0.99, tol=1e-8)
    assert fast.sweeps > 0 and plain.sweeps == 0
    assert fast.steps < plain.steps
    assert np.abs(fast.v - plain.v).max() < 1e-8
    assert np.abs(fast.probs - plain.probs).max() < 1e-8
    d_fast, d_plain = fast.visitation(w.start_state), plain.visitation(w.start_state)
    assert np.abs(d_fast - d_plain).sum() < 1e-7


def test_deterministic_evaluation_is_the_discounted_sum_along_the_policy():
    w = _world()
    r = _reward(w, 4)
    policy = np.random.default_rng(5).integers(0, w.n_actions, size=w.n_states)
    v = evaluate_deterministic(r, w.next_state, 0.9, policy)
    for s0 in range(w.n_states):
        total, s, g = 0.0, s0, 1.0
        for _ in range(600):  # 0.9^600 is below 1e-27
            a = int(policy[s])
            total += g * r[s, a]
            if a == 4:  # final ends the episode
                break
            s, g = int(w.next_state[s, a]), g * 0.9
        assert abs(v[s0] - total) < 1e-9


def test_hard_policy_iteration_matches_value_iteration():
    world = load_world("report").world
    for seed in range(3):
        r = _reward(world, 10 + seed)
        q_pi, v_pi, steps = hard_policy_iteration(r, world.next_state, 0.9)
        q_vi, v_vi, _ = solve_q(r, world.next_state, 0.9, 1e-14, 100000)
        assert steps > 1
        assert np.abs(v_pi - v_vi).max() < 1e-9
        assert np.array_equal(q_pi.argmax(axis=1), q_vi.argmax(axis=1))
