"""Exact soft and hard policy iteration on a known deterministic world (sparse linear solves).

Value iteration converges at the rate γ: at γ = 0.99 on a 200 × 200 world a cold solve takes
about a thousand sweeps over all pairs. Policy iteration instead evaluates the current policy
exactly, V^π = (I − γ P_π)⁻¹ b_π, with one sparse LU factorisation (P_π has at most four
entries a row: the world's moves), and improves it. Soft policy iteration (the entropy-
regularised Bellman equation of maximum-causal-entropy IRL) is Newton's method on the soft
Bellman equation and converges quadratically: 5–7 solves from a uniform policy, 1–3 from the
previous IRL iteration's policy — on the report's grid. On a large world with a nearly
deterministic soft policy an improvement travels one cell per policy step (a state learns
of a better neighbour only once the neighbour's own policy has changed), so a 200 × 200
world needed 7–17 factorisations per solve; a few soft Bellman sweeps between the exact
evaluations (modified policy iteration, Puterman & Shin 1978) carry it a cell per sweep at
1/40 of a factorisation each, and halve the factorisations. Hard policy iteration stops
after finitely many steps at an optimal policy. Both reach the fixed point to the
tolerance, so they replace value iteration without changing what is computed; the LU of
the last soft evaluation also gives the policy's discounted state-action visitation (the
transposed system) at no extra factorisation.

``final`` ends the episode (no continuation); every other action continues in
``next_state[s, a]``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from agent.gridworld import FINAL

#: Fill-reducing ordering of SuperLU; on grid worlds the fastest of SciPy's choices.
ORDERING = "MMD_AT_PLUS_A"
#: Soft Bellman sweeps between two exact policy evaluations (0: plain policy iteration).
SWEEPS = 5


def _factorise(system: sp.csc_matrix) -> spla.SuperLU:
    """LU factors of ``system``ᵀ = (I − γ P_π)ᵀ, without pivoting, in a symmetric ordering.

    (I − γ P_π)ᵀ is strictly diagonally dominant by columns (each row of γ P_π sums to at
    most γ < 1), so Gaussian elimination needs no row exchanges to be stable; keeping the
    symmetric fill-reducing ordering saves the fill that pivoting adds. Solve with the
    system itself by ``trans="T"``.
    """
    return spla.splu(system.T.tocsc(), permc_spec=ORDERING, diag_pivot_thresh=0.0,
                     options={"SymmetricMode": True})


def _soft_value(q: np.ndarray) -> np.ndarray:
    """log Σ_a exp q(s, a) per state."""
    m = q.max(axis=1)
    return m + np.log(np.exp(q - m[:, None]).sum(axis=1))


def _system(probs: np.ndarray, next_state: np.ndarray, gamma: float) -> sp.csc_matrix:
    """I − γ P_π with P_π[s, s′] = Σ_{a ≠ final: s′ = next(s, a)} π(a | s)."""
    n_s, n_a = probs.shape
    moves = [a for a in range(n_a) if a != FINAL]
    rows = np.repeat(np.arange(n_s), len(moves))
    cols = next_state[:, moves].ravel()
    vals = -gamma * probs[:, moves].ravel()
    keep = vals != 0.0  # a deterministic policy's matrix stays as sparse as its moves
    rows, cols, vals = rows[keep], cols[keep], vals[keep]
    rows = np.concatenate([rows, np.arange(n_s)])
    cols = np.concatenate([cols, np.arange(n_s)])
    vals = np.concatenate([vals, np.ones(n_s)])
    return sp.csc_matrix((vals, (rows, cols)), shape=(n_s, n_s))


@dataclass
class SoftSolution:
    """Result of :func:`soft_policy_iteration`.

    Attributes
    ----------
    q, v : ndarray
        Soft Q(s, a) and V(s) = log Σ_a exp Q(s, a) of the last evaluated policy.
    probs : ndarray
        The maximum-entropy policy exp(Q − V) — the policy whose visitation
        :meth:`visitation` returns.
    steps : int
        Policy evaluations (LU factorisations).
    sweeps : int
        Soft Bellman sweeps between them.
    """

    q: np.ndarray
    v: np.ndarray
    probs: np.ndarray
    steps: int
    sweeps: int
    _lu: spla.SuperLU
    _gamma: float

    def visitation(self, start: int) -> np.ndarray:
        """Discounted state-action visitation D(s, a) = Σ_t γ^t P(s_t = s, a_t = a) from ``start``.

        Solves (I − γ P_π)ᵀ d = e_start with the LU factors of the last evaluated policy,
        which ``probs`` matches to the solve's tolerance (in log-probability).
        """
        e = np.zeros(self.v.shape[0])
        e[start] = 1.0
        d = self._lu.solve(e)  # the factors are of the transposed system
        return d[:, None] * self.probs


def soft_policy_iteration(
    reward: np.ndarray,
    next_state: np.ndarray,
    gamma: float,
    tol: float = 1e-6,
    probs0: np.ndarray | None = None,
    max_steps: int = 100,
    sweeps: int = SWEEPS,
) -> SoftSolution:
    """Solve Q(s, a) = R(s, a) + γ V(s′), V(s) = log Σ_a exp Q(s, a) by soft policy iteration.

    Each step evaluates the policy exactly, V^π = (I − γ P_π)⁻¹ b_π, stops when the soft
    Bellman update changes V^π by at most ``tol``, and otherwise applies up to ``sweeps``
    soft Bellman updates V ← T V (fewer when one changes V by at most ``tol``) before
    taking the next policy exp(Q − V). T is monotone and V^π ≤ T V^π, so the sweeps only
    raise V towards the fixed point: the iteration converges to the same solution, and
    the stopping test is always on an exactly evaluated policy.

    Parameters
    ----------
    reward : ndarray of shape (n_states, n_actions)
    next_state : ndarray of int, same shape
    gamma : float
    tol : float
        Stop when the improvement changes V by at most ``tol`` anywhere (reward units).
    probs0 : ndarray, optional
        Starting policy (default uniform), e.g. the previous solve's ``probs``.
    max_steps : int
        Policy evaluations at most.
    sweeps : int
        Soft Bellman sweeps between evaluations; 0 is plain (Newton) policy iteration.
    """
    cont = np.full(reward.shape, gamma)
    cont[:, FINAL] = 0.0
    if probs0 is None:
        logp = np.full(reward.shape, -np.log(reward.shape[1]))
    else:
        logp = np.log(np.maximum(probs0, 1e-300))
    probs = np.exp(logp)
    steps = done_sweeps = 0
    while True:
        lu = _factorise(_system(probs, next_state, gamma))
        steps += 1
        # V^π(s) = Σ_a π(a|s) [R(s, a) − log π(a|s) + γ V^π(s′)]
        v_pi = lu.solve((probs * (reward - logp)).sum(axis=1), trans="T")
        q = reward + cont * v_pi[next_state]
        v = _soft_value(q)
        delta = float(np.abs(v - v_pi).max())
        if delta <= tol or steps >= max_steps:
            # Q of the evaluated policy π; its soft-greedy improvement exp(Q − V) differs from π
            # by at most ``delta`` in log-probability.
            return SoftSolution(q=q, v=v, probs=np.exp(q - v[:, None]), steps=steps,
                                sweeps=done_sweeps, _lu=lu, _gamma=gamma)
        for _ in range(sweeps):
            q = reward + cont * v[next_state]
            v_next = _soft_value(q)
            done_sweeps += 1
            change = float(np.abs(v_next - v).max())
            v = v_next
            if change <= tol:
                break
        logp = q - v[:, None]
        probs = np.exp(logp)


def evaluate_deterministic(
    reward: np.ndarray, next_state: np.ndarray, gamma: float, policy: np.ndarray
) -> np.ndarray:
    """V^π of a deterministic policy: Σ_t γ^t R(s_t, π(s_t)), summed by pointer doubling.

    Each state has one successor under π (``final`` leads to an absorbing zero-reward sink), so
    after k doublings every state holds the sum over its next 2^k steps; the loop stops when
    γ^(2^k) times the largest partial sum is below double precision (12 doublings at γ = 0.99),
    i.e. the result is the exact value, cycles included, in O(n_states log horizon).
    """
    n_s = reward.shape[0]
    s = np.arange(n_s)
    succ = np.append(np.where(policy == FINAL, n_s, next_state[s, policy]), n_s)
    acc = np.append(reward[s, policy], 0.0)
    g = float(gamma)
    while True:
        acc = acc + g * acc[succ]
        succ = succ[succ]
        g *= g
        if g * (float(np.abs(acc).max()) + 1.0) < 1e-17:
            return acc[:n_s]


def hard_policy_iteration(
    reward: np.ndarray,
    next_state: np.ndarray,
    gamma: float,
    policy0: np.ndarray | None = None,
    max_steps: int = 10000,
    rtol: float = 1e-10,
) -> tuple[np.ndarray, np.ndarray, int]:
    """Optimal Q of the world under ``reward`` by (Howard) policy iteration.

    Each policy is evaluated exactly by :func:`evaluate_deterministic`. An action is
    switched only where it beats the current one by more than ``rtol`` (relative), so the
    iteration ends, at a policy optimal to rounding. Returns ``(q, v, steps)`` with
    ``v = max_a q``.
    """
    n_s = reward.shape[0]
    s = np.arange(n_s)
    cont = np.full(reward.shape, gamma)
    cont[:, FINAL] = 0.0
    policy = reward.argmax(axis=1) if policy0 is None else np.array(policy0, dtype=np.intp)
    steps = 0
    while True:
        v_pi = evaluate_deterministic(reward, next_state, gamma, policy)
        steps += 1
        q = reward + cont * v_pi[next_state]
        best = q.max(axis=1)
        better = best > q[s, policy] + rtol * np.maximum(1.0, np.abs(best))
        if not better.any() or steps >= max_steps:
            return q, best, steps
        policy = np.where(better, q.argmax(axis=1), policy)
