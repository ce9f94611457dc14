"""Maximum-causal-entropy IRL (Ziebart et al. 2008/2010) with a linear or an MLP reward.

The learner keeps a reward R_θ(s, a) + w_e · ErrP(s, a) — linear in the features
(``reward="linear"``) or a small multilayer perceptron of them (``reward="mlp"``, deep
MaxEnt IRL after Wulfmeier et al. 2015) — and, each iteration:

1. solves the soft Bellman equation Q(s, a) = R(s, a) + γ V(s′), V(s) = log Σ_a exp Q(s, a)
   (``final`` ends the episode) on the known deterministic world: the maximum-entropy
   policy π(a | s) = exp(Q(s, a) − V(s)); and the hard one (the reward's optimal policy).
   Both by exact policy iteration (:mod:`agent.policy_iteration`), the soft one started
   from the soft-greedy policy of the hard optimum;
2. executes the optimal policy (argmax Q) as one rollout from the start — cut where it
   would circle a loop through a crossing of the demonstration
   (:func:`terminating_policy`); every executed
   move's decoded P(error) goes through the pluggable
   :class:`~agent.errp_feature.ErrPFeature`, exactly as in :class:`agent.irl.IRLLoop`;
3. computes the discounted state-action visitation D_π of π from the start (one sparse
   linear solve, (I − γ P_πᵀ) d = e_start, with the LU factors of the soft solve's last
   policy evaluation) and takes an Adam step on the log-likelihood of
   the demonstrations, whose gradient with respect to R(s, a) is D_E(s, a) − D_π(s, a): for
   the linear reward that is μ_E − μ_π (the discounted feature expectations the projection
   method uses); for the MLP it is back-propagated through the network. The ErrP weight
   stays linear in both (μ_E's ErrP entry is 0: the demonstrated moves are correct).

The run stops as ``converged`` when the greedy rollout does the task (by default: is one of
the demonstrations); ``t`` is ‖μ_E − μ_π‖₂. The class has the step-wise interface of
:class:`agent.irl.IRLLoop` (``plan_rollout``/``observe``/``end_iteration``), so
:func:`agent.irl.drive` runs it with any ErrP source. With an ErrP feature that settles pairs
(:attr:`~agent.errp_feature.ErrPFeature.settles_pairs`: the evidence memory), the watched moves
are the rollout from its first unsettled pair on, and convergence also needs every pair of the
rollout settled.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable, Iterator, Sequence

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from agent.basis_features import StateActionFeatures
from agent.demonstrations import Demonstration
from agent.errors import AgentInputError
from agent.errp_feature import ErrPFeature, NaiveErrPFeature
from agent.gridworld import FINAL, GridWorld
from agent.irl import IterationResult
from agent.policy_iteration import hard_policy_iteration, soft_policy_iteration
from agent.settings import StopReason

REWARDS = ("linear", "mlp")


def soft_q(
    reward: np.ndarray,
    next_state: np.ndarray,
    gamma: float,
    tol: float = 1e-6,
    max_sweeps: int = 5000,
    v0: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray, int]:
    """Soft (log-sum-exp) Q-value iteration; returns (q, v, sweeps).

    Converged when the largest change of V in a sweep is below ``tol`` (absolute, in reward
    units: the policy's log-probabilities are then accurate to about that).
    """
    cont = np.full(reward.shape, gamma)
    cont[:, FINAL] = 0.0
    v = np.zeros(reward.shape[0]) if v0 is None else v0
    q = reward
    n = 0
    while n < max_sweeps:
        q = reward + cont * v[next_state]
        m = q.max(axis=1)
        v_new = m + np.log(np.exp(q - m[:, None]).sum(axis=1))
        n += 1
        delta = float(np.abs(v_new - v).max())
        v = v_new
        if delta <= tol:
            break
    return q, v, n


def visitation(
    probs: np.ndarray, next_state: np.ndarray, start: int, gamma: float
) -> np.ndarray:
    """Discounted state-action visitation D(s, a) = Σ_t γ^t P(s_t = s, a_t = a) from ``start``.

    Solves (I − γ P_πᵀ) d = e_start, P_π the state transitions of π without ``final``.
    """
    n_s, n_a = probs.shape
    moves = [a for a in range(n_a) if a != FINAL]
    rows = np.concatenate([next_state[:, a] for a in moves])
    cols = np.tile(np.arange(n_s), len(moves))
    vals = np.concatenate([probs[:, a] for a in moves])
    p_t = sp.csr_matrix((vals, (rows, cols)), shape=(n_s, n_s))
    e = np.zeros(n_s)
    e[start] = 1.0
    d = spla.spsolve((sp.identity(n_s, format="csc") - gamma * p_t).tocsc(), e)
    return d[:, None] * probs


def demo_visitation(
    demonstrations: Sequence[Demonstration], n_states: int, n_actions: int, gamma: float
) -> np.ndarray:
    """D_E: mean over demonstrations of Σ_t γ^t 1[(s_t, a_t) = (s, a)]."""
    out = np.zeros((n_states, n_actions))
    for d in demonstrations:
        sa = np.asarray(d.pairs, dtype=np.intp)
        np.add.at(out, (sa[:, 0], sa[:, 1]), gamma ** np.arange(len(sa)))
    return out / len(demonstrations)


def _softmax(q: np.ndarray) -> np.ndarray:
    """exp(q − logsumexp q) per state."""
    z = np.exp(q - q.max(axis=1, keepdims=True))
    return z / z.sum(axis=1, keepdims=True)


def terminating_policy(
    policy: np.ndarray,
    q: np.ndarray,
    world: GridWorld,
    max_moves: int,
    demonstrated: np.ndarray,
) -> np.ndarray:
    """``policy`` with the cycles of its rollout broken at crossings of the demonstrations.

    In a deterministic world a stationary policy whose rollout comes back to a state loops
    for ever and never takes ``final``: it cannot do an episodic task whatever its reward.
    A demonstration that crosses itself leads there: its visitation asks for two actions in
    one cell, and the greedy policy may take the one into the loop. Where the rollout first
    returns to a state in which the demonstrations take more than one action (a crossing),
    that state's action is replaced by the best (by ``q``) other action the demonstrations
    take there — what a stationary policy can follow of a self-crossing path is the path
    with its loop cut out. Repeated until the rollout ends, or returns to a state that is no
    crossing or has no demonstrated action left (the policy is then kept as it is: a loop
    the learned reward makes elsewhere is the reward's, and stays visible). A rollout
    without a cycle keeps the greedy policy.

    Parameters
    ----------
    policy : ndarray of int
    q : ndarray of shape (n_states, n_actions)
    world : GridWorld
    max_moves : int
    demonstrated : ndarray of bool, shape (n_states, n_actions)
        The pairs the demonstrations take.
    """
    policy = np.array(policy, copy=True)
    banned: set[tuple[int, int]] = set()
    nxt = world.next_state
    while True:
        seen: set[int] = set()
        s, entry = world.start_state, None
        for _ in range(max_moves):
            a = int(policy[s])
            if a == FINAL:
                break
            seen.add(s)
            s = int(nxt[s, a])
            if s in seen:
                entry = s
                break
        if entry is None:
            return policy
        if demonstrated[entry].sum() < 2:
            return policy
        banned.add((entry, int(policy[entry])))
        options = [a for a in np.flatnonzero(demonstrated[entry]).tolist()
                   if (entry, a) not in banned]
        if not options:
            return policy
        policy[entry] = max(options, key=lambda a: q[entry, a])


class Adam:
    """Adam (Kingma & Ba 2015) for gradient *ascent* on a list of arrays, in place."""

    def __init__(self, params: list[np.ndarray], lr: float, b1: float = 0.9, b2: float = 0.999):
        self.params, self.lr, self.b1, self.b2 = params, float(lr), b1, b2
        self.m = [np.zeros_like(p) for p in params]
        self.v = [np.zeros_like(p) for p in params]
        self.t = 0

    def step(self, grads: list[np.ndarray]) -> None:
        """One ascent step along ``grads``."""
        self.t += 1
        c1, c2 = 1 - self.b1**self.t, 1 - self.b2**self.t
        for p, g, m, v in zip(self.params, grads, self.m, self.v, strict=True):
            m *= self.b1
            m += (1 - self.b1) * g
            v *= self.b2
            v += (1 - self.b2) * g * g
            p += self.lr * (m / c1) / (np.sqrt(v / c2) + 1e-8)


class LinearReward:
    """R(s, a) = w · φ_base(s, a)."""

    def __init__(self, fmap: StateActionFeatures, rng: np.random.Generator) -> None:
        self.fmap = fmap
        self.w = np.zeros(fmap.n_base)
        self.params = [self.w]

    def table(self) -> np.ndarray:
        """Reward of every pair."""
        return self.fmap.base_reward(self.w)

    def gradients(self, g_r: np.ndarray) -> list[np.ndarray]:
        """∂L/∂w from ∂L/∂R(s, a) = ``g_r``."""
        return [self.fmap.visitation_expectations(g_r)[: self.fmap.n_base]]

    @property
    def weights(self) -> np.ndarray:
        """The weight vector (reported like the projection's weights)."""
        return self.w


class MLPReward:
    """R(s, a) = w₂ · relu(W_ψ ψ(s) + W_a[a] + b₁) + b₂: one hidden layer over the features.

    Parameters
    ----------
    fmap : StateActionFeatures
        Its state basis ψ and the action indicators are the network's input.
    rng : numpy.random.Generator
        Initial weights (He-normal hidden layer, small output layer).
    hidden : int
    weight_decay : float
        L2 penalty on the weights (not the biases).
    """

    def __init__(
        self,
        fmap: StateActionFeatures,
        rng: np.random.Generator,
        hidden: int = 32,
        weight_decay: float = 1e-4,
    ) -> None:
        self.fmap = fmap
        k, n_a = fmap.n_state_features, fmap.world.n_actions
        scale = math.sqrt(2.0 / 3.0)  # about three active inputs per pair (ψ is sparse)
        self.w_psi = rng.normal(0.0, scale, size=(k, hidden))
        self.w_act = rng.normal(0.0, scale, size=(n_a, hidden))
        self.b1 = np.zeros(hidden)
        self.w2 = rng.normal(0.0, 0.1 / math.sqrt(hidden), size=hidden)
        self.b2 = np.zeros(1)
        self.weight_decay = float(weight_decay)
        self.params = [self.w_psi, self.w_act, self.b1, self.w2, self.b2]
        self._cache: tuple | None = None

    def table(self) -> np.ndarray:
        """Reward of every pair (keeps the activations for :meth:`gradients`)."""
        hs = self.fmap.psi @ self.w_psi  # (n_states, hidden)
        pre = hs[:, None, :] + self.w_act[None, :, :] + self.b1
        h = np.maximum(pre, 0.0)
        self._cache = (pre, h)
        return h @ self.w2 + self.b2[0]

    def gradients(self, g_r: np.ndarray) -> list[np.ndarray]:
        """Back-propagate ∂L/∂R(s, a) = ``g_r`` (after :meth:`table`), with weight decay."""
        pre, h = self._cache
        g_w2 = np.einsum("sa,sah->h", g_r, h)
        g_b2 = np.array([g_r.sum()])
        g_pre = (g_r[:, :, None] * self.w2) * (pre > 0)
        g_hs = g_pre.sum(axis=1)
        g_wpsi = np.asarray(self.fmap.psi.T @ g_hs)
        g_wact = g_pre.sum(axis=0)
        g_b1 = g_hs.sum(axis=0)
        wd = self.weight_decay
        return [g_wpsi - wd * self.w_psi, g_wact - wd * self.w_act, g_b1, g_w2 - wd * self.w2,
                g_b2]

    @property
    def weights(self) -> np.ndarray:
        """Output-layer weights (the network has no per-feature weight to report)."""
        return self.w2


class MaxEntIRL:
    """Step-wise maximum-causal-entropy IRL; see the module docstring.

    Parameters
    ----------
    world : GridWorld
    demonstrations : Demonstration or sequence of Demonstration
    fmap : StateActionFeatures
        Feature map; its ``use_errp`` decides whether the ErrP feature is used.
    rng : numpy.random.Generator
        Initial network weights and greedy tie-breaking.
    reward : {"linear", "mlp"}
    errp_feature : ErrPFeature, optional
        Noise handling of decoded ErrPs (default: the report's naive bit).
    gamma : float
    lr : float
        Adam step size.
    epsilon : float
        Also converged when t = ‖μ_E − μ_π‖₂ ≤ ε (the policy matches the demonstrations'
        feature expectations).
    max_iterations : int
    max_rollout_moves : int
    watched_budget : int, optional
        Watched moves at most (the run then stops, not converged).
    is_success : callable, optional
        ``is_success(moves) -> bool`` of a greedy rollout; default: it is a demonstration.
    hidden : int
        Hidden units of the MLP reward.
    soft_tol : float
        Convergence of the soft policy iteration (largest change of V, reward units).
    move_ids : iterator of int, optional
    executed_policy : {"optimal", "soft-greedy"}
        What is executed and tested: the learned reward's optimal policy (hard policy
        iteration, default) or the argmax of the soft Q; either with the crossing cut of
        :func:`terminating_policy`.

    Attributes
    ----------
    soft_steps, hard_steps : int
        Policy evaluations of the soft and the hard solves so far.
    final_path : list of (int, int)
        The greedy rollout of the last evaluated policy (empty before the first evaluation).
    stop_reason : agent.settings.StopReason or None
        Why the loop is :attr:`done` (``converged``, ``budget``: the watched budget spent,
        ``iterations``), ``None`` while it runs.
    """

    def __init__(
        self,
        world: GridWorld,
        demonstrations: Demonstration | Sequence[Demonstration],
        *,
        fmap: StateActionFeatures,
        rng: np.random.Generator,
        reward: str = "linear",
        errp_feature: ErrPFeature | None = None,
        gamma: float = 0.9,
        lr: float = 0.1,
        epsilon: float = 0.0,
        max_iterations: int = 300,
        max_rollout_moves: int = 50,
        watched_budget: int | None = None,
        is_success: Callable[[list[tuple[int, int]]], bool] | None = None,
        hidden: int = 32,
        soft_tol: float = 1e-4,
        move_ids: Iterator[int] | None = None,
        executed_policy: str = "optimal",
    ) -> None:
        if reward not in REWARDS:
            raise AgentInputError(f"reward {reward!r} is unknown: use one of {', '.join(REWARDS)}")
        if not 0.0 < gamma < 1.0:
            raise AgentInputError(f"gamma {gamma} is not in (0, 1)")
        if max_iterations < 1 or max_rollout_moves < 1:
            raise AgentInputError("max_iterations and max_rollout_moves must be at least 1")
        self.world = world
        self.demonstrations = (
            (demonstrations,)
            if isinstance(demonstrations, Demonstration)
            else tuple(demonstrations)
        )
        self.fmap = fmap
        self.rng = rng
        self.gamma = float(gamma)
        self.epsilon = float(epsilon)
        self.max_iterations = int(max_iterations)
        self.max_rollout_moves = int(max_rollout_moves)
        self.watched_budget = watched_budget
        self.soft_tol = float(soft_tol)
        if executed_policy not in ("optimal", "soft-greedy"):
            raise AgentInputError("executed_policy must be optimal or soft-greedy")
        self.executed_policy = executed_policy
        use_errp = fmap.use_errp
        self.errp_feature = (
            (errp_feature or NaiveErrPFeature(world.n_states, world.n_actions))
            if use_errp
            else None
        )
        self.model = (
            LinearReward(fmap, rng) if reward == "linear" else MLPReward(fmap, rng, hidden)
        )
        self.w_errp = np.zeros(1)
        params = [*self.model.params, self.w_errp] if use_errp else list(self.model.params)
        self.optimizer = Adam(params, lr)
        n_s, n_a = world.n_states, world.n_actions
        self.d_expert = demo_visitation(self.demonstrations, n_s, n_a, self.gamma)
        self.mu_expert = fmap.visitation_expectations(self.d_expert, np.zeros((n_s, n_a)))
        demo_paths = {tuple(d.pairs) for d in self.demonstrations}
        self._is_success = is_success or (lambda moves: tuple(moves) in demo_paths)
        self._demo_paths = demo_paths
        self.iteration = 0
        self.converged = False
        self.stopped = False
        self.t_history: list[float] = []
        self.env_steps = 0
        self.watched_moves = 0
        self.undecoded_moves = 0
        self.soft_steps = 0
        self.results: list[IterationResult] = []
        self.final_path: list[tuple[int, int]] = []
        self._move_ids = move_ids if move_ids is not None else itertools.count(1)
        self.hard_steps = 0
        self._hard_policy: np.ndarray | None = None
        self._plan()

    # --- the IRLLoop-like interface ------------------------------------------------------
    @property
    def feature_names(self) -> tuple[str, ...]:
        """Names of the features."""
        return self.fmap.names

    @property
    def done(self) -> bool:
        """Converged, out of iterations or out of watched moves."""
        return self.stop_reason is not None

    @property
    def stop_reason(self) -> StopReason | None:
        """Why the loop is done, as the online learner names its stops; ``None`` while it runs."""
        if self.converged:
            return StopReason.CONVERGED
        if self.stopped:
            return StopReason.BUDGET
        if self.iteration >= self.max_iterations:
            return StopReason.ITERATIONS
        return None

    @property
    def weights(self) -> np.ndarray:
        """Reported weights: the linear weights (with ErrP), or the MLP's output layer."""
        if self.fmap.use_errp:
            return np.concatenate([self.model.weights, self.w_errp])
        return self.model.weights.copy()

    def next_move_id(self) -> int:
        """A fresh move id."""
        return next(self._move_ids)

    def _errp_table(self) -> np.ndarray | None:
        return self.errp_feature.table() if self.errp_feature is not None else None

    def reward_table(self) -> np.ndarray:
        """Current R(s, a), ErrP term included."""
        r = self.model.table()
        errp = self._errp_table()
        if errp is not None:
            r = r + self.w_errp[0] * errp
        return r

    def _plan(self) -> None:
        from agent.planning import greedy

        r = self.reward_table()
        nxt = self.world.next_state
        # The hard optimum is cheap (deterministic policy evaluation) and carries the
        # long-range structure, so the soft solve starts from its soft-greedy policy.
        hq, _, m = hard_policy_iteration(r, nxt, self.gamma, policy0=self._hard_policy)
        self._hard_policy = hq.argmax(axis=1)
        self.hard_steps += m
        sol = soft_policy_iteration(r, nxt, self.gamma, self.soft_tol, probs0=_softmax(hq))
        self._soft = sol
        self.soft_steps += sol.steps
        if self.executed_policy == "optimal":
            # The learned reward's optimal (hard-max) policy is what the agent executes.
            self.policy = greedy(hq, self.rng)
        else:
            self.policy = greedy(sol.q, self.rng)
        self.policy = terminating_policy(
            self.policy, hq if self.executed_policy == "optimal" else sol.q, self.world,
            self.max_rollout_moves, self.d_expert > 0,
        )
        self.path = self.world.rollout(self.policy, self.max_rollout_moves)
        self._watch = self._watched_piece(self.path)
        self._observed = 0

    @property
    def _settles_pairs(self) -> bool:
        """Whether the ErrP feature settles pairs (watched from the first unsettled one)."""
        return self.errp_feature is not None and self.errp_feature.settles_pairs

    def _settled(self, s: int, a: int) -> bool:
        return self._settles_pairs and bool(self.errp_feature.is_accepted(s, a))

    def _watched_piece(self, path: list[tuple[int, int]]) -> list[tuple[int, int]]:
        if not self._settles_pairs:
            return list(path)
        for k, (s, a) in enumerate(path):
            if not self._settled(s, a):
                return list(path[k:])
        return []

    def plan_rollout(self) -> list[tuple[int, int]]:
        """The moves to execute (and decode) this iteration."""
        if self.done:
            raise RuntimeError("the MaxEnt IRL loop is finished")
        piece = self._watch
        if self.watched_budget is not None:
            piece = piece[: max(0, self.watched_budget - self.watched_moves)]
        return list(piece)

    def observe(self, state: int, action: int, p_error: float | None) -> None:
        """Record the decoded P(error) of an executed move (``None``/NaN: undecodable)."""
        if p_error is not None and math.isnan(p_error):
            p_error = None
        self.watched_moves += 1
        self.env_steps += 1
        self._observed += 1
        if self.errp_feature is None:
            return
        if p_error is None:
            self.undecoded_moves += 1
        self.errp_feature.observe(state, action, p_error)

    def end_iteration(self) -> IterationResult:
        """Gradient step on the demonstrations' likelihood, then plan the next policy."""
        moves = self.path
        errp = self._errp_table()
        d_pi = self._soft.visitation(self.world.start_state)
        mu_pi = self.fmap.visitation_expectations(d_pi, errp)
        t = float(np.linalg.norm(self.mu_expert - mu_pi))
        ok = self._is_success(moves) and (
            not self._settles_pairs or all(self._settled(s, a) for s, a in moves))
        self.converged = bool(ok) or t <= self.epsilon
        if self.watched_budget is not None and self.watched_moves >= self.watched_budget:
            self.stopped = True
        self.iteration += 1
        self.t_history.append(t)
        result = IterationResult(
            iteration=self.iteration,
            t=t,
            weights=self.weights,
            converged=self.converged,
            reproduces_demo=tuple(moves) in self._demo_paths,
            moves=len(moves),
            env_steps=self._observed,
            watched=self._observed,
            kind="policy",
            start_state=self._watch[0][0] if self._watch else None,
        )
        self.results.append(result)
        self.final_path = list(moves)
        if not self.done:
            g_r = self.d_expert - d_pi
            grads = self.model.gradients(g_r)
            if errp is not None:
                grads.append(np.array([-float((d_pi * errp).sum())]))
            self.optimizer.step(grads)
            self._plan()
        return result
