"""The inner RL problem handed to an interchangeable solver (Q-learning or value iteration)."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import ClassVar, Protocol

import numpy as np

from agent.errp_feature import ErrPFeature
from agent.gridworld import GridWorld


@dataclass
class PlanningProblem:
    """Reward R(s, a) = base_reward[s, a] + errp_weight · ErrP(s, a) on a grid world.

    Attributes
    ----------
    world : GridWorld
    base_reward : ndarray of shape (n_states, n_actions)
        The ErrP-free part of the reward (w · φ without the ErrP entry).
    gamma : float
        Discount factor.
    errp_weight : float
        Weight of the ErrP feature (0 when the feature is not used).
    errp : ErrPFeature, optional
        Planning table of ErrP feature values (model-based solvers read ``errp.table()``).
    query : callable, optional
        ``query(state, action) -> float``: execute a move in the environment, have it
        decoded, and return its ErrP feature value. Model-free solvers call it once per
        environment step; ``None`` when moves cannot be executed (then only model-based
        solvers work).
    """

    world: GridWorld
    base_reward: np.ndarray
    gamma: float
    errp_weight: float = 0.0
    errp: ErrPFeature | None = None
    query: Callable[[int, int], float] | None = None

    def reward_table(self) -> np.ndarray:
        """R(s, a) using the current ErrP planning table."""
        if self.errp is None or self.errp_weight == 0.0:
            return np.asarray(self.base_reward, dtype=float)
        return self.base_reward + self.errp_weight * self.errp.table()


@dataclass
class SolverResult:
    """Outcome of one inner solve.

    Attributes
    ----------
    policy : ndarray of shape (n_states,)
        Greedy action per state.
    q : ndarray of shape (n_states, n_actions)
    env_steps : int
        Environment steps the solver executed (0 for model-based solvers).
    """

    policy: np.ndarray
    q: np.ndarray
    env_steps: int


class Solver(Protocol):
    """An inner RL solver: reward in, greedy policy out."""

    #: Whether the solver needs ``problem.query`` (executes moves in the environment); every
    #: solver class sets it.
    model_free: ClassVar[bool]

    def solve(self, problem: PlanningProblem, rng: np.random.Generator) -> SolverResult:
        """Return a greedy policy for ``problem``."""
        ...


def greedy(q: np.ndarray, rng: np.random.Generator, tol: float = 1e-9) -> np.ndarray:
    """Greedy action per state, ties broken uniformly at random with ``rng``."""
    best = q.max(axis=1, keepdims=True)
    ties = q >= best - tol * np.maximum(1.0, np.abs(best))
    return np.argmax(ties * rng.random(q.shape), axis=1)
