"""Tabular Q-learning with ε-greedy exploration (model-free inner solver, as in the report).

Every environment step is executed through ``problem.query`` (which decodes the move's ErrP)
and counted. Episodes start at the start state and end after ``final`` or
``max_episode_steps``; learning stops once the greedy rollout from the start has stayed the
same for ``patience`` episodes, or after ``max_episodes``.

The step loop is plain Python on lists (numpy scalar indexing is slower at this size) with
random numbers drawn from the Generator in blocks.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from agent.errors import AgentInputError
from agent.gridworld import FINAL
from agent.planning import PlanningProblem, SolverResult, greedy


def epsilon_greedy(row: list[float], u_explore: float, u_pick: float, epsilon: float) -> int:
    """One ε-greedy choice from a row of Q-values, given two uniform draws in [0, 1).

    Explores (a uniformly random action) when ``u_explore < epsilon``; otherwise takes the
    greedy action, ties broken uniformly with ``u_pick``. The draws are passed in so the
    callers can take them from the Generator in blocks (per-step draws dominate the loop).
    """
    n = len(row)
    if u_explore < epsilon:
        return int(u_pick * n)
    m = max(row)
    best = [b for b in range(n) if row[b] == m]
    return best[0] if len(best) == 1 else best[int(u_pick * len(best))]


@dataclass
class QLearningSolver:
    """ε-greedy tabular Q-learning.

    Parameters
    ----------
    alpha : float
        Learning rate.
    epsilon : float
        Exploration probability.
    max_episodes : int
    patience : int
        Stop after this many consecutive episodes with an unchanged greedy rollout.
    max_episode_steps : int
        Episode length cap (also the greedy rollout cap).
    """

    alpha: float = 0.5
    epsilon: float = 0.1
    max_episodes: int = 2000
    patience: int = 20
    max_episode_steps: int = 100
    #: Learns by executing moves through ``problem.query`` (:attr:`.planning.Solver.model_free`).
    model_free: ClassVar[bool] = True

    def solve(self, problem: PlanningProblem, rng: np.random.Generator) -> SolverResult:
        """Learn Q from scratch by interacting through ``problem.query``."""
        use_errp = problem.errp is not None and problem.errp_weight != 0.0
        if use_errp and problem.query is None:
            raise AgentInputError("Q-learning needs an environment to execute moves in")
        world = problem.world
        n_actions = world.n_actions
        nxt = world.next_state.tolist()
        base = np.asarray(problem.base_reward, dtype=float).tolist()
        we = float(problem.errp_weight) if use_errp else 0.0
        query = problem.query
        gamma, alpha, eps = float(problem.gamma), float(self.alpha), float(self.epsilon)
        q = [[0.0] * n_actions for _ in range(world.n_states)]
        start = world.start_state
        block = 8192
        u = rng.random(block).tolist()
        k = 0
        steps = 0
        prev: list[int] | None = None
        stable = 0
        for _ in range(self.max_episodes):
            s = start
            for _ in range(self.max_episode_steps):
                if k + 2 >= block:
                    u = rng.random(block).tolist()
                    k = 0
                row = q[s]
                a = epsilon_greedy(row, u[k], u[k + 1], eps)
                k += 2
                r = base[s][a]
                if use_errp:
                    r += we * query(s, a)
                steps += 1
                if a == FINAL:
                    row[a] += alpha * (r - row[a])
                    break
                s2 = nxt[s][a]
                row[a] += alpha * (r + gamma * max(q[s2]) - row[a])
                s = s2
            path = _greedy_path(q, nxt, start, self.max_episode_steps)
            stable = stable + 1 if path == prev else 0
            prev = path
            if stable >= self.patience:
                break
        qa = np.array(q)
        return SolverResult(policy=greedy(qa, rng), q=qa, env_steps=steps)


def _greedy_path(q: list[list[float]], nxt: list[list[int]], start: int, cap: int) -> list[int]:
    """Actions of the greedy rollout from ``start`` (first maximum), up to ``cap`` moves."""
    path = []
    s = start
    for _ in range(cap):
        row = q[s]
        a = row.index(max(row))
        path.append(a)
        if a == FINAL:
            break
        s = nxt[s][a]
    return path
