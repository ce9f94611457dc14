"""One simulated run on any world with any IRL method (``simulate --world/--solver/--algorithm``).

:func:`agent.experiment.run_one` hands a run here whenever it leaves the report's own set-up
(another world, a MaxEnt algorithm or an approximate solver); the report's tables keep their
code path. Methods:

* ``projection`` / ``max-margin`` (Abbeel & Ng) with an inner solver: ``value-iteration``
  (tabular), ``qlearning`` (tabular, model-free), ``fitted-q`` or ``lspi`` (linear
  approximations over an RBF basis, :mod:`agent.approx_solvers`), ``mlp-q`` (neural fitted
  Q, :mod:`agent.neural_solver`, needs the ``deep`` extra);
* ``maxent`` (linear reward) and ``deep-maxent`` (MLP reward), :mod:`agent.maxent`.

Every method runs with and without the ErrP feature under the same simulated decoders; the
``online`` task gives the learner the evidence memory (posterior per pair) instead of the
report's naive bit. A run *succeeds* when its final greedy rollout does the world's task
(:meth:`agent.worlds.WorldSpec.is_success`: the demonstration itself, or — for one that
crosses itself — the demonstration with its loop cut out, which is all a stationary policy
can follow; the reaching task: every move correct, ``final`` at the target).
"""

from __future__ import annotations

import dataclasses
import functools
import itertools
import zlib
from typing import TYPE_CHECKING

import numpy as np

from agent.decoder_belief import DecoderBelief
from agent.demonstrations import loop_erased
from agent.errors import AgentInputError
from agent.errp_feature import ErrPMemory, MajorityErrPFeature, NaiveErrPFeature
from agent.errp_source import Move
from agent.irl import IRLLoop, drive
from agent.worlds import WorldSpec, load_world

if TYPE_CHECKING:
    from agent.experiment import ExperimentConfig

MAXENT_ALGORITHMS = ("maxent", "deep-maxent")
APPROX_SOLVERS = ("fitted-q", "lspi", "mlp-q")
#: Adam step sizes of the MaxEnt rewards (chosen on the report's trajectories 1 and 3).
MAXENT_LR = {"maxent": 1.0, "deep-maxent": 0.1}


@functools.lru_cache(maxsize=8)
def cached_world(name: str) -> WorldSpec:
    """:func:`agent.worlds.load_world`, once per process (the large worlds take a moment)."""
    return load_world(name)


def needs_world_runs(config: ExperimentConfig) -> bool:
    """Whether a run leaves the report's own code path."""
    return (
        config.world != "report"
        or config.algorithm in MAXENT_ALGORITHMS
        or config.solver in APPROX_SOLVERS
        or config.features is not None
    )


def make_solver(name: str, spec: WorldSpec, qlearning_patience: int = 20):
    """The inner solver ``name`` for ``spec`` (approximate ones on the world's RBF basis)."""
    from agent.approx_solvers import LinearFittedQSolver, LSPISolver
    from agent.qlearning import QLearningSolver
    from agent.value_iteration import ValueIterationSolver

    basis = spec.state_basis()[0] if spec.state_basis is not None else None
    if name == "value-iteration":
        return ValueIterationSolver(max_sweeps=20000)
    if name == "qlearning":
        return QLearningSolver(patience=qlearning_patience)
    if name == "fitted-q":
        return LinearFittedQSolver(basis=basis, spacing=spec.rbf_spacing)
    if name == "lspi":
        return LSPISolver(basis=basis, spacing=spec.rbf_spacing)
    if name == "mlp-q":
        from agent.neural_solver import MLPQSolver

        return MLPQSolver()
    raise AgentInputError(f"solver {name!r} is unknown")


