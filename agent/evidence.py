"""Evidence memory: P(error | every decoding of a pair), from the decoder's confusion model.

The default :class:`~agent.errp_feature.ErrPFeature` of the online learner. Per (state,
action) it keeps the log-odds of "this move is an error": the prior's log-odds plus one
log-likelihood ratio per decoding (:meth:`agent.decoder_belief.DecoderBelief.evidence`).
Unlike a vote, a single false alarm on a pair that was quiet five times barely moves it,
and the posterior says how sure the agent is — which decides what is worth showing again.

Feature value rule (what the IRL sees)
--------------------------------------
With P the posterior of a pair: **0** when P < ``accept`` (confidently correct), **1** when
P > ``reject`` (decided error), **P itself** in between (doubtful, including never-decoded
pairs at the prior). The rounding at the two ends matters: μ_E's ErrP entry is 0, and a
posterior of, say, 0.03 on every demonstrated pair would keep t = ‖μ_E − μ̄‖ from ever
reaching ε although the agent is sure.

Estimated accuracy
------------------
Repeated decodings of the same pair should agree as often as the believed decoder makes
them agree (a² + (1 − a)² for accuracy a). From the pairs decoded more than once the memory
estimates, by maximum likelihood, how far the decoder really is from chance
(:meth:`EvidenceMemory.estimated_shrink`); when that is less than the belief says, the
sensitivity and specificity are shrunk toward 0.5 by that factor and every posterior is
recomputed (:meth:`EvidenceMemory.refresh_belief`). It is never raised above the belief.
"""

from __future__ import annotations

import math

import numpy as np

from agent.decoder_belief import DecoderBelief
from agent.errors import AgentInputError
from agent.errp_feature import check_probability

#: Grids of the decoder re-estimate: shrink toward chance, share of error pairs.
SHRINK_GRID = np.linspace(0.05, 1.0, 39)
MIX_GRID = np.linspace(0.05, 0.95, 19)
#: Half the 95 % quantile of χ² with one degree of freedom.
LR_THRESHOLD = 1.92


def logit(p: float) -> float:
    """log(p / (1 − p))."""
    return math.log(p / (1.0 - p))


