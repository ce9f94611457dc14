"""Value iteration on the known, deterministic transition table (model-based inner solver)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import ClassVar

import numpy as np

from agent.gridworld import FINAL
from agent.planning import PlanningProblem, SolverResult, greedy


@dataclass
class ValueIterationSolver:
    """Q-value iteration: Q(s, a) = R(s, a) + γ · max_a' Q(s', a'), and ``final`` terminal.

    Parameters
    ----------
    tol : float
        Stop when the largest state-value change of a sweep is below ``tol`` times the
        largest |R|.
    max_sweeps : int
        Upper bound on Bellman sweeps.
    warm_start : bool
        Start from the previous solve's values (rescaled to the new reward's size). Inside
        IRL the weights change little between late iterations, so this saves most sweeps;
        the fixed point, and so the policy, does not depend on the starting values.
    """

    tol: float = 1e-6
    max_sweeps: int = 2000
    warm_start: bool = True
    #: Plans on the known model, never executes a move (:attr:`agent.planning.Solver.model_free`).
    model_free: ClassVar[bool] = False
    _v: np.ndarray | None = field(default=None, init=False, repr=False)
    _scale: float = field(default=1.0, init=False, repr=False)
    sweeps: int = field(default=0, init=False, repr=False)

    def solve(self, problem: PlanningProblem, rng: np.random.Generator) -> SolverResult:
        """Solve on ``problem.reward_table()``; executes no environment step."""
        r = problem.reward_table()
        scale = max(float(np.abs(r).max()), 1e-12)
        v0 = None
        if self.warm_start and self._v is not None and self._v.shape[0] == r.shape[0]:
            v0 = self._v * (scale / self._scale)
        q, v, n = solve_q(
            r, problem.world.next_state, problem.gamma, self.tol, self.max_sweeps, v0=v0
        )
        self._v, self._scale = v, scale
        self.sweeps += n
        return SolverResult(policy=greedy(q, rng), q=q, env_steps=0)


#: Sweeps between two convergence tests.
CHECK_EVERY = 4


def solve_q(
    reward: np.ndarray,
    next_state: np.ndarray,
    gamma: float,
    tol: float,
    max_sweeps: int,
    v0: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray, int]:
    """Optimal Q of a deterministic MDP whose action ``final`` ends the episode.

    Returns
    -------
    q : ndarray of shape (n_states, n_actions)
    v : ndarray of shape (n_states,)
        max_a q.
    sweeps : int
    """
    # Continuation is masked out for ``final``; every other action continues in next_state.
    cont = np.full(reward.shape, gamma)
    cont[:, FINAL] = 0.0
    scale = max(float(np.abs(reward).max()), 1e-12)
    v = reward.max(axis=1) if v0 is None else v0
    q = reward
    n = 0
    # The convergence test costs as much as a sweep, so it runs every CHECK_EVERY sweeps.
    while n < max_sweeps:
        for _ in range(CHECK_EVERY - 1):
            v = (reward + cont * v[next_state]).max(axis=1)
        q = reward + cont * v[next_state]
        v_new = q.max(axis=1)
        n += CHECK_EVERY
        delta = float(np.abs(v_new - v).max())
        v = v_new
        if delta <= tol * scale:
            break
    return q, v, n