class SaturatingFeature:
    """An ErrP feature that ignores decodings of pairs whose log-odds are already beyond ±50.

    A policy that loops shows the same pairs hundreds of times in one rollout; past this
    level (posterior within 1e-22 of 0 or 1) more decodings change nothing, and the evidence
    memory's posterior would overflow a float.
    """

    LIMIT = 50.0

    def __init__(self, memory) -> None:
        self.memory = memory

    def observe(self, state: int, action: int, p_error: float | None) -> float:
        """Forward the decoding unless the pair is saturated; return its feature value."""
        if abs(self.memory.log_odds_of(state, action)) > self.LIMIT:
            return self.memory.value(state, action)
        return self.memory.observe(state, action, p_error)

    def table(self):
        """The memory's planning table."""
        return self.memory.table()

    def value(self, state: int, action: int) -> float:
        """The memory's value of one pair."""
        return self.memory.value(state, action)

    @property
    def settles_pairs(self) -> bool:
        """Whether the memory settles pairs (:attr:`.ErrPFeature.settles_pairs`)."""
        return self.memory.settles_pairs

    def is_accepted(self, state: int, action: int) -> bool:
        """Whether the memory holds the pair confidently correct."""
        return self.memory.is_accepted(state, action)


def _errp_feature(config, cond, spec: WorldSpec):
    n_s, n_a = spec.world.n_states, spec.world.n_actions
    if config.task == "online" or config.errp_feature == "evidence":
        from agent.evidence import EvidenceMemory

        belief = config.belief or DecoderBelief(cond.sensitivity, cond.specificity)
        return SaturatingFeature(EvidenceMemory(n_s, n_a, belief))
    if config.errp_feature == "mean":
        return ErrPMemory(n_s, n_a, prior=0.5)
    if config.errp_feature == "vote":
        return MajorityErrPFeature(n_s, n_a, prior=0.5)
    return NaiveErrPFeature(n_s, n_a)


def world_run_seeds(config, cond, run: int) -> np.random.SeedSequence:
    """Seed sequence of one run, keyed by everything that defines its condition."""
    label = "none" if cond is None else cond.label
    key = f"{config.world}|{config.task}|{config.trajectory}|{config.algorithm}|" \
          f"{config.solver}|{label}"
    return np.random.SeedSequence([config.seed, zlib.crc32(key.encode()), run])