class EvidenceMemory:
    """Per-pair posterior P(error) accumulated in log-odds.

    Parameters
    ----------
    n_states, n_actions : int
    belief : DecoderBelief
        What the agent is told about its decoder.
    prior : float
        P(error) of a pair never decoded, in (0, 1).
    accept : float
        Below this posterior a pair is confidently correct (feature value 0, not re-shown,
        and the stop rule's level).
    reject : float
        Above this posterior a pair is a decided error (feature value 1).
    estimate_accuracy : bool
        Lower the belief when the agreement of repeated decodings says the decoder is worse.
    min_repeated_pairs : int
        Pairs decoded at least twice needed before the decoder is re-estimated.

    Attributes
    ----------
    counts : ndarray of shape (n_states, n_actions)
        Decodings per pair (undecodable moves are not counted).
    alarms : ndarray of shape (n_states, n_actions)
        Decodings at or above the decision threshold.
    effective_belief : DecoderBelief
        The belief in use (``belief``, or shrunk after the agreement check).
    """

    def __init__(
        self,
        n_states: int,
        n_actions: int,
        belief: DecoderBelief,
        *,
        prior: float = 0.5,
        accept: float = 0.05,
        reject: float = 0.6,
        estimate_accuracy: bool = True,
        min_repeated_pairs: int = 40,
    ) -> None:
        if not 0.0 < prior < 1.0:
            raise AgentInputError(f"prior {prior} must be in (0, 1)")
        if not 0.0 < accept < prior < reject < 1.0:
            raise AgentInputError(
                f"thresholds must satisfy 0 < accept ({accept}) < prior ({prior}) < "
                f"reject ({reject}) < 1"
            )
        self.belief = belief
        self.effective_belief = belief
        self.prior = float(prior)
        self.accept = float(accept)
        self.reject = float(reject)
        self.estimate_accuracy = bool(estimate_accuracy)
        self.min_repeated_pairs = int(min_repeated_pairs)
        self.counts = np.zeros((n_states, n_actions), dtype=np.int64)
        self.alarms = np.zeros((n_states, n_actions), dtype=np.int64)
        self._decodings: dict[tuple[int, int], list[float]] = {}
        self._log_odds = np.full((n_states, n_actions), logit(self.prior))

    # --- updates --------------------------------------------------------------------------
    def observe(self, state: int, action: int, p_error: float | None) -> float:
        """:class:`~agent.errp_feature.ErrPFeature`: add one decoding, return the value.

        ``None`` (undecodable) adds nothing.
        """
        if p_error is not None:
            p = check_probability(p_error)
            self._decodings.setdefault((state, action), []).append(p)
            self.counts[state, action] += 1
            self.alarms[state, action] += p >= self.belief.threshold
            self._log_odds[state, action] += self.effective_belief.evidence(p)
        return self.value(state, action)

    def refresh_belief(self) -> bool:
        """Re-estimate the decoder from the repeated decodings (never above the belief).

        Returns whether the effective belief changed (then every posterior is recomputed).
        """
        if not self.estimate_accuracy:
            return False
        factor = self.estimated_shrink()
        new = self.belief.shrunk(factor) if factor < 1.0 else self.belief
        if (
            abs(new.sensitivity - self.effective_belief.sensitivity) < 0.005
            and abs(new.specificity - self.effective_belief.specificity) < 0.005
        ):
            return False
        self.effective_belief = new
        base = logit(self.prior)
        self._log_odds[:] = base
        for (s, a), ps in self._decodings.items():
            self._log_odds[s, a] = base + sum(new.evidence(p) for p in ps)
        return True

    def estimated_shrink(self) -> float:
        """Maximum-likelihood factor f ≤ 1 by which the decoder is closer to chance.

        Each decoded pair is a mixture: error with probability π (decodings alarm with
        probability sens_f = ½ + f (sens − ½)) or correct (alarm with 1 − spec_f). The
        marginal likelihood of every pair's (decodings, alarms) is maximised over f and π on
        a grid. Likelihood inference stays valid although the learner decides from the
        decodings which pairs to show again (the design is ignorable); the raw agreement of
        repeated decodings is not — pairs are re-shown *because* their first decoding
        disagreed with the rest, which biases it toward a worse decoder. The belief is kept
        (factor 1) unless a likelihood-ratio test rejects it at 5 %.
        """
        n = self.counts
        repeated = int((n >= 2).sum())
        if repeated < self.min_repeated_pairs:
            return 1.0
        seen = n > 0
        groups, weight = np.unique(
            np.stack([n[seen], self.alarms[seen]], axis=1), axis=0, return_counts=True
        )
        nn, kk = groups[:, 0][None, None, :], groups[:, 1][None, None, :]
        b = self.belief
        f = SHRINK_GRID[:, None, None]
        pi = MIX_GRID[None, :, None]
        sens = np.minimum(0.5 + f * (b.sensitivity - 0.5), 1 - 1e-9)
        spec = np.minimum(0.5 + f * (b.specificity - 0.5), 1 - 1e-9)
        log_err = kk * np.log(sens) + (nn - kk) * np.log1p(-sens)
        log_cor = kk * np.log1p(-spec) + (nn - kk) * np.log(spec)
        ll = np.logaddexp(np.log(pi) + log_err, np.log1p(-pi) + log_cor) @ weight
        i, _ = np.unravel_index(int(np.argmax(ll)), ll.shape)
        # Keep the belief unless the data reject it (likelihood-ratio test, 5 %): a small
        # sample's maximum wanders below the truth and would only cost watched moves.
        if float(ll.max() - ll[-1].max()) < LR_THRESHOLD:
            return 1.0
        return float(SHRINK_GRID[i])

    # --- reading --------------------------------------------------------------------------
    def log_odds(self) -> np.ndarray:
        """Log-odds of error per pair (a copy)."""
        return self._log_odds.copy()

    def log_odds_of(self, state: int, action: int) -> float:
        """Log-odds of error of one pair."""
        return float(self._log_odds[state, action])

    def posterior(self) -> np.ndarray:
        """P(error | decodings) per pair, shape (n_states, n_actions)."""
        return 1.0 / (1.0 + np.exp(-self._log_odds))

    def posterior_of(self, state: int, action: int) -> float:
        """P(error | decodings) of one pair."""
        return 1.0 / (1.0 + math.exp(-float(self._log_odds[state, action])))

    def _rule(self, p: np.ndarray | float):
        return np.where(p < self.accept, 0.0, np.where(p > self.reject, 1.0, p))

    def table(self) -> np.ndarray:
        """:class:`~agent.errp_feature.ErrPFeature`: feature value per pair (module rule)."""
        return self._rule(self.posterior())

    def value(self, state: int, action: int) -> float:
        """Feature value of one pair."""
        return float(self._rule(self.posterior_of(state, action)))

    def is_accepted(self, state: int, action: int) -> bool:
        """Whether the pair is confidently correct (posterior below ``accept``)."""
        return self.posterior_of(state, action) < self.accept

    def is_doubtful(self, state: int, action: int) -> bool:
        """Whether the posterior is between ``accept`` and ``reject`` (worth showing)."""
        return self.accept <= self.posterior_of(state, action) <= self.reject
