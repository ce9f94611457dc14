"""Inner solvers that approximate the value function instead of storing a table.

Both represent the state value as V(s) = ψ(s) · θ over a sparse state basis ψ
(:mod:`agent.basis_features`; the world's RBFs by default, k ≪ n_states columns) and use
the known deterministic model for a one-step look-ahead,
Q(s, a) = R(s, a) + γ V(s′(s, a)) (``final``: R alone): the reward — which carries the
per-pair ErrP feature — is used exactly, only the continuation value is approximated.

* :class:`LinearFittedQSolver` — fitted value iteration with a kernel averager: each sweep
  averages the targets max_a Q(s, a) into the basis weights and back (always converges).
  A sweep costs O(nnz(ψ) + n_states · n_actions): linear in the number of states.
* :class:`LSPISolver` — approximate policy iteration with least-squares evaluation
  (LSTD(0) of the greedy policy, the state-value form of Lagoudakis & Parr's LSPI): a k × k
  system per iteration, built in O(nnz(ψ)) time, and usually a handful of iterations.

With the tabular basis (ψ = I) both are exact (value and policy iteration).

The neural solver (a small MLP, PyTorch) lives in :mod:`agent.neural_solver` behind the
``deep`` extra.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import ClassVar

import numpy as np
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
    """Fitted value iteration with a kernel averager over a sparse basis (see the module).

    V(s) = Σ_j ψ̄_sj θ_j with ψ̄ the row-normalised basis, and each sweep sets every
    θ_j to the ψ-weighted mean of the targets max_a Q(s, a). Both steps are averages, so the
    sweep is a γ-contraction and always converges (Gordon 1995, "stable function
    approximation"); a least-squares fit has no such guarantee and diverges on mazes,
    where V is far from smooth in (x, y). A sweep costs O(nnz(ψ) + n_states · n_actions).

    Parameters
    ----------
    basis : scipy.sparse matrix, optional
        ψ of shape (n_states, k), non-negative; RBFs of the world when ``None``.
    spacing : int, optional
        RBF spacing when the basis is built here.
    tol : float
        Stop when the largest change of V in a sweep is below ``tol`` times max |R|.
    max_sweeps : int
    warm_start : bool
        Start from the previous solve's θ (rescaled to the new reward's size).
    """

    basis: sp.spmatrix | None = None
    spacing: int | None = None
    tol: float = 1e-5
    max_sweeps: int = 5000
    warm_start: bool = True
    #: Plans on the known model, never executes a move (:attr:`agent.planning.Solver.model_free`).
    model_free: ClassVar[bool] = False
    sweeps: int = field(default=0, init=False, repr=False)
    _world: GridWorld | None = field(default=None, init=False, repr=False)
    _theta: np.ndarray | None = field(default=None, init=False, repr=False)
    _scale: float = field(default=1.0, init=False, repr=False)

    def _prepare(self, world: GridWorld) -> None:
        if self._world is world:
            return
        psi = _basis(self.basis, world, self.spacing)
        if psi.nnz and psi.data.min() < 0:
            raise ValueError("a kernel averager needs a non-negative basis")
        rows = np.asarray(psi.sum(axis=1)).ravel()
        cols = np.asarray(psi.sum(axis=0)).ravel()
        if (rows <= 0).any():
            raise ValueError("every state needs a basis function covering it")
        self._row_avg = sp.diags(1.0 / rows) @ psi  # V = row_avg @ θ
        self._col_avg = (psi @ sp.diags(1.0 / np.where(cols > 0, cols, 1.0))).T.tocsr()
        self._world, self._theta = world, None

    def solve(self, problem: PlanningProblem, rng: np.random.Generator) -> SolverResult:
        """Fitted value iteration on ``problem.reward_table()``; no environment step."""
        world = problem.world
        self._prepare(world)
        nxt = world.next_state
        r = problem.reward_table()
        scale = max(float(np.abs(r).max()), 1e-12)
        cont = continuation(r.shape, problem.gamma)
        if self.warm_start and self._theta is not None:
            theta = self._theta * (scale / self._scale)
        else:
            theta = self._col_avg @ r.max(axis=1)
        v = self._row_avg @ theta
        for _ in range(self.max_sweeps):
            theta = self._col_avg @ (r + cont * v[nxt]).max(axis=1)
            v_new = self._row_avg @ theta
            self.sweeps += 1
            delta = float(np.abs(v_new - v).max())
            v = v_new
            if delta <= self.tol * scale:
                break
        self._theta, self._scale = theta, scale
        q = r + cont * v[nxt]
        return SolverResult(policy=greedy(q, rng), q=q, env_steps=0)


@dataclass
class LSPISolver:
    """Approximate policy iteration with LSTD(0) evaluation over a sparse basis.

    Each iteration evaluates the greedy policy π: θ solves the projected Bellman equation
    ψᵀ(ψ − γ C_π ψ′_π) θ = ψᵀ R_π (ψ′_π the basis at s′(s, π(s)), C_π zero where π takes
    ``final``), then makes π greedy in Q(s, a) = R(s, a) + γ ψ(s′) · θ. Stops when π no
    longer changes, on a policy seen before (a cycle), or after ``max_iterations``.

    Parameters
    ----------
    basis : scipy.sparse matrix, optional
        ψ of shape (n_states, k); RBFs of the world when ``None``.
    spacing : int, optional
        RBF spacing when the basis is built here.
    ridge : float
        Ridge λ added to the system, relative to the mean diagonal of ψᵀψ.
    max_iterations : int
    warm_start : bool
        Start from the previous solve's greedy policy.
    """

    basis: sp.spmatrix | None = None
    spacing: int | None = None
    ridge: float = 1e-6
    max_iterations: int = 50
    warm_start: bool = True
    #: Plans on the known model, never executes a move (:attr:`agent.planning.Solver.model_free`).
    model_free: ClassVar[bool] = False
    iterations: int = field(default=0, init=False, repr=False)
    _world: GridWorld | None = field(default=None, init=False, repr=False)
    _psi: sp.csr_matrix | None = field(default=None, init=False, repr=False)
    _policy: np.ndarray | None = field(default=None, init=False, repr=False)

    def _prepare(self, world: GridWorld) -> None:
        if self._world is world and self._psi is not None:
            return
        self._psi = _basis(self.basis, world, self.spacing)
        self._psi_t = self._psi.T.tocsr()
        gram = (self._psi_t @ self._psi).toarray()
        self._gram = gram
        self._lam = self.ridge * max(float(np.mean(np.diag(gram))), 1e-12)
        self._world, self._policy = world, None

    def solve(self, problem: PlanningProblem, rng: np.random.Generator) -> SolverResult:
        """LSPI on ``problem.reward_table()``; executes no environment step."""
        world = problem.world
        self._prepare(world)
        psi, psi_t, nxt = self._psi, self._psi_t, world.next_state
        n_s = world.n_states
        r = problem.reward_table()
        cont = continuation(r.shape, problem.gamma)
        rows = np.arange(n_s)
        policy = (
            self._policy
            if self.warm_start and self._policy is not None
            else np.argmax(r, axis=1)
        )
        q = r
        seen: set[bytes] = set()
        for _ in range(self.max_iterations):
            c = cont[rows, policy]
            nxt_psi = sp.diags(c) @ psi[nxt[rows, policy]]
            mat = self._gram - (psi_t @ nxt_psi).toarray()
            mat[np.diag_indices_from(mat)] += self._lam
            b = psi_t @ r[rows, policy]
            try:
                theta = np.linalg.solve(mat, b)
            except np.linalg.LinAlgError:
                theta = np.linalg.lstsq(mat, b, rcond=None)[0]
            v = psi @ theta
            q = r + cont * v[nxt]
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


def _basis(basis: sp.spmatrix | None, world: GridWorld, spacing: int | None) -> sp.csr_matrix:
    psi = basis if basis is not None else rbf_basis(world, spacing)[0]
    psi = sp.csr_matrix(psi, dtype=float)
    if psi.shape[0] != world.n_states:
        raise ValueError("the basis must have one row per state")
    return psi
