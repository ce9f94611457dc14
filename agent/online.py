"""Step-wise online IRL that a person can watch (no threads, no simulated ErrPs).

Each IRL iteration executes the current greedy policy once, as a rollout from the start
state; every executed move is shown to the person and gets a decoded P(error) (or ``None``
when it could not be decoded). The inner solver is value iteration on the known transition
table, planning on an :class:`ErrPMemory` of the decoded probabilities per (state, action):
pairs never watched get the memory's prior. No ErrP is ever invented for a simulated step,
so the number of watched moves is the whole cost to the person.

Typical use by a closed-loop session::

    irl = OnlineIRL(world, [demo], rng=np.random.default_rng(seed))
    while not irl.done:
        for state, action in irl.plan_rollout():
            ...show the move, send its marker, wait for its decoded P(error)...
            irl.observe(state, action, p_error)      # p_error may be None
        result = irl.end_iteration()                  # IterationResult for the GUI

:func:`run_online` does the same with any :class:`~agent.errp_source.ErrPSource`.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from agent.demonstrations import Demonstration
from agent.errp_feature import ErrPFeature, ErrPMemory, MajorityErrPFeature
from agent.errp_source import ErrPSource
from agent.gridworld import GridWorld
from agent.irl import IRLLoop, IterationResult, drive
from agent.value_iteration import ValueIterationSolver

__all__ = [
    "ErrPMemory",
    "IterationResult",
    "MajorityErrPFeature",
    "OnlineIRL",
    "OnlineRunResult",
    "run_online",
]


class OnlineIRL(IRLLoop):
    """Online apprenticeship learning on a memory of decoded ErrPs.

    Parameters
    ----------
    world : GridWorld
    demonstrations : Demonstration or sequence of Demonstration
    gamma : float
    epsilon : float
        Converged when t = ‖μ_E − μ̄‖₂ ≤ ε.
    max_iterations : int
        Rollouts (IRL iterations) at most.
    max_rollout_moves : int
        Moves per rollout at most (a policy that does not take ``final`` is cut there).
    memory : ErrPFeature, optional
        Where decoded P(error)s go. By default a :class:`MajorityErrPFeature` (an
        :class:`ErrPMemory` whose feature value is the majority vote of a pair's decodings,
        prior ``prior`` when unseen): with a plain running mean, a decoder's false-alarm
        rate stays in μ(π)'s ErrP entry and t never reaches ε (measured: no run converges
        at 90 % accuracy). Pass ``ErrPMemory(...)`` for the plain mean, or any
        :class:`~agent.errp_feature.ErrPFeature` (e.g. a noise-robust one).
    prior : float
        Prior of the default memory for pairs never decoded.
    algorithm : {"projection", "max-margin"}
    rng : numpy.random.Generator
        Initial policy and tie-breaking.

    Attributes
    ----------
    converged : bool
    iteration : int
        Completed iterations.
    t_history : list of float
    weights : ndarray
        Unit-norm weights of the policy being executed.
    feature_names : tuple of str
    memory : ErrPFeature
    watched_moves, undecoded_moves : int
    """

    def __init__(
        self,
        world: GridWorld,
        demonstrations: Demonstration | Sequence[Demonstration],
        *,
        gamma: float = 0.9,
        epsilon: float = 0.05,
        max_iterations: int = 200,
        max_rollout_moves: int = 30,
        memory: ErrPFeature | None = None,
        prior: float = 0.5,
        algorithm: str = "projection",
        rng: np.random.Generator,
    ) -> None:
        self.memory = (
            memory
            if memory is not None
            else MajorityErrPFeature(world.n_states, world.n_actions, prior=prior)
        )
        super().__init__(
            world,
            demonstrations,
            rng=rng,
            use_errp=True,
            errp_feature=self.memory,
            solver=ValueIterationSolver(),
            query=None,
            algorithm=algorithm,
            gamma=gamma,
            epsilon=epsilon,
            max_iterations=max_iterations,
            max_rollout_moves=max_rollout_moves,
        )


@dataclass
class OnlineRunResult:
    """Outcome of :func:`run_online`.

    Attributes
    ----------
    converged : bool
    iterations : int
    watched_moves : int
        Moves executed and decoded (the person's cost).
    undecoded_moves : int
        Moves whose P(error) was ``None``.
    t_history : list of float
    weights : ndarray
        Unit-norm weights of the last executed policy.
    reproduces_demo : bool
        Whether the last rollout was exactly a demonstrated trajectory.
    iteration_results : list of IterationResult
    """

    converged: bool
    iterations: int
    watched_moves: int
    undecoded_moves: int
    t_history: list[float]
    weights: np.ndarray
    reproduces_demo: bool
    iteration_results: list[IterationResult]


def run_online(
    irl: OnlineIRL, source: ErrPSource, world: GridWorld | None = None
) -> OnlineRunResult:
    """Drive ``irl`` to the end, decoding every executed move with ``source``.

    ``world`` defaults to ``irl.world`` (accepted for symmetry with the session code).
    """
    if world is not None and world != irl.world:
        raise ValueError("world differs from the world the OnlineIRL was built on")
    record = drive(irl, source)
    return OnlineRunResult(
        converged=record.converged,
        iterations=record.iterations,
        watched_moves=record.watched_moves,
        undecoded_moves=record.undecoded_moves,
        t_history=record.t_history,
        weights=record.weights,
        reproduces_demo=record.reproduces_demo,
        iteration_results=list(irl.results),
    )
