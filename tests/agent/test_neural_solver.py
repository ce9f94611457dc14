"""The neural inner solver (PyTorch, the ``deep`` extra; skipped without it)."""

from __future__ import annotations

import importlib.util

import numpy as np
import pytest

from agent.gridworld import FINAL, GridWorld
from agent.planning import PlanningProblem
from agent.value_iteration import solve_q

# Found, not imported: PyTorch loads in the worker that runs the test (agent.neural_solver
# imports it), not in every worker collecting the tests (~1.5 CPU-s each).
pytestmark = pytest.mark.skipif(
    importlib.util.find_spec("torch") is None, reason="PyTorch not installed (the deep extra)"
)


def test_mlp_solver_approximates_value_iteration_on_the_report_world():
    """V within 15 % of max |V| of value iteration, and the rollout reaches the goal."""
    from agent.neural_solver import MLPQSolver

    world = GridWorld()
    r = np.full((world.n_states, world.n_actions), -0.01)
    r[:, FINAL] = -1.0
    r[world.goal_state, FINAL] = 10.0
    p = PlanningProblem(world=world, base_reward=r, gamma=0.9)
    _, v, _ = solve_q(r, world.next_state, 0.9, 1e-10, 100000)
    res = MLPQSolver(sweeps=150).solve(p, np.random.default_rng(0))
    assert np.abs(res.q.max(axis=1) - v).max() <= 0.15 * np.abs(v).max()
    assert world.rollout(res.policy, 100)[-1] == (world.goal_state, FINAL)
