"""The IRL settings: one dataclass, each default written here once.

Embedded by the experiment configuration (:class:`agent.experiment.ExperimentConfig`, behind
``errp-irl simulate``) and by the session configuration (``[irl]`` of a session's TOML file,
:class:`app.config.SessionConfig`); :class:`agent.online.OnlineIRL` takes its defaults from
here too. Whoever reads a setting reads it from an :class:`IRLSettings`, never from a second
copy of its default.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import StrEnum

from agent.errors import AgentInputError

__all__ = ["ALGORITHMS", "DEFAULT_THRESHOLD", "IRLSettings", "StopReason"]

class StopReason(StrEnum):
    """Why the online learner stopped (:attr:`agent.online.OnlineIRL.stop_reason`)."""

    CONVERGED = "converged"  # t <= epsilon on the expert path, every pair confidently correct
    STALLED = "stalled"  # path and t unchanged, re-tests spent
    BUDGET = "budget"  # watched_budget watched moves
    ITERATIONS = "iterations"  # max_iterations evaluated policies
    CHANCE = "chance"  # the session's own estimate: the decoder carries no evidence


#: The IRL algorithms (Abbeel & Ng 2004), as :func:`agent.irl.make_updater` names them.
ALGORITHMS = ("projection", "max-margin")

#: Decision threshold on P(error) when no calibrated decoder states one (chance).
DEFAULT_THRESHOLD = 0.5


@dataclass(frozen=True)
class IRLSettings:
    """How the (online) apprenticeship learner runs.

    Parameters
    ----------
    algorithm : {"projection", "max-margin"}
        Abbeel & Ng's two IRL algorithms (:data:`ALGORITHMS`).
    gamma : float
        Discount, in (0, 1).
    epsilon : float
        The learner stops when the margin ``t = ||mu_E - mu||`` is at most this (> 0). 0.05
        is the value the published tables of ``errp-irl simulate`` were measured with.
    max_iterations : int
        Evaluated policies at most (``--task rl``: episodes).
    max_rollout_moves : int or None
        Moves of one rollout at most; ``None``: the task's rule (the online learner and the
        session: the demonstration's length + 5, :func:`agent.online.rollout_cap`).
    watched_budget : int
        Watched moves at most (the online learner; a session then ends with ``budget``).
    prior : float
        P(error) assumed for a state-action never observed, in (0, 1).
    rate_probes : bool
        The online learner may add one move off the demonstration to a watched rollout for
        what it tells about the decoder's rates (:mod:`agent.rate_probes`).
    """

    algorithm: str = "projection"
    gamma: float = 0.9
    epsilon: float = 0.05
    max_iterations: int = 1000
    max_rollout_moves: int | None = None
    watched_budget: int = 1500
    prior: float = 0.5
    rate_probes: bool = False

    def __post_init__(self) -> None:
        problem = self.problem()
        if problem is not None:
            raise AgentInputError(problem)

    def problem(self) -> str | None:
        """The first setting out of its range, as one line (``None``: all fine)."""
        if self.algorithm not in ALGORITHMS:
            return f"algorithm {self.algorithm!r} is not one of {', '.join(ALGORITHMS)}"
        if not 0 < self.gamma < 1:
            return f"gamma must be in (0, 1), got {self.gamma}"
        if not self.epsilon > 0:
            return f"epsilon must be > 0, got {self.epsilon}"
        if self.max_iterations < 1:
            return f"max_iterations must be at least 1, got {self.max_iterations}"
        if self.max_rollout_moves is not None and self.max_rollout_moves < 1:
            return f"max_rollout_moves must be at least 1 (or unset), got {self.max_rollout_moves}"
        if self.watched_budget < 1:
            return f"watched_budget must be at least 1, got {self.watched_budget}"
        if not 0 < self.prior < 1:
            return f"prior must be in (0, 1), got {self.prior}"
        if not isinstance(self.rate_probes, bool):
            return f"rate_probes must be true or false, got {self.rate_probes!r}"
        return None


#: The defaults, for signatures that take single settings (``OnlineIRL(gamma=...)``).
DEFAULTS = IRLSettings()
