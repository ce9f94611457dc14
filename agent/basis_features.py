"""Feature maps that scale with the grid: φ(s, a, errp) = [ψ(s), one-hot(a), ErrP].

ψ is a sparse state basis (a ``scipy.sparse`` CSR matrix of shape (n_states, k)), so a
200 × 200 world never holds a dense (state, action, feature) table. Bases:

* :func:`onehot_basis` — the report's construction on any grid: one-hot x and one-hot y
  (with the action indicators and ErrP: the report's 26 features on its 10 × 10 world);
* :func:`rbf_basis` — Gaussian radial basis functions on a lattice of centres over (x, y),
  truncated at ``radius`` widths (each cell touches a few centres); the number of centres
  grows with the grid at a fixed ``spacing``;
* :func:`tabular_basis` — one indicator per cell (a linear method on it is tabular; the
  exactness check of the approximate solvers).

Every set ends with the ErrP feature when ``use_errp``. :class:`StateActionFeatures` has the
interface of :class:`agent.features.FeatureMap` that the IRL loops use.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import scipy.sparse as sp

from agent.errors import AgentInputError
from agent.gridworld import ACTIONS, GridWorld

#: Feature sets ``--features`` accepts (``reach`` worlds bring their own task-space basis).
FEATURE_KINDS = ("report", "rbf", "tabular")


def onehot_basis(world: GridWorld) -> tuple[sp.csr_matrix, tuple[str, ...]]:
    """One-hot x and one-hot y of every cell: shape (n_states, width + height)."""
    xy = world.all_coords()
    s = np.arange(world.n_states)
    rows = np.concatenate([s, s])
    cols = np.concatenate([xy[:, 0] - world.x_min, world.width + xy[:, 1] - world.y_min])
    psi = sp.csr_matrix(
        (np.ones(rows.size), (rows, cols)), shape=(world.n_states, world.width + world.height)
    )
    names = [f"x={x}" for x in range(world.x_min, world.x_max + 1)]
    names += [f"y={y}" for y in range(world.y_min, world.y_max + 1)]
    return psi, tuple(names)


def tabular_basis(world: GridWorld) -> tuple[sp.csr_matrix, tuple[str, ...]]:
    """One indicator per cell: shape (n_states, n_states)."""
    names = tuple(f"cell={x},{y}" for x, y in world.all_coords().tolist())
    return sp.identity(world.n_states, format="csr"), names


def default_spacing(world: GridWorld) -> int:
    """RBF centre spacing: about ten centres along the longer side, at least 2 cells."""
    return max(2, math.ceil(max(world.width, world.height) / 10))


def rbf_basis(
    world: GridWorld, spacing: int | None = None, radius: float = 2.0
) -> tuple[sp.csr_matrix, tuple[str, ...]]:
    """Truncated Gaussian RBFs of width ``spacing`` on a lattice of centres ``spacing`` apart.

    Parameters
    ----------
    world : GridWorld
    spacing : int, optional
        Cells between centres (and the Gaussian's σ); :func:`default_spacing` when ``None``.
    radius : float
        Truncation in units of σ (values below exp(−radius²/2) are dropped).
    """
    step = default_spacing(world) if spacing is None else int(spacing)
    if step < 1:
        raise AgentInputError(f"RBF spacing {spacing} must be at least 1 cell")
    cx = np.arange(world.x_min, world.x_max + step, step)
    cy = np.arange(world.y_min, world.y_max + step, step)
    reach = math.floor(radius * step)
    off = np.arange(-reach, reach + 1)
    ox, oy = np.meshgrid(off, off)
    inside = ox**2 + oy**2 <= (radius * step) ** 2
    ox, oy = ox[inside], oy[inside]
    vals_off = np.exp(-(ox**2 + oy**2) / (2.0 * step**2))
    rows, cols, vals, names = [], [], [], []
    # Each centre touches only the cells of its window: no distance to every cell.
    for j, (x, y) in enumerate((x, y) for y in cy for x in cx):
        px, py = x + ox, y + oy
        ok = (px >= world.x_min) & (px <= world.x_max) & (py >= world.y_min) & (py <= world.y_max)
        rows.append((py[ok] - world.y_min) * world.width + (px[ok] - world.x_min))
        cols.append(np.full(int(ok.sum()), j))
        vals.append(vals_off[ok])
        names.append(f"rbf({x:g},{y:g})")
    psi = sp.csr_matrix(
        (np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
        shape=(world.n_states, len(names)),
    )
    return psi, tuple(names)


def points_rbf_basis(
    points: np.ndarray, centres: np.ndarray, sigma: float, radius: float = 2.0
) -> tuple[sp.csr_matrix, tuple[str, ...]]:
    """Truncated Gaussian RBFs of points (shape (n, d)) around ``centres`` (shape (k, d))."""
    rows, cols, vals = [], [], []
    cut = (radius * sigma) ** 2
    for j, c in enumerate(centres):
        d2 = ((points - c) ** 2).sum(axis=1)
        near = np.flatnonzero(d2 <= cut)
        rows.append(near)
        cols.append(np.full(near.size, j))
        vals.append(np.exp(-d2[near] / (2 * sigma**2)))
    psi = sp.csr_matrix(
        (np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
        shape=(points.shape[0], centres.shape[0]),
    )
    names = tuple("rbf(" + ",".join(f"{v:g}" for v in c) + ")" for c in centres)
    return psi, names


class StateActionFeatures:
    """φ(s, a, errp) = [ψ(s), one-hot(a), errp] over a sparse state basis ψ.

    Parameters
    ----------
    world : GridWorld
    psi : scipy.sparse matrix of shape (n_states, k)
    psi_names : sequence of str
    use_errp : bool
        Whether the last feature (``ErrP``) exists.
    """

    def __init__(
        self,
        world: GridWorld,
        psi: sp.spmatrix,
        psi_names: Sequence[str],
        use_errp: bool = True,
    ) -> None:
        psi = sp.csr_matrix(psi, dtype=float)
        if psi.shape[0] != world.n_states or psi.shape[1] != len(psi_names):
            raise ValueError("psi must have shape (n_states, len(psi_names))")
        self.world = world
        self.psi = psi
        self.use_errp = bool(use_errp)
        names = [*psi_names, *(f"action_{a}" for a in ACTIONS)]
        if self.use_errp:
            names.append("ErrP")
        self.names = tuple(names)
        self._k = psi.shape[1]

    @property
    def n_state_features(self) -> int:
        """Columns of ψ."""
        return self._k

    @property
    def n_base(self) -> int:
        """Number of ErrP-free features."""
        return self._k + self.world.n_actions

    @property
    def n_features(self) -> int:
        """Length of φ."""
        return self.n_base + int(self.use_errp)

    @property
    def errp_index(self) -> int | None:
        """Index of the ErrP feature, or ``None`` without it."""
        return self.n_base if self.use_errp else None

    @property
    def base(self) -> np.ndarray:
        """Dense ErrP-free φ of every pair, shape (n_states, n_actions, n_base) (small worlds)."""
        n_s, n_a = self.world.n_states, self.world.n_actions
        out = np.zeros((n_s, n_a, self.n_base))
        out[:, :, : self._k] = self.psi.toarray()[:, None, :]
        out[:, np.arange(n_a), self._k + np.arange(n_a)] = 1.0
        return out

    def base_reward(self, w_base: np.ndarray) -> np.ndarray:
        """ErrP-free reward ψ(s)·w_ψ + w_a per pair, shape (n_states, n_actions)."""
        w = np.asarray(w_base, dtype=float)
        return (self.psi @ w[: self._k])[:, None] + w[self._k : self.n_base][None, :]

    def __call__(self, state: int, action: int, errp: float = 0.0) -> np.ndarray:
        """φ(state, action, errp) as a dense vector."""
        if not 0.0 <= errp <= 1.0:
            raise AgentInputError(f"ErrP feature value {errp} is not in [0, 1]")
        phi = np.zeros(self.n_features)
        phi[: self._k] = self.psi[state].toarray().ravel()
        phi[self._k + action] = 1.0
        if self.use_errp:
            phi[-1] = errp
        return phi

    def reward_table(self, weights: np.ndarray, errp_table: np.ndarray | None) -> np.ndarray:
        """R(s, a) = w · φ(s, a, errp(s, a)), shape (n_states, n_actions)."""
        weights = np.asarray(weights, dtype=float)
        if weights.shape != (self.n_features,):
            raise ValueError(f"weights must have shape ({self.n_features},)")
        r = self.base_reward(weights[: self.n_base])
        if self.use_errp and errp_table is not None:
            r = r + weights[-1] * errp_table
        return r

    def expectations(
        self, moves: list[tuple[int, int]], errp_values: np.ndarray | None, gamma: float
    ) -> np.ndarray:
        """Discounted feature sum Σ_t γ^t φ(s_t, a_t, errp_t) of one trajectory."""
        mu = np.zeros(self.n_features)
        if not moves:
            return mu
        sa = np.asarray(moves, dtype=np.intp)
        disc = gamma ** np.arange(len(moves))
        mu[: self._k] = self.psi[sa[:, 0]].T @ disc
        np.add.at(mu, self._k + sa[:, 1], disc)
        if self.use_errp and errp_values is not None:
            mu[-1] = disc @ np.asarray(errp_values, dtype=float)
        return mu

    def visitation_expectations(
        self, visits: np.ndarray, errp_table: np.ndarray | None = None
    ) -> np.ndarray:
        """Σ_{s,a} D(s, a) φ(s, a, errp(s, a)) for a visitation table D (n_states, n_actions)."""
        mu = np.zeros(self.n_features)
        mu[: self._k] = self.psi.T @ visits.sum(axis=1)
        mu[self._k : self.n_base] = visits.sum(axis=0)
        if self.use_errp and errp_table is not None:
            mu[-1] = float((visits * errp_table).sum())
        return mu


def make_features(
    kind: str, world: GridWorld, use_errp: bool = True, spacing: int | None = None
) -> StateActionFeatures:
    """The feature set ``kind`` (one of :data:`FEATURE_KINDS`) on ``world``."""
    if kind == "report":
        psi, names = onehot_basis(world)
    elif kind == "rbf":
        psi, names = rbf_basis(world, spacing)
    elif kind == "tabular":
        psi, names = tabular_basis(world)
    else:
        raise AgentInputError(
            f"feature set {kind!r} is unknown: use one of {', '.join(FEATURE_KINDS)}"
        )
    return StateActionFeatures(world, psi, names, use_errp=use_errp)
