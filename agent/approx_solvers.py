"""Inner solvers that approximate Q instead of storing a table: linear fitted Q iteration.

:class:`LinearFittedQSolver` represents Q(s, a) = ψ(s) · θ_a over a sparse state basis ψ
(:mod:`agent.basis_features`; RBFs by default) and runs fitted Q iteration on the known
deterministic model: each sweep regresses the Bellman targets R(s, a) + γ max_a' Q(s', a')
(``final``: R alone) on ψ by ridge least squares. The Gram matrix ψᵀψ + λI is factored once
per basis, so a sweep costs O(nnz(ψ) · n_actions + k² · n_actions): linear in the number of
states at a fixed basis size. With the tabular basis it is exact value iteration.

The neural solver (a small MLP, PyTorch) lives in :mod:`agent.neural_solver` behind the
``deep`` extra.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp

from agent.basis_features import rbf_basis
from agent.gridworld import FINAL, GridWorld
from agent.planning import PlanningProblem, SolverResult, greedy


def continuation(shape: tuple[int, int], gamma: float) -> np.ndarray:
    """γ for every move, 0 for ``final`` (it ends the episode)."""
    cont = np.full(shape, gamma)
    cont[:, FINAL] = 0.0
    return cont


@dataclass
class LinearFittedQSolver:
    """Fitted Q iteration with a linear Q over a sparse state basis.

    Parameters
    ----------
    basis : scipy.sparse matrix, optional
        ψ of shape (n_states, k); RBFs of the world (:func:`rbf_basis`) when ``None``.
    spacing : int, optional
        RBF spacing when the basis is built here.
    ridge : float
        λ of the ridge regression, relative to the mean diagonal of ψᵀψ.
    tol : float
        Stop when the largest change of Q in a sweep is below ``tol`` times max |R|.
    max_sweeps : int
    warm_start : bool
        Start from the previous solve's θ (rescaled to the new reward's size).
    """

    basis: sp.spmatrix | None = None
    spacing: int | None = None
    ridge: float = 1e-6
    tol: float = 1e-5
    max_sweeps: int = 2000
    warm_start: bool = True
    model_free: bool = False
    sweeps: int = field(default=0, init=False, repr=False)
    _world: GridWorld | None = field(default=None, init=False, repr=False)
    _psi: sp.csr_matrix | None = field(default=None, init=False, repr=False)
    _chol: tuple | None = field(default=None, init=False, repr=False)
    _theta: np.ndarray | None = field(default=None, init=False, repr=False)
    _scale: float = field(default=1.0, init=False, repr=False)

    def _prepare(self, world: GridWorld) -> None:
        if self._world is world and self._psi is not None:
            return
        psi = self.basis if self.basis is not None else rbf_basis(world, self.spacing)[0]
        psi = sp.csr_matrix(psi, dtype=float)
        if psi.shape[0] != world.n_states:
            raise ValueError("the basis must have one row per state")
        gram = (psi.T @ psi).toarray()
        lam = self.ridge * max(float(np.mean(np.diag(gram))), 1e-12)
        self._chol = sla.cho_factor(gram + lam * np.eye(gram.shape[0]))
        self._psi, self._world, self._theta = psi, world, None

    def solve(self, problem: PlanningProblem, rng: np.random.Generator) -> SolverResult:
        """Fitted Q iteration on ``problem.reward_table()``; executes no environment step."""
        world = problem.world
        self._prepare(world)
        psi, nxt = self._psi, world.next_state
        r = problem.reward_table()
        scale = max(float(np.abs(r).max()), 1e-12)
        cont = continuation(r.shape, problem.gamma)
        psi_t = psi.T.tocsr()
        if self.warm_start and self._theta is not None:
            theta = self._theta * (scale / self._scale)
        else:
            theta = sla.cho_solve(self._chol, psi_t @ r)
        q = psi @ theta
        for _ in range(self.max_sweeps):
            v = q.max(axis=1)
            theta = sla.cho_solve(self._chol, psi_t @ (r + cont * v[nxt]))
            q_new = psi @ theta
            self.sweeps += 1
            delta = float(np.abs(q_new - q).max())
            q = q_new
            if delta <= self.tol * scale or not np.isfinite(delta):
                break
        self._theta, self._scale = theta, scale
        return SolverResult(policy=greedy(q, rng), q=q, env_steps=0)


@dataclass
class LSPISolver:
    """Least-squares policy iteration (Lagoudakis & Parr 2003) on the known model.

    Q(s, a) = ψ(s) · θ_a. Each iteration evaluates the current greedy policy π by LSTD-Q —
    θ solves Φᵀ(Φ − γ Φ′_π) θ = Φᵀ R over every (state, action) sample, Φ′_π the features of
    (s′, π(s′)) (zero after ``final``) — and makes π greedy in the new Q. The system has
    k · n_actions unknowns whatever the number of states; building it is linear in the
    number of states. Stops when π no longer changes (or after ``max_iterations``).

    Parameters
    ----------
    basis : scipy.sparse matrix, optional
        ψ of shape (n_states, k); RBFs of the world when ``None``.
    spacing : int, optional
        RBF spacing when the basis is built here.
    ridge : float
        Ridge λ added to the LSTD-Q system, relative to its mean diagonal.
    max_iterations : int
    warm_start : bool
        Start from the previous solve's greedy policy.
    """

    basis: sp.spmatrix | None = None
    spacing: int | None = None
    ridge: float = 1e-6
    max_iterations: int = 30
    warm_start: bool = True
    model_free: bool = False
    iterations: int = field(default=0, init=False, repr=False)
    _world: GridWorld | None = field(default=None, init=False, repr=False)
    _psi: sp.csr_matrix | None = field(default=None, init=False, repr=False)
    _phi: sp.csr_matrix | None = field(default=None, init=False, repr=False)
    _policy: np.ndarray | None = field(default=None, init=False, repr=False)

    def _prepare(self, world: GridWorld) -> None:
        if self._world is world and self._psi is not None:
            return
        psi = self.basis if self.basis is not None else rbf_basis(world, self.spacing)[0]
        psi = sp.csr_matrix(psi, dtype=float)
        if psi.shape[0] != world.n_states:
            raise ValueError("the basis must have one row per state")
        n_a, k = world.n_actions, psi.shape[1]
        coo = psi.tocoo()
        rows = np.concatenate([coo.row * n_a + a for a in range(n_a)])
        cols = np.concatenate([a * k + coo.col for a in range(n_a)])
        vals = np.tile(coo.data, n_a)
        self._phi = sp.csr_matrix((vals, (rows, cols)), shape=(world.n_states * n_a, k * n_a))
        self._psi, self._world, self._policy = psi, world, None

    def _next_features(self, policy: np.ndarray, gamma: float) -> sp.csr_matrix:
        """Φ′_π: row (s, a) holds γ ψ(s′) in the block of π(s′); zero for ``final``."""
        world, psi = self._world, self._psi
        n_a, k = world.n_actions, psi.shape[1]
        parts_r, parts_c, parts_v = [], [], []
        for a in range(n_a):
            if a == FINAL:
                continue
            nxt = world.next_state[:, a]
            g = psi[nxt].tocoo()
            parts_r.append(g.row * n_a + a)
            parts_c.append(policy[nxt[g.row]] * k + g.col)
            parts_v.append(gamma * g.data)
        return sp.csr_matrix(
            (np.concatenate(parts_v), (np.concatenate(parts_r), np.concatenate(parts_c))),
            shape=self._phi.shape,
        )

    def solve(self, problem: PlanningProblem, rng: np.random.Generator) -> SolverResult:
        """LSPI on ``problem.reward_table()``; executes no environment step."""
        world = problem.world
        self._prepare(world)
        n_s, n_a = world.n_states, world.n_actions
        r = problem.reward_table()
        phi, phi_t = self._phi, self._phi.T.tocsr()
        b = phi_t @ r.ravel()
        a_own = (phi_t @ phi).toarray()
        lam = self.ridge * max(float(np.mean(np.diag(a_own))), 1e-12)
        policy = (
            self._policy
            if self.warm_start and self._policy is not None
            else np.argmax(r, axis=1)
        )
        q = r
        seen: set[bytes] = set()
        for _ in range(self.max_iterations):
            mat = a_own - (phi_t @ self._next_features(policy, problem.gamma)).toarray()
            mat[np.diag_indices_from(mat)] += lam
            try:
                theta = np.linalg.solve(mat, b)
            except np.linalg.LinAlgError:
                theta = np.linalg.lstsq(mat, b, rcond=None)[0]
            q = (phi @ theta).reshape(n_s, n_a)
            self.iterations += 1
            new = np.argmax(q, axis=1)
            key = new.tobytes()
            if np.array_equal(new, policy) or key in seen:  # fixed point, or a cycle
                policy = new
                break
            seen.add(key)
            policy = new
        self._policy = policy
        return SolverResult(policy=greedy(q, rng), q=q, env_steps=0)
