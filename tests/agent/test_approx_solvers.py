"""Approximate solvers agree with tabular value iteration on small worlds.

Tolerances: with the tabular basis both linear solvers are exact up to 1e-4 of max |V|;
with the RBF basis on the report's 10 × 10 world V stays within 75 % of max |V| (fitted-q,
a smoothing averager) and 25 % (LSPI), and the greedy rollout still reaches the goal.
"""

from __future__ import annotations

import numpy as np
import pytest

from agent.approx_solvers import LinearFittedQSolver, LSPISolver
from agent.basis_features import tabular_basis
from agent.gridworld import FINAL, GridWorld
from agent.planning import PlanningProblem
from agent.value_iteration import solve_q


def _problem(world: GridWorld, gamma: float = 0.9) -> PlanningProblem:
    r = np.full((world.n_states, world.n_actions), -0.01)
    r[:, FINAL] = -1.0
    r[world.goal_state, FINAL] = 10.0
    return PlanningProblem(world=world, base_reward=r, gamma=gamma)


def _maze() -> GridWorld:
    walls = frozenset({(1, y) for y in range(0, 5)} | {(3, y) for y in range(1, 6)})
    return GridWorld(width=5, height=6, x_min=0, y_min=0, start=(0, 0), goal=(4, 0),
                     obstacles=walls)


@pytest.mark.parametrize("solver_cls", [LinearFittedQSolver, LSPISolver])
@pytest.mark.parametrize("make_world", [GridWorld, _maze])
def test_tabular_basis_is_exact(solver_cls, make_world):
    world = make_world()
    p = _problem(world)
    _, v, _ = solve_q(p.reward_table(), world.next_state, p.gamma, 1e-10, 100000)
    res = solver_cls(basis=tabular_basis(world)[0]).solve(p, np.random.default_rng(0))
    free = [s for s in range(world.n_states) if world.coords(s) not in world.obstacles]
    assert np.abs(res.q.max(axis=1) - v)[free].max() <= 1e-4 * np.abs(v).max()
    assert world.rollout(res.policy, 100)[-1] == (world.goal_state, FINAL)


@pytest.mark.parametrize(("solver_cls", "tol"), [(LinearFittedQSolver, 0.75), (LSPISolver, 0.25)])
def test_rbf_basis_approximates_value_iteration(solver_cls, tol):
    world = GridWorld()
    p = _problem(world)
    _, v, _ = solve_q(p.reward_table(), world.next_state, p.gamma, 1e-10, 100000)
    res = solver_cls().solve(p, np.random.default_rng(0))
    err = np.abs(res.q.max(axis=1) - v).max() / np.abs(v).max()
    assert err <= tol
    assert world.rollout(res.policy, 100)[-1] == (world.goal_state, FINAL)


def test_warm_start_reaches_the_same_policy():
    world = GridWorld()
    solver = LinearFittedQSolver()
    first = solver.solve(_problem(world), np.random.default_rng(0))
    again = solver.solve(_problem(world), np.random.default_rng(0))
    assert np.array_equal(first.policy, again.policy)
