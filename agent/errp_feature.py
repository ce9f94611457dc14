"""How observed P(error)s become the agent's ErrP feature value (pluggable noise handling).

The IRL loop and both inner solvers never read a decoder directly: every executed move's
decoded P(error) (or ``None`` when it could not be decoded) goes through an
:class:`ErrPFeature`, which returns the feature value of that move and keeps a per
(state, action) table for planning. Two strategies live here:

* :class:`NaiveErrPFeature` — the seed report's bit: the value is the latest observation
  as-is (unseen pairs: no ErrP registered, 0). With a noisy decoder every false alarm or
  miss goes straight into the reward; this is the behaviour the report's tables measure.
* :class:`ErrPMemory` — per (state, action) running mean of decoded probabilities, with a
  prior for unseen pairs; the online IRL plans on it.

A noise-robust strategy (the next issue) only has to implement the same three methods and say
whether it settles pairs (:attr:`ErrPFeature.settles_pairs`, :meth:`ErrPFeature.is_accepted`);
the evidence memory (:class:`agent.evidence.EvidenceMemory`) is the one that does.
"""

from __future__ import annotations

from typing import ClassVar, Protocol, runtime_checkable

import numpy as np

from agent.errors import AgentInputError


@runtime_checkable
class ErrPFeature(Protocol):
    """Turns observed P(error)s into ErrP feature values."""

    @property
    def settles_pairs(self) -> bool:
        """Whether :meth:`is_accepted` can settle a pair (say it is confidently correct, so it
        needs no more watching)."""
        ...

    def observe(self, state: int, action: int, p_error: float | None) -> float:
        """Record one decoded move and return its ErrP feature value in [0, 1]."""
        ...

    def table(self) -> np.ndarray:
        """ErrP feature value per (state, action) for planning, shape (n_states, n_actions)."""
        ...

    def value(self, state: int, action: int) -> float:
        """Current ErrP feature value of one pair."""
        ...

    def is_accepted(self, state: int, action: int) -> bool:
        """Whether the pair is settled as correct (never when :attr:`settles_pairs` is false)."""
        ...


def check_probability(p_error: float) -> float:
    """``p_error`` as a float in [0, 1]; NaN or out of range is a one-line input error."""
    p = float(p_error)
    if not 0.0 <= p <= 1.0:  # also rejects NaN
        raise AgentInputError(f"P(error) {p_error} is not in [0, 1] (use None for undecodable)")
    return p


class NaiveErrPFeature:
    """The report's ErrP bit: the latest observation of a pair, used as-is.

    Parameters
    ----------
    n_states, n_actions : int
    unseen : float
        Value of pairs never observed (0: "no ErrP registered").
    """

    #: The latest observation settles nothing (:attr:`ErrPFeature.settles_pairs`).
    settles_pairs: ClassVar[bool] = False

    def __init__(self, n_states: int, n_actions: int, unseen: float = 0.0) -> None:
        self._table = np.full((n_states, n_actions), check_probability(unseen))

    def observe(self, state: int, action: int, p_error: float | None) -> float:
        """Store and return the observation; ``None`` keeps the previous value."""
        if p_error is None:
            return float(self._table[state, action])
        p = check_probability(p_error)
        self._table[state, action] = p
        return p

    def table(self) -> np.ndarray:
        """Latest observation per pair (a copy)."""
        return self._table.copy()

    def value(self, state: int, action: int) -> float:
        """Latest observation of one pair."""
        return float(self._table[state, action])

    def is_accepted(self, state: int, action: int) -> bool:
        """:class:`ErrPFeature` interface: no pair is ever settled."""
        return False


class ErrPMemory:
    """Per (state, action) memory of decoded P(error)s: running mean, prior when unseen.

    Parameters
    ----------
    n_states, n_actions : int
    prior : float
        Estimate of pairs never decoded.

    Attributes
    ----------
    counts : ndarray of shape (n_states, n_actions)
        Number of decoded observations per pair (``None`` observations are not counted).
    sums : ndarray of shape (n_states, n_actions)
        Sum of the decoded probabilities per pair.
    """

    #: A running mean settles nothing (:attr:`ErrPFeature.settles_pairs`).
    settles_pairs: ClassVar[bool] = False

    def __init__(self, n_states: int, n_actions: int, prior: float = 0.5) -> None:
        self.prior = check_probability(prior)
        self.counts = np.zeros((n_states, n_actions), dtype=np.int64)
        self.sums = np.zeros((n_states, n_actions))

    def update(self, state: int, action: int, p_error: float) -> None:
        """Add one decoded probability for (state, action)."""
        self.sums[state, action] += check_probability(p_error)
        self.counts[state, action] += 1

    def estimate(self) -> np.ndarray:
        """Mean decoded P(error) per pair, the prior where nothing was decoded."""
        est = np.full(self.counts.shape, self.prior)
        seen = self.counts > 0
        est[seen] = self.sums[seen] / self.counts[seen]
        return est

    def value(self, state: int, action: int) -> float:
        """Estimate of one pair."""
        n = self.counts[state, action]
        return float(self.sums[state, action] / n) if n else self.prior

    def observe(self, state: int, action: int, p_error: float | None) -> float:
        """:class:`ErrPFeature` interface: update (unless ``None``) and return the estimate."""
        if p_error is not None:
            self.update(state, action, p_error)
        return self.value(state, action)

    def table(self) -> np.ndarray:
        """:class:`ErrPFeature` interface: same as :meth:`estimate`."""
        return self.estimate()

    def is_accepted(self, state: int, action: int) -> bool:
        """:class:`ErrPFeature` interface: no pair is ever settled."""
        return False


class MajorityErrPFeature(ErrPMemory):
    """:class:`ErrPMemory` whose feature value is the majority vote of its observations.

    A pair counts as an error (1) when its mean decoded P(error) is above ``threshold``, as
    correct (0) when below, and keeps the prior when never decoded or exactly on the
    threshold. Repeated watching of a pair thus removes a decoder's constant false-alarm
    rate from the feature (which otherwise keeps μ(π) away from μ_E, whose ErrP entry is 0);
    a single wrong decoding still counts until the pair is watched again.
    """

    def __init__(
        self, n_states: int, n_actions: int, prior: float = 0.5, threshold: float = 0.5
    ) -> None:
        super().__init__(n_states, n_actions, prior=prior)
        self.threshold = check_probability(threshold)

    def estimate(self) -> np.ndarray:
        """Vote per pair: 1 above the threshold, 0 below, the prior when undecided."""
        mean = super().estimate()
        seen = self.counts > 0
        out = np.full(mean.shape, self.prior)
        out[seen & (mean > self.threshold)] = 1.0
        out[seen & (mean < self.threshold)] = 0.0
        return out

    def value(self, state: int, action: int) -> float:
        """Vote of one pair."""
        n = self.counts[state, action]
        if not n:
            return self.prior
        m = self.sums[state, action] / n
        return 1.0 if m > self.threshold else 0.0 if m < self.threshold else self.prior