def run_world_one(config, cond, run: int) -> dict:
    """One run on ``config.world`` with ``config.algorithm``; a JSON-ready record.

    Keys as :func:`agent.experiment.run_one`'s plus ``follows_reachable`` (the run did the
    task, see the module docstring), ``demo_prefix`` (share of the target path the final
    rollout follows before it first leaves it), ``world`` and ``method``.
    """
    if config.demo_corruption > 0 or config.intended_path is not None:
        raise AgentInputError(
            "--demo-corruption and --intended work with the report's projection/max-margin "
            "runs on its own grid: drop them, or --world/--algorithm/--solver"
        )
    spec = cached_world(config.world)
    if config.trajectories_path is not None and spec.is_report:
        from agent.demonstrations import load_demonstrations

        demos = load_demonstrations(spec.world, config.trajectories_path)
        spec = dataclasses.replace(spec, demonstrations=demos)
    world = spec.world
    demo = spec.demonstration(config.trajectory)
    target = loop_erased(demo, world) if spec.success is None else demo
    agent_ss, source_ss = world_run_seeds(config, cond, run).spawn(2)
    rng = np.random.default_rng(agent_ss)
    use_errp = cond is not None
    source = None
    if use_errp:
        source = spec.make_errp_model(
            [demo],
            sensitivity=cond.sensitivity,
            specificity=cond.specificity,
            rng=np.random.default_rng(source_ss),
        )
    fmap = spec.feature_map(use_errp, config.features)
    feature = _errp_feature(config, cond, spec) if use_errp else None
    cap = config.irl.max_rollout_moves or len(demo.pairs) + 5
    gamma = config.irl.gamma
    if config.algorithm in MAXENT_ALGORITHMS:
        from agent.maxent import MaxEntIRL

        loop = MaxEntIRL(
            world,
            [demo],
            fmap=fmap,
            rng=rng,
            reward="linear" if config.algorithm == "maxent" else "mlp",
            errp_feature=feature,
            gamma=gamma,
            lr=MAXENT_LR[config.algorithm],
            max_iterations=config.irl.max_iterations,
            max_rollout_moves=cap,
            watched_budget=config.irl.watched_budget if config.task == "online" else None,
            is_success=lambda moves: spec.is_success(moves, target),
        )
    elif _uses_online_learner(config, use_errp):
        from agent.online import OnlineIRL

        belief = config.belief or DecoderBelief(cond.sensitivity, cond.specificity)
        loop = OnlineIRL(
            world,
            [demo],
            belief=belief,
            fmap=fmap,
            solver=make_solver(_solver_name(config), spec, config.qlearning_patience),
            algorithm=config.algorithm,
            gamma=gamma,
            epsilon=config.irl.epsilon,
            max_iterations=config.irl.max_iterations,
            max_rollout_moves=cap,
            watched_budget=config.irl.watched_budget,
            rng=rng,
        )
    else:
        solver = make_solver(_solver_name(config), spec, config.qlearning_patience)
        ids = itertools.count(1)
        query = None
        if solver.model_free and use_errp:
            nxt = world.next_state

            def query(s: int, a: int) -> float:
                return feature.observe(s, a, source.p_error(Move(next(ids), s, a, int(nxt[s, a]))))

        loop = IRLLoop(
            world,
            [demo],
            rng=rng,
            use_errp=use_errp,
            errp_feature=feature,
            solver=solver,
            query=query,
            algorithm=config.algorithm,
            gamma=gamma,
            epsilon=config.irl.epsilon,
            max_iterations=config.irl.max_iterations,
            max_rollout_moves=cap,
            move_ids=ids,
            fmap=fmap,
        )
    record = drive(loop, source)
    stop_reason = loop.stop_reason
    mlp = config.algorithm == "deep-maxent"
    final = loop.final_path
    want = list(target.pairs)
    prefix = next((k for k, (a, b) in enumerate(zip(final, want, strict=False)) if a != b),
                  min(len(final), len(want)))
    success = spec.is_success(final, target)
    return {
        "converged": record.converged,
        "iterations": record.iterations,
        "timesteps": record.env_steps,
        "watched_moves": record.watched_moves,
        # A world with its own task (the reach) reproduces its demonstration by doing it.
        "reproduces_demo": success if spec.success is not None
        else tuple(final) == tuple(demo.pairs),
        "follows_intended": success,
        "follows_reachable": success,
        "demo_prefix": prefix / len(want),
        "world": spec.name,
        "method": config.algorithm if config.algorithm in MAXENT_ALGORITHMS
        else f"{config.algorithm}/{config.solver}",
        "stop_reason": None if stop_reason is None else str(stop_reason),
        "t_history": [float(t) for t in record.t_history],
        # An MLP reward has no weight per feature to rank.
        "weights": [] if mlp else [float(w) for w in record.weights],
        "feature_names": [] if mlp else list(record.feature_names),
    }


def _solver_name(config) -> str:
    """The inner solver of a projection/max-margin run: ``--task online`` plans with value
    iteration, as on the report's world (``--solver`` is an ``irl`` flag; its default, the
    report's Q-learning, is not the online task's), unless a model-based one was set."""
    if config.task == "online" and config.solver == "qlearning":
        return "value-iteration"
    return config.solver


def _uses_online_learner(config, use_errp: bool) -> bool:
    """Whether a projection/max-margin run is the active online learner (:mod:`agent.online`):
    ``--task online`` with a decoder and the evidence memory, on a model-based solver — the
    learner ``simulate --task online`` runs on the report's world."""
    return config.task == "online" and use_errp and config.errp_feature in (None, "evidence")

