"""Apprenticeship learning via IRL (Abbeel & Ng 2004): projection and max-margin.

The loop is step-wise so that a person can watch it (see :mod:`agent.online`):

1. plan the greedy policy for the current weights with the inner solver,
2. execute it as one rollout from the start (:meth:`IRLLoop.plan_rollout`), each executed
   move's decoded P(error) goes through :meth:`IRLLoop.observe` into the pluggable
   :class:`~agent.errp_feature.ErrPFeature`,
3. :meth:`IRLLoop.end_iteration` computes μ(π) of that rollout, updates μ̄ (projection) or
   the margin (max-margin), t = ‖μ_E − μ̄‖₂, and the next weights w = μ_E − μ̄.

The world is deterministic, so one rollout gives μ(π) exactly up to the ErrP entry.
:func:`run_irl` drives the loop with any :class:`~agent.errp_source.ErrPSource`.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field

import numpy as np

from agent.basis_features import StateActionFeatures
from agent.demonstrations import Demonstration
from agent.errors import AgentInputError
from agent.errp_feature import ErrPFeature, NaiveErrPFeature
from agent.errp_source import ErrPSource, Move
from agent.features import FeatureMap
from agent.gridworld import GridWorld
from agent.planning import PlanningProblem, Solver
from agent.settings import ALGORITHMS
from agent.value_iteration import ValueIterationSolver


def expert_feature_expectations(
    demonstrations: Sequence[Demonstration], fmap: FeatureMap, gamma: float
) -> np.ndarray:
    """μ_E: mean over demonstrations of Σ_t γ^t φ(s_t, a_t, 0) (demonstrated moves are correct)."""
    mus = [fmap.expectations(list(d.pairs), np.zeros(len(d.pairs)), gamma) for d in demonstrations]
    return np.mean(mus, axis=0)


class ProjectionUpdater:
    """Abbeel & Ng's projection step.

    μ̄_0 = μ_0; then μ̄_i = μ̄_{i−1} + [(μ_i − μ̄_{i−1})·(μ_E − μ̄_{i−1}) / ‖μ_i − μ̄_{i−1}‖²]
    (μ_i − μ̄_{i−1}); w_{i+1} = μ_E − μ̄_i and t_{i+1} = ‖w_{i+1}‖₂.
    """

    def __init__(self, mu_expert: np.ndarray) -> None:
        self.mu_expert = np.asarray(mu_expert, dtype=float)
        self.mu_bar: np.ndarray | None = None

    def add(self, mu: np.ndarray) -> tuple[float, np.ndarray]:
        """Add μ of the newest policy; return (t, next weights)."""
        mu = np.asarray(mu, dtype=float)
        if self.mu_bar is None:
            self.mu_bar = mu.copy()
        else:
            d = mu - self.mu_bar
            dd = float(d @ d)
            if dd > 0.0:
                # Clipping the step to [0, 1] keeps μ̄ on the segment (a convex combination).
                step = min(max(float(d @ (self.mu_expert - self.mu_bar)) / dd, 0.0), 1.0)
                self.mu_bar = self.mu_bar + step * d
        w = self.mu_expert - self.mu_bar
        return float(np.linalg.norm(w)), w


class MaxMarginUpdater:
    """Abbeel & Ng's max-margin step as a small QP.

    t = max_{‖w‖₂ ≤ 1} min_j w · (μ_E − μ_j) is the distance from μ_E to the convex hull of
    the policies' μ_j; the maximiser is w = (μ_E − μ*) / t with μ* the closest hull point.
    The closest point is the simplex-constrained least-squares problem
    min_λ ‖M λ − μ_E‖² (λ ≥ 0, Σλ = 1), solved with scipy's NNLS (Lawson–Hanson active set)
    with the equality as a heavily weighted extra row.
    """

    def __init__(self, mu_expert: np.ndarray, equality_weight: float = 1e4) -> None:
        self.mu_expert = np.asarray(mu_expert, dtype=float)
        self.mus: list[np.ndarray] = []
        self.equality_weight = float(equality_weight)
        self.lambdas: np.ndarray | None = None

    def add(self, mu: np.ndarray) -> tuple[float, np.ndarray]:
        """Add μ of the newest policy; return (t, next weights)."""
        # scipy.optimize takes ~2 s to import on a loaded machine: paid by max-margin only.
        from scipy.optimize import nnls

        self.mus.append(np.asarray(mu, dtype=float))
        m = np.stack(self.mus, axis=1)
        rho = self.equality_weight * max(1.0, float(np.abs(m).max()))
        a = np.vstack([m, np.full((1, m.shape[1]), rho)])
        b = np.append(self.mu_expert, rho)
        lam, _ = nnls(a, b, maxiter=50 * a.shape[1] + 100)
        lam = lam / lam.sum()
        self.lambdas = lam
        w = self.mu_expert - m @ lam
        return float(np.linalg.norm(w)), w


def make_updater(algorithm: str, mu_expert: np.ndarray) -> ProjectionUpdater | MaxMarginUpdater:
    """Updater for ``algorithm`` (``projection`` or ``max-margin``)."""
    if algorithm == "projection":
        return ProjectionUpdater(mu_expert)
    if algorithm == "max-margin":
        return MaxMarginUpdater(mu_expert)
    raise AgentInputError(f"algorithm {algorithm!r} is unknown: use one of {', '.join(ALGORITHMS)}")


def normalized(w: np.ndarray) -> np.ndarray:
    """``w / ‖w‖₂`` (``w`` itself when zero)."""
    n = float(np.linalg.norm(w))
    return w / n if n > 0 else w


@dataclass
class IterationResult:
    """One IRL iteration (one evaluated policy).

    Attributes
    ----------
    iteration : int
        1-based number of the evaluated policy.
    t : float
        ‖μ_E − μ̄‖₂ after this policy.
    weights : ndarray
        Unit-norm weights this iteration's policy was planned with.
    converged : bool
        Whether t ≤ ε.
    reproduces_demo : bool
        Whether this iteration's greedy rollout is exactly a demonstrated trajectory.
    moves : int
        Moves executed in this iteration's rollout.
    env_steps : int
        Environment steps of this iteration (solver + rollout).
    watched : int
        Moves of this iteration shown to the person (all of ``moves`` here; the online
        learner shows only what it still needs to learn, see :mod:`agent.online`).
    kind : str
        Why the watched moves were chosen: ``policy`` (the greedy rollout), ``expert``,
        ``retest`` or ``free`` (nothing shown), see :mod:`agent.online`.
    start_state : int or None
        Cell the display places the agent on before the first watched move (not a move).
    sensitivity, specificity : float or None
        The online learner's estimate of its decoder after this iteration (``None``
        elsewhere).
    demo_error_share : float or None
        The online learner's estimate of the share of demonstrated pairs the person sees as
        errors, after this iteration (its pooled label prior; ``None`` elsewhere).
    """

    iteration: int
    t: float
    weights: np.ndarray
    converged: bool
    reproduces_demo: bool
    moves: int
    env_steps: int
    watched: int = 0
    kind: str = "policy"
    start_state: int | None = None
    sensitivity: float | None = None
    specificity: float | None = None
    demo_error_share: float | None = None


class IRLLoop:
    """Step-wise apprenticeship learning with a pluggable solver and ErrP feature.

    Parameters
    ----------
    world : GridWorld
    demonstrations : Demonstration or sequence of Demonstration
    rng : numpy.random.Generator
        Draws the initial policy's weights and breaks ties.
    use_errp : bool
        Whether the ErrP feature is part of φ (26-vector) or not (25-vector).
    errp_feature : ErrPFeature, optional
        Noise handling; defaults to :class:`NaiveErrPFeature` (the report's bit).
    solver : Solver, optional
        Inner solver; defaults to :class:`ValueIterationSolver`.
    query : callable, optional
        ``query(state, action) -> ErrP feature value`` for model-free solvers (set by
        :func:`run_irl`).
    algorithm : {"projection", "max-margin"}
    gamma : float
    epsilon : float
        Converged when t ≤ ε.
    max_iterations : int
        Evaluated policies at most.
    max_rollout_moves : int
        Length cap of a rollout (a policy that never takes ``final``).
    move_ids : iterator of int, optional
        Source of move ids (shared with a model-free solver's queries); ``count(1)`` default.
    fmap : FeatureMap or StateActionFeatures, optional
        Feature map (its ``use_errp`` must match); the report's :class:`FeatureMap` default.
    """

    #: Why the loop stopped; ``None`` here, where convergence and the iteration cap are the only
    #: stops (the online learner's stop rules set it, :attr:`agent.online.OnlineIRL.stop_reason`).
    stop_reason: str | None = None

    def __init__(
        self,
        world: GridWorld,
        demonstrations: Demonstration | Sequence[Demonstration],
        *,
        rng: np.random.Generator,
        use_errp: bool = True,
        errp_feature: ErrPFeature | None = None,
        solver: Solver | None = None,
        query: Callable[[int, int], float] | None = None,
        algorithm: str = "projection",
        gamma: float = 0.9,
        epsilon: float = 0.05,
        max_iterations: int = 1000,
        max_rollout_moves: int = 50,
        move_ids: Iterator[int] | None = None,
        fmap: FeatureMap | StateActionFeatures | None = None,
    ) -> None:
        if not 0.0 < gamma < 1.0:
            raise AgentInputError(f"gamma {gamma} is not in (0, 1)")
        if epsilon <= 0:
            raise AgentInputError(f"epsilon {epsilon} must be positive")
        if max_iterations < 1 or max_rollout_moves < 1:
            raise AgentInputError("max_iterations and max_rollout_moves must be at least 1")
        if not isinstance(rng, np.random.Generator):
            raise AgentInputError("rng must be a numpy.random.Generator")
        self.world = world
        self.demonstrations = (
            (demonstrations,)
            if isinstance(demonstrations, Demonstration)
            else tuple(demonstrations)
        )
        self.rng = rng
        self.fmap = fmap if fmap is not None else FeatureMap(world, use_errp=use_errp)
        self.errp_feature = (
            (errp_feature or NaiveErrPFeature(world.n_states, world.n_actions))
            if use_errp
            else None
        )
        self.solver = solver or ValueIterationSolver()
        self.query = query
        self.algorithm = algorithm
        self.gamma = float(gamma)
        self.epsilon = float(epsilon)
        self.max_iterations = int(max_iterations)
        self.max_rollout_moves = int(max_rollout_moves)
        self.mu_expert = expert_feature_expectations(self.demonstrations, self.fmap, gamma)
        self.updater = make_updater(algorithm, self.mu_expert)
        self._demo_paths = {tuple(d.pairs) for d in self.demonstrations}

        self.iteration = 0
        self.converged = False
        self.t_history: list[float] = []
        self.env_steps = 0
        self.watched_moves = 0
        self.undecoded_moves = 0
        self.results: list[IterationResult] = []
        self._move_ids = move_ids if move_ids is not None else itertools.count(1)
        self._rollout: list[tuple[int, int]] | None = None
        self._evaluated: list[tuple[int, int]] = []
        self._values: list[float | None] = []
        self._iter_steps = 0
        # Abbeel & Ng start from an arbitrary policy: here greedy for random weights.
        self.weights = normalized(rng.normal(size=self.fmap.n_features))
        self._plan()

    # --- properties --------------------------------------------------------------------
    @property
    def feature_names(self) -> tuple[str, ...]:
        """Names of the features, in weight order."""
        return self.fmap.names

    @property
    def done(self) -> bool:
        """Converged or out of iterations."""
        return self.converged or self.iteration >= self.max_iterations

    @property
    def final_path(self) -> list[tuple[int, int]]:
        """The rollout of the last evaluated policy (empty before the first evaluation)."""
        return list(self._evaluated)

    def next_move_id(self) -> int:
        """A fresh move id (unique within this loop)."""
        return next(self._move_ids)

    # --- the step-wise API -------------------------------------------------------------
    def _plan(self) -> None:
        w = self.weights
        nb = self.fmap.n_base
        problem = PlanningProblem(
            world=self.world,
            base_reward=self.fmap.base_reward(w[:nb]),
            gamma=self.gamma,
            errp_weight=float(w[nb]) if self.fmap.use_errp else 0.0,
            errp=self.errp_feature,
            query=self.query,
        )
        result = self.solver.solve(problem, self.rng)
        self.policy = result.policy
        self._iter_steps = result.env_steps
        self._rollout = None

    def plan_rollout(self) -> list[tuple[int, int]]:
        """The (state, action) moves to execute this iteration.

        The current greedy policy from the start state, ending with ``final`` or after
        ``max_rollout_moves`` moves. Calling it again in the same iteration returns the
        same moves.
        """
        if self.done:
            raise RuntimeError("the IRL loop is finished (converged or out of iterations)")
        if self._rollout is None:
            self._rollout = self.world.rollout(self.policy, self.max_rollout_moves)
            self._values = [None] * len(self._rollout)
            self._observed = 0
        return list(self._rollout)

    def observe(self, state: int, action: int, p_error: float | None) -> None:
        """Record the decoded P(error) of an executed move (``None`` or NaN: undecodable).

        Moves are expected in rollout order; a move not in the rollout still updates the
        ErrP feature's memory.
        """
        if self._rollout is None:
            self.plan_rollout()
        if p_error is not None and math.isnan(p_error):
            p_error = None  # the ErrP stream marks undecodable moves with NaN
        self.watched_moves += 1
        self.env_steps += 1
        if p_error is None and self.errp_feature is not None:
            self.undecoded_moves += 1
        value = (
            self.errp_feature.observe(state, action, p_error)
            if self.errp_feature is not None
            else 0.0
        )
        k = self._observed
        if k < len(self._rollout) and self._rollout[k] == (state, action):
            self._values[k] = value
            self._observed += 1

    def end_iteration(self) -> IterationResult:
        """Evaluate this iteration's rollout, update μ̄ and t, and plan the next policy."""
        moves = self.plan_rollout()
        values = None
        if self.errp_feature is not None:
            values = np.array(
                [
                    v if v is not None else self.errp_feature.value(s, a)
                    for (s, a), v in zip(moves, self._values, strict=True)
                ]
            )
        mu = self.fmap.expectations(moves, values, self.gamma)
        t, w_next = self.updater.add(mu)
        self.converged = t <= self.epsilon
        steps = self._iter_steps + self._observed
        self.env_steps += self._iter_steps
        self._evaluated = moves
        result = self._record(moves, t, steps, self._observed, "policy", moves[0][0])
        if not self.done:
            self.weights = normalized(w_next)
            self._plan()
        return result

    def _record(
        self,
        moves: list[tuple[int, int]],
        t: float,
        env_steps: int,
        watched: int,
        kind: str,
        start_state: int | None,
    ) -> IterationResult:
        """Count one evaluated policy and keep its :class:`IterationResult`."""
        self.iteration += 1
        self.t_history.append(t)
        result = IterationResult(
            iteration=self.iteration,
            t=t,
            weights=self.weights.copy(),
            converged=self.converged,
            reproduces_demo=tuple(moves) in self._demo_paths,
            moves=len(moves),
            env_steps=env_steps,
            watched=watched,
            kind=kind,
            start_state=start_state,
        )
        self.results.append(result)
        return result


@dataclass
class IRLRunRecord:
    """Summary of one IRL run.

    Attributes
    ----------
    converged : bool
    iterations : int
        Evaluated policies.
    env_steps : int
        Every environment step: solver steps plus executed rollout moves.
    watched_moves : int
        Executed rollout moves only (what a person would watch and be decoded on).
    undecoded_moves : int
    t_history : list of float
    weights : ndarray
        Unit-norm weights of the last evaluated policy.
    feature_names : tuple of str
    reproduces_demo : bool
        Whether the last evaluated policy's rollout is a demonstrated trajectory.
    """

    converged: bool
    iterations: int
    env_steps: int
    watched_moves: int
    undecoded_moves: int
    t_history: list[float]
    weights: np.ndarray
    feature_names: tuple[str, ...]
    reproduces_demo: bool
    extra: dict = field(default_factory=dict)


def drive(loop: IRLLoop, source: ErrPSource | None) -> IRLRunRecord:
    """Run ``loop`` to the end, decoding every executed move with ``source``.

    With ``source=None`` (no ErrP feature) moves are executed without decoding.
    """
    nxt = loop.world.next_state
    last: IterationResult | None = None
    while not loop.done:
        for s, a in loop.plan_rollout():
            p = None
            if source is not None:
                p = source.p_error(Move(loop.next_move_id(), s, a, int(nxt[s, a])))
            loop.observe(s, a, p)
        last = loop.end_iteration()
    assert last is not None
    return IRLRunRecord(
        converged=loop.converged,
        iterations=loop.iteration,
        env_steps=loop.env_steps,
        watched_moves=loop.watched_moves,
        undecoded_moves=loop.undecoded_moves,
        t_history=list(loop.t_history),
        weights=last.weights,
        feature_names=loop.feature_names,
        reproduces_demo=last.reproduces_demo,
    )


def run_irl(
    world: GridWorld,
    demonstrations: Demonstration | Sequence[Demonstration],
    source: ErrPSource | None,
    *,
    rng: np.random.Generator,
    solver: Solver | None = None,
    errp_feature: ErrPFeature | None = None,
    **loop_kwargs,
) -> IRLRunRecord:
    """One complete IRL run; ``source=None`` runs the report's no-ErrP baseline (25 features).

    Model-free solvers execute their steps through ``source`` too (each step is decoded and
    passed through ``errp_feature``, as in the report's Q-learning with the ErrP bit).
    """
    use_errp = source is not None
    feature = errp_feature
    if use_errp and feature is None:
        feature = NaiveErrPFeature(world.n_states, world.n_actions)
    ids = itertools.count(1)
    nxt = world.next_state

    def query(s: int, a: int) -> float:
        return feature.observe(s, a, source.p_error(Move(next(ids), s, a, int(nxt[s, a]))))

    solver = solver or ValueIterationSolver()
    needs_query = solver.model_free and use_errp
    loop = IRLLoop(
        world,
        demonstrations,
        rng=rng,
        use_errp=use_errp,
        errp_feature=feature,
        solver=solver,
        query=query if needs_query else None,
        move_ids=ids,
        **loop_kwargs,
    )
    return drive(loop, source)
