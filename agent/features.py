"""The seed report's state-action feature map φ(s, a, errp).

A binary 26-vector: one-hot x of the state the action is taken in (10), one-hot y (10),
one-hot action (5, order left, right, up, down, final), and the ErrP bit. Without ErrP
(the report's baseline) it is the first 25 entries. The ErrP entry also accepts a fractional
value in [0, 1] (a decoded probability, or a noise-robust estimate of it).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from agent.errors import AgentInputError
from agent.gridworld import ACTIONS, GridWorld


@dataclass
class FeatureMap:
    """Feature map of a grid world.

    Parameters
    ----------
    world : GridWorld
    use_errp : bool
        Whether the last feature (``ErrP``) exists (26-vector) or not (25-vector).

    Attributes
    ----------
    names : tuple of str
        Human-readable names, e.g. ``x=0``, ``y=9``, ``action_up``, ``ErrP``.
    base : ndarray of shape (n_states, n_actions, n_base)
        The ErrP-free part of φ for every (state, action).
    """

    world: GridWorld
    use_errp: bool = True
    names: tuple[str, ...] = field(init=False)
    base: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        w = self.world
        names = [f"x={x}" for x in range(w.x_min, w.x_max + 1)]
        names += [f"y={y}" for y in range(w.y_min, w.y_max + 1)]
        names += [f"action_{a}" for a in ACTIONS]
        if self.use_errp:
            names.append("ErrP")
        self.names = tuple(names)
        xy = w.all_coords()
        base = np.zeros((w.n_states, w.n_actions, self.n_base))
        s = np.arange(w.n_states)
        base[s, :, xy[:, 0] - w.x_min] = 1.0
        base[s, :, w.width + xy[:, 1] - w.y_min] = 1.0
        for a in range(w.n_actions):
            base[:, a, w.width + w.height + a] = 1.0
        base.setflags(write=False)
        self.base = base

    @property
    def n_base(self) -> int:
        """Number of ErrP-free features (25 on the default grid)."""
        return self.world.width + self.world.height + self.world.n_actions

    @property
    def n_features(self) -> int:
        """Length of φ: 26 with ErrP, 25 without."""
        return self.n_base + int(self.use_errp)

    @property
    def errp_index(self) -> int | None:
        """Index of the ErrP feature, or ``None`` without it."""
        return self.n_base if self.use_errp else None

    def __call__(self, state: int, action: int, errp: float = 0.0) -> np.ndarray:
        """φ(state, action, errp) as a float vector of length :attr:`n_features`."""
        if not 0.0 <= errp <= 1.0:
            raise AgentInputError(f"ErrP feature value {errp} is not in [0, 1]")
        phi = np.empty(self.n_features)
        phi[: self.n_base] = self.base[state, action]
        if self.use_errp:
            phi[-1] = errp
        return phi

    def base_reward(self, w_base: np.ndarray) -> np.ndarray:
        """ErrP-free reward w · φ(s, a) per pair, shape (n_states, n_actions)."""
        return self.base @ w_base

    def reward_table(self, weights: np.ndarray, errp_table: np.ndarray | None) -> np.ndarray:
        """R(s, a) = w · φ(s, a, errp(s, a)) for every pair, shape (n_states, n_actions).

        ``errp_table`` gives the ErrP feature value per pair; ignored without ErrP.
        """
        weights = np.asarray(weights, dtype=float)
        if weights.shape != (self.n_features,):
            raise ValueError(f"weights must have shape ({self.n_features},)")
        r = self.base @ weights[: self.n_base]
        if self.use_errp and errp_table is not None:
            r = r + weights[-1] * errp_table
        return r

    def expectations(
        self, moves: list[tuple[int, int]], errp_values: np.ndarray | None, gamma: float
    ) -> np.ndarray:
        """Discounted feature sum Σ_t γ^t φ(s_t, a_t, errp_t) of one trajectory.

        Parameters
        ----------
        moves : list of (state, action)
        errp_values : ndarray of shape (len(moves),), optional
            ErrP feature value of each move (ignored without ErrP; zeros when ``None``).
        gamma : float
        """
        mu = np.zeros(self.n_features)
        if not moves:
            return mu
        sa = np.asarray(moves, dtype=np.intp)
        disc = gamma ** np.arange(len(moves))
        mu[: self.n_base] = disc @ self.base[sa[:, 0], sa[:, 1]]
        if self.use_errp and errp_values is not None:
            mu[-1] = disc @ np.asarray(errp_values, dtype=float)
        return mu
