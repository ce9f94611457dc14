"""Value iteration on the known, deterministic transition table (model-based inner solver)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from agent.gridworld import FINAL
from agent.planning import PlanningProblem, SolverResult, greedy


@dataclass
class ValueIterationSolver:
    """Q-value iteration: Q(s, a) = R(s, a) + γ · max_a' Q(s', a'), and ``final`` terminal.

    Parameters
    ----------
    tol : float
        Stop when the largest Q change is below ``tol`` times the largest |R|.
    max_sweeps : int
        Upper bound on Bellman sweeps.
    """

    tol: float = 1e-6
    max_sweeps: int = 2000
    model_free: bool = False

    def solve(self, problem: PlanningProblem, rng: np.random.Generator) -> SolverResult:
        """Solve on ``problem.reward_table()``; executes no environment step."""
        r = problem.reward_table()
        q = solve_q(r, problem.world.next_state, problem.gamma, self.tol, self.max_sweeps)
        return SolverResult(policy=greedy(q, rng), q=q, env_steps=0)


def solve_q(
    reward: np.ndarray, next_state: np.ndarray, gamma: float, tol: float, max_sweeps: int
) -> np.ndarray:
    """Optimal Q of a deterministic MDP whose action ``final`` ends the episode."""
    # Continuation is masked out for ``final``; every other action continues in next_state.
    cont = np.full(reward.shape, gamma)
    cont[:, FINAL] = 0.0
    scale = max(float(np.abs(reward).max()), 1e-12)
    q = reward.copy()
    for _ in range(max_sweeps):
        v = q.max(axis=1)
        q_new = reward + cont * v[next_state]
        delta = float(np.abs(q_new - q).max())
        q = q_new
        if delta <= tol * scale:
            break
    return q
