"""Value iteration and Q-learning on a small task, and the pluggable ErrP features."""

from __future__ import annotations

import numpy as np
import pytest

from agent.errors import AgentInputError
from agent.errp_feature import ErrPMemory, MajorityErrPFeature, NaiveErrPFeature
from agent.gridworld import FINAL, RIGHT, UP, GridWorld
from agent.planning import PlanningProblem
from agent.qlearning import QLearningSolver
from agent.value_iteration import ValueIterationSolver


def small_task():
    """3 x 3 grid, start (0, 0), goal (2, 2): +1 for final at the goal, -0.1 per move."""
    w = GridWorld(width=3, height=3, x_min=0, y_min=0, start=(0, 0), goal=(2, 2))
    r = np.full((w.n_states, w.n_actions), -0.1)
    r[:, FINAL] = -1.0
    r[w.goal_state, FINAL] = 1.0
    return w, r


def path_length_to_goal(w, policy):
    moves = w.rollout(policy, 20)
    return len(moves), moves[-1]


def test_value_iteration_optimal_on_small_task(rng):
    w, r = small_task()
    res = ValueIterationSolver().solve(PlanningProblem(w, r, gamma=0.9), rng)
    n, last = path_length_to_goal(w, res.policy)
    assert (n, last) == (5, (w.goal_state, FINAL))  # 4 moves + final
    assert res.env_steps == 0
    # Bellman optimality holds at the fixed point.
    v = res.q.max(axis=1)
    cont = np.full(r.shape, 0.9)
    cont[:, FINAL] = 0
    assert np.allclose(res.q, r + cont * v[w.next_state], atol=1e-5)


def test_qlearning_matches_value_iteration_and_counts_steps(rng):
    w, r = small_task()
    calls = []
    feature = NaiveErrPFeature(w.n_states, w.n_actions)

    def query(s, a):
        calls.append((s, a))
        return feature.observe(s, a, 0.0)

    problem = PlanningProblem(w, r, gamma=0.9, errp_weight=-1.0, errp=feature, query=query)
    res = QLearningSolver(max_episodes=3000, patience=50).solve(problem, rng)
    assert path_length_to_goal(w, res.policy) == (5, (w.goal_state, FINAL))
    assert res.env_steps == len(calls) > 0


def test_errp_penalty_steers_the_plan(rng):
    w, r = small_task()
    feature = NaiveErrPFeature(w.n_states, w.n_actions)
    # Mark "up" from (0, 0) and (1, 0) as errors: the plan must go right first.
    for x in range(2):
        feature.observe(w.state_index(x, 0), UP, 1.0)
    res = ValueIterationSolver().solve(
        PlanningProblem(w, r, gamma=0.9, errp_weight=-5.0, errp=feature), rng
    )
    assert res.policy[w.start_state] == RIGHT
    with pytest.raises(AgentInputError, match="environment"):
        QLearningSolver().solve(
            PlanningProblem(w, r, gamma=0.9, errp_weight=-1.0, errp=feature), rng
        )


def test_feature_strategies():
    naive = NaiveErrPFeature(2, 5)
    assert naive.observe(0, 1, 1.0) == 1.0 and naive.observe(0, 1, None) == 1.0
    assert naive.observe(0, 1, 0.0) == 0.0 and naive.table()[1, 1] == 0.0
    mem = ErrPMemory(2, 5, prior=0.5)
    assert mem.observe(0, 0, None) == 0.5 and mem.counts[0, 0] == 0
    mem.update(0, 0, 1.0)
    mem.update(0, 0, 0.0)
    mem.update(0, 0, 0.8)
    assert mem.counts[0, 0] == 3 and np.isclose(mem.estimate()[0, 0], 0.6)
    assert mem.estimate()[1, 4] == 0.5
    vote = MajorityErrPFeature(2, 5, prior=0.5)
    for p in (1.0, 0.2, 0.1):
        vote.update(1, 2, p)
    assert vote.value(1, 2) == 0.0 and vote.estimate()[1, 2] == 0.0
    assert vote.value(0, 0) == 0.5
    with pytest.raises(AgentInputError):
        mem.update(0, 0, float("nan"))
