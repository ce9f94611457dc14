"""Evidence memory: P(error | decodings) per pair and the decoder's rates, estimated together.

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

The decoder's operating point, estimated in the session
-------------------------------------------------------
What the agent is told about its decoder (:class:`~agent.decoder_belief.DecoderBelief`, from
the calibration) is a *prior*, not a fact: sensitivity ~ Beta(1 + sens·n_error,
1 + (1 − sens)·n_error), specificity likewise with n_correct. :meth:`EvidenceMemory.refresh_belief`
(every IRL iteration) finds the maximum a posteriori rates by EM over every decoded pair:
each pair is an error or not, with a label prior from the demonstration (``label_prior``:
a demonstrated pair is probably correct, any other probably an error — this is what tells
the two classes apart), its decodings alarm with probability sens or 1 − spec. The E step
gives each pair's responsibility, the M step the rates (Beta-posterior modes). The estimate
moves up as well as down; every posterior is then recomputed with it. Likelihood
inference stays valid although the learner chooses from the decodings which pairs to show
again (the design is ignorable), which a raw agreement count of repeated decodings is not.

With a belief's ``score_model`` the decodings' scores logit(P(error)) are the evidence: two
normals of one variance per class, seeded by the calibration's out-of-fold scores (weighted
as n_error and n_correct epochs), refit by the same EM.

The pair posteriors start from the memory's own ``prior`` (default 0.5) unless the label
prior is pooled.

The pooled label prior (empirical Bayes)
----------------------------------------
:meth:`EvidenceMemory.set_shares` (the online learner's default) makes the label prior a
hierarchical one: a demonstrated pair is an error with probability π_d, any other pair with
π_o, each share with a Beta hyper-prior (means given, strength ``strength`` pseudo-pairs).
The same EM estimates both shares with the rates — each share's M step is its posterior
mean given the responsibilities of its group's decoded pairs — and the demonstrated pairs'
posteriors, the ones the learner decides on, start from π_d instead of ``prior`` (once
decodings have estimated it: before, every pair is at ``prior``, so a session whose decoder
is not trained yet explores as without pooling; and only from the first estimate whose
:attr:`youden_lower` is above :data:`CHANCE_YOUDEN` until one whose sens + spec − 1 itself
falls below it: a decoder that may be at chance cannot tell the demonstration's wrong pairs
from its right ones, so the share it gives says nothing). What one
demonstrated pair needs of its own decodings to be accepted then depends on how the other
demonstrated pairs decode: a demonstration whose pairs all decode as correct needs fewer
decodings a pair, one whose pairs are often seen as errors (detours) needs as many as with
``prior``. With the strength equal to the number of demonstrated pairs the decodings move
π_d at most halfway from its hyper-prior mean, so a demonstrated pair is never accepted on
the pooled prior alone as long as half that mean is above ``accept``. Pairs off the
demonstration keep ``prior`` in their posteriors (what the IRL explores is what was
decoded); π_o only serves the rate estimate. :meth:`EvidenceMemory.label_posterior`, the
labels a refit of the decoder may learn from, keeps the fixed :attr:`label_prior`. With
``estimate_accuracy=False`` the shares are still estimated, with the rates held fixed.
"""

from __future__ import annotations

import math
from dataclasses import replace
from typing import ClassVar

import numpy as np

from agent.decoder_belief import (
    MAX_SCORE_LLR,
    DecoderBelief,
    score,
    score_rates,
)
from agent.errors import AgentInputError
from agent.errp_feature import check_probability

#: EM steps at most per re-estimate, and the change in the rates that ends it earlier.
EM_STEPS = 200
EM_TOL = 1e-7
#: Rates are kept inside [RATE_EPS, 1 − RATE_EPS] (finite evidence per decoding).
RATE_EPS = 1e-3
#: Least separation of the two score means, in pooled standard deviations.
MIN_SCORE_SEPARATION = 0.02
#: "At chance": after this many decodings, the upper 95 % bound of sens + spec − 1 below
#: CHANCE_YOUDEN (a decoder that close to chance needs ~150 decodings per pair to settle it).
CHANCE_DECODINGS = 200
CHANCE_YOUDEN = 0.1
Z95 = 1.645


def logit(p: float) -> float:
    """log(p / (1 − p))."""
    return math.log(p / (1.0 - p))


def _expit(x: np.ndarray) -> np.ndarray:
    # exp of -|x| only: a pair decoded hundreds of times has log-odds far beyond exp's range.
    z = np.exp(-np.abs(x))
    return np.where(x >= 0, 1.0 / (1.0 + z), z / (1.0 + z))


def _clip_rate(v: float) -> float:
    return min(max(float(v), RATE_EPS), 1.0 - RATE_EPS)


class EvidenceMemory:
    """Per-pair posterior P(error) accumulated in log-odds, with the decoder's rates.

    Parameters
    ----------
    n_states, n_actions : int
    belief : DecoderBelief
        What the agent is told about its decoder: the prior of the session's estimate.
    prior : float
        P(error) of a pair never decoded, in (0, 1) (the learner's posteriors start there).
    accept : float
        Below this posterior a pair is confidently correct (feature value 0, not re-shown,
        and the stop rule's level).
    reject : float
        Above this posterior a pair is a decided error (feature value 1).
    estimate_accuracy : bool
        Re-estimate the decoder's rates in the session (:meth:`refresh_belief`; a pooled
        label prior is estimated either way).
    label_prior : ndarray of shape (n_states, n_actions), optional
        P(error) per pair before evidence, for the rate estimate only (default ``prior``
        everywhere; the online learner sets it from the demonstration).
    chance_decodings : int
        Decodings before :attr:`at_chance` may say the decoder carries no evidence.

    Attributes
    ----------
    counts : ndarray of shape (n_states, n_actions)
        Decodings per pair (undecodable moves are not counted).
    alarms : ndarray of shape (n_states, n_actions)
        Decodings at or above the decision threshold.
    belief : DecoderBelief
        What the agent was told (the estimate's prior).
    effective_belief : DecoderBelief
        The rates in use: the session's latest estimate.
    shares : (float, float) or None
        The pooled label prior's shares of errors among the demonstrated pairs and among
        the others, as last estimated (``None`` unless pooled, :meth:`set_shares`).
    """

    #: A posterior below ``accept`` settles a pair (:attr:`.ErrPFeature.settles_pairs`).
    settles_pairs: ClassVar[bool] = True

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
        label_prior: np.ndarray | None = None,
        chance_decodings: int = CHANCE_DECODINGS,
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
        self.chance_decodings = int(chance_decodings)
        self.counts = np.zeros((n_states, n_actions), dtype=np.int64)
        self.alarms = np.zeros((n_states, n_actions), dtype=np.int64)
        self.label_prior = np.full((n_states, n_actions), self.prior)
        if label_prior is not None:
            self.set_label_prior(label_prior)
        self._decodings: dict[tuple[int, int], list[float]] = {}
        self._class_decodings = (0.0, 0.0)
        self._prior_lo = np.full((n_states, n_actions), logit(self.prior))
        self._log_odds = self._prior_lo.copy()
        self.demonstrated: np.ndarray | None = None
        self.share_means = (0.0, 0.0)
        self.share_strength = 0.0
        self.shares: tuple[float, float] | None = None
        self._estimated_shares: tuple[float, float] | None = None
        self._groups: np.ndarray | None = None
        self._pooling = False

    def set_label_prior(self, table: np.ndarray) -> None:
        """P(error) per pair before evidence, for the rate estimate (values in (0, 1))."""
        table = np.asarray(table, dtype=float)
        if table.shape != self.counts.shape or not np.all((table > 0) & (table < 1)):
            raise AgentInputError(
                f"label prior must have shape {self.counts.shape} with values in (0, 1)"
            )
        self.label_prior = table.copy()

    def set_shares(
        self,
        demonstrated: np.ndarray,
        means: tuple[float, float],
        strength: float | None = None,
    ) -> None:
        """Pool the pairs' label prior: estimate the share of errors among the demonstrated
        pairs and among the others (module docstring, "The pooled label prior").

        Parameters
        ----------
        demonstrated : ndarray of bool, shape (n_states, n_actions)
            The demonstrated pairs.
        means : (float, float)
            Hyper-prior means of the two shares (demonstrated, other), in (0, 1).
        strength : float, optional
            Pseudo-pairs of each hyper-prior (default: the number of demonstrated pairs).
        """
        mask = np.asarray(demonstrated, dtype=bool)
        if mask.shape != self.counts.shape or not mask.any():
            raise AgentInputError(
                f"demonstrated mask must have shape {self.counts.shape} and mark a pair"
            )
        m_d, m_o = (float(v) for v in means)
        if not (0.0 < m_d < 1.0 and 0.0 < m_o < 1.0):
            raise AgentInputError(f"share means {means} must be in (0, 1)")
        strength = float(mask.sum()) if strength is None else float(strength)
        if not (strength > 0 and math.isfinite(strength)):
            raise AgentInputError(f"share strength {strength} must be a positive number")
        self.demonstrated = mask
        self.share_means = (m_d, m_o)
        self.share_strength = strength
        # Every pair starts at ``prior`` until decodings have estimated the shares: the
        # demonstration alone never lowers a pair's prior.
        self.shares = None

    @property
    def pools_shares(self) -> bool:
        """Whether the label prior is pooled (:meth:`set_shares`)."""
        return self.demonstrated is not None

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

    @property
    def decodings(self) -> int:
        """Decodings so far (every pair)."""
        return int(self.counts.sum())

    @property
    def class_decodings(self) -> tuple[float, float]:
        """Decodings the last rate estimate assigned to the error and the correct class
        (responsibility-weighted; ``(0, 0)`` before the first estimate)."""
        return self._class_decodings

    @property
    def at_chance(self) -> bool:
        """Whether the session's estimate says the decoder carries no evidence.

        Only after :attr:`chance_decodings` decodings, and only from the estimate: the
        calibration's figures alone never decide it.
        """
        if not self.estimate_accuracy or self.decodings < self.chance_decodings:
            return False
        return self.youden_upper < CHANCE_YOUDEN

    @property
    def youden_upper(self) -> float:
        """Upper one-sided 95 % bound of the estimate's sens + spec − 1 (normal approximation,
        with the decodings the EM assigned to each class plus the prior's epochs)."""
        return self.effective_belief.youden + Z95 * self._youden_sd()

    @property
    def youden_lower(self) -> float:
        """Lower one-sided 95 % bound of the estimate's sens + spec − 1 (as
        :attr:`youden_upper`): the pooled label prior applies only above :data:`CHANCE_YOUDEN`."""
        return self.effective_belief.youden - Z95 * self._youden_sd()

    def _youden_sd(self) -> float:
        b = self.effective_belief
        n_err, n_cor = self._class_decodings
        var = b.sensitivity * (1 - b.sensitivity) / (n_err + b.n_error + 1) + b.specificity * (
            1 - b.specificity
        ) / (n_cor + b.n_correct + 1)
        return math.sqrt(var)

    def refresh_belief(self) -> bool:
        """Re-estimate the decoder's rates and the pooled shares (EM, module docstring);
        recompute posteriors.

        Returns whether the rates or shares in use changed.
        """
        if not (self.estimate_accuracy or self.pools_shares) or not self._decodings:
            return False
        old, old_shares = self.effective_belief, self.shares
        new = self.estimate()
        self.shares = self._estimated_shares
        if new == old and self.shares == old_shares:
            return False
        self.effective_belief = new
        if self.pools_shares and self.shares is not None:
            # Pooling starts once the decoder is shown informative (the bound) and holds until
            # the estimate itself falls to CHANCE_YOUDEN: a gate that opened and closed with
            # every wobble of the bound would re-open pairs already accepted.
            if self.youden_lower > CHANCE_YOUDEN:
                self._pooling = True
            elif self.effective_belief.youden < CHANCE_YOUDEN:
                self._pooling = False
            self._prior_lo = (
                self._pooled_prior_table()
                if self._pooling
                else np.full(self.counts.shape, logit(self.prior))
            )
        self._recompute()
        return True

    def _pooled_prior_table(self) -> np.ndarray:
        """Prior log-odds per pair: the demonstrated pairs' share on them, ``prior`` on the
        others."""
        table = np.full(self.counts.shape, logit(self.prior))
        table[self.demonstrated] = logit(self.shares[0])
        return table

    def _label_log_odds(self) -> np.ndarray:
        """Label prior log-odds per pair as the rate estimate uses them."""
        if self.pools_shares:
            d, o = self.shares or self.share_means
            return np.where(self.demonstrated, logit(d), logit(o))
        return np.log(self.label_prior) - np.log1p(-self.label_prior)

    def estimate(self) -> DecoderBelief:
        """The maximum a posteriori decoder given every decoding so far (the pooled shares
        it found with it are applied by :meth:`refresh_belief`)."""
        keys = [k for k, v in self._decodings.items() if v]
        self._estimated_shares = self.shares
        if not keys:
            return self.effective_belief
        idx = tuple(np.array(keys).T)
        prior_lo = self._label_log_odds()[idx]
        self._groups = self.demonstrated[idx] if self.pools_shares else None
        if self.belief.score_model is not None:
            return self._estimate_scores(keys, prior_lo)
        return self._estimate_rates(self.counts[idx], self.alarms[idx], prior_lo)

    def _share_step(self, r: np.ndarray, prior_lo: np.ndarray) -> tuple[np.ndarray, float]:
        """M step of the shares: each group's posterior mean given the responsibilities
        ``r`` of its decoded pairs; the label prior log-odds per decoded pair, and how far
        the shares moved."""
        demo = self._groups
        if demo is None:
            return prior_lo, 0.0
        (mean_d, mean_o), m = self.share_means, self.share_strength
        old = self._estimated_shares or self.share_means
        new = (
            _clip_rate((r[demo].sum() + m * mean_d) / (demo.sum() + m)),
            _clip_rate((r[~demo].sum() + m * mean_o) / ((~demo).sum() + m)),
        )
        self._estimated_shares = new
        lo = np.where(demo, logit(new[0]), logit(new[1]))
        return lo, abs(new[0] - old[0]) + abs(new[1] - old[1])

    def _estimate_rates(self, n: np.ndarray, k: np.ndarray, prior_lo: np.ndarray):
        told, cur = self.belief, self.effective_belief
        n, k = n.astype(float), k.astype(float)
        # Beta(a, b) priors with the told rates as modes, calibration epochs as strength.
        a_se, b_se = told.sensitivity * told.n_error, (1 - told.sensitivity) * told.n_error
        a_sp, b_sp = told.specificity * told.n_correct, (1 - told.specificity) * told.n_correct
        se, sp = cur.sensitivity, cur.specificity
        for _ in range(EM_STEPS):
            se_c, sp_c = _clip_rate(se), _clip_rate(sp)
            la = math.log(se_c / (1 - sp_c))
            lq = math.log((1 - se_c) / sp_c)
            r = _expit(prior_lo + k * la + (n - k) * lq)
            se_new = (r @ k + a_se) / (r @ n + a_se + b_se)
            sp_new = ((1 - r) @ (n - k) + a_sp) / ((1 - r) @ n + a_sp + b_sp)
            if not self.estimate_accuracy:  # only the shares are estimated
                se_new, sp_new = se, sp
            prior_lo, moved = self._share_step(r, prior_lo)
            done = abs(se_new - se) + abs(sp_new - sp) + moved < EM_TOL
            se, sp = se_new, sp_new
            if done:
                break
        self._class_decodings = (float(r @ n), float((1 - r) @ n))
        if not self.estimate_accuracy:
            return cur
        return told.with_rates(_clip_rate(se), _clip_rate(sp))

    def _estimate_scores(self, keys: list[tuple[int, int]], prior_lo: np.ndarray):
        told, cur = self.belief, self.effective_belief
        m1_0, m0_0, sd_0 = told.score_model
        m1, m0, sd = cur.score_model
        scores = [np.array([score(p) for p in self._decodings[key]]) for key in keys]
        flat = np.concatenate(scores)
        owner = np.repeat(np.arange(len(keys)), [s.size for s in scores])
        n = np.bincount(owner, minlength=len(keys)).astype(float)
        w1, w0 = told.n_error, told.n_correct
        for _ in range(EM_STEPS):
            llr = np.clip(
                (m1 - m0) / sd**2 * (flat - 0.5 * (m1 + m0)), -MAX_SCORE_LLR, MAX_SCORE_LLR
            )
            r = _expit(prior_lo + np.bincount(owner, weights=llr, minlength=len(keys)))
            rf = r[owner]
            m1_new = (rf @ flat + w1 * m1_0) / (r @ n + w1)
            m0_new = ((1 - rf) @ flat + w0 * m0_0) / ((1 - r) @ n + w0)
            scatter = rf @ (flat - m1_new) ** 2 + (1 - rf) @ (flat - m0_new) ** 2
            scatter += w1 * (m1_0 - m1_new) ** 2 + w0 * (m0_0 - m0_new) ** 2
            sd_new = math.sqrt((scatter + (w1 + w0) * sd_0**2) / (flat.size + w1 + w0))
            m1_new = max(m1_new, m0_new + MIN_SCORE_SEPARATION * sd_new)
            if not self.estimate_accuracy:  # only the shares are estimated
                m1_new, m0_new, sd_new = m1, m0, sd
            prior_lo, moved = self._share_step(r, prior_lo)
            done = abs(m1_new - m1) + abs(m0_new - m0) + abs(sd_new - sd) + moved < EM_TOL
            m1, m0, sd = m1_new, m0_new, sd_new
            if done:
                break
        self._class_decodings = (float(r @ n), float((1 - r) @ n))
        if not self.estimate_accuracy:
            return cur
        se, sp = score_rates(told.threshold, m1, m0, sd)
        return replace(told, score_model=(float(m1), float(m0), float(sd))).with_rates(se, sp)

    def _recompute(self) -> None:
        b = self.effective_belief
        base = self._prior_lo
        if b.score_model is None:
            self._log_odds = (
                base + self.alarms * b.llr_alarm + (self.counts - self.alarms) * (b.llr_quiet)
            )
            return
        self._log_odds = base.copy()
        for (s, a), ps in self._decodings.items():
            self._log_odds[s, a] = base[s, a] + sum(b.evidence(p) for p in ps)

    def replace_decodings(
        self, belief: DecoderBelief, decodings: dict[tuple[int, int], list[float]]
    ) -> None:
        """Start over with another decoder: its belief (the new prior of the estimate) and
        every pair's decodings as that decoder gives them (a refit in the session re-decodes
        the kept epochs, so old and new decodings never mix two decoders' scales)."""
        self.belief = belief
        self.effective_belief = belief
        self.counts[:] = 0
        self.alarms[:] = 0
        self._decodings = {}
        self._class_decodings = (0.0, 0.0)
        for (s, a), ps in decodings.items():
            ps = [check_probability(p) for p in ps]
            if not ps:
                continue
            self._decodings[(int(s), int(a))] = ps
            self.counts[s, a] = len(ps)
            self.alarms[s, a] = sum(p >= belief.threshold for p in ps)
        self._recompute()
        self.refresh_belief()

    # --- reading --------------------------------------------------------------------------
    def pair_decodings(self) -> dict[tuple[int, int], list[float]]:
        """Every decoded P(error) per pair, in the order observed (a copy)."""
        return {k: list(v) for k, v in self._decodings.items()}

    def label_posterior(self) -> np.ndarray:
        """P(error) per pair under the demonstration's fixed label prior
        (:attr:`label_prior`, not the pooled shares) and the decodings with the rates in use:
        what a refit of the decoder may take as a pair's label where it is settled (the
        demonstration's own prior counts as settled there: a session without calibration has
        nothing else to start from)."""
        lo = self._log_odds - self._prior_lo
        return _expit(lo + np.log(self.label_prior) - np.log1p(-self.label_prior))

    def log_odds(self) -> np.ndarray:
        """Log-odds of error per pair (a copy)."""
        return self._log_odds.copy()

    def decoded_log_odds(self) -> np.ndarray:
        """Log-likelihood ratio error : correct of every pair's decodings (no prior)."""
        return self._log_odds - self._prior_lo

    def prior_log_odds(self) -> np.ndarray:
        """Log-odds of error per pair before its decodings (a copy)."""
        return self._prior_lo.copy()

    def set_prior_log_odds(self, table: np.ndarray) -> None:
        """Replace the pairs' prior log-odds (the posteriors follow)."""
        table = np.asarray(table, dtype=float)
        if table.shape != self.counts.shape or not np.all(np.isfinite(table)):
            raise AgentInputError(f"prior log-odds must be finite with shape {self.counts.shape}")
        self._log_odds += table - self._prior_lo
        self._prior_lo = table.copy()

    def log_odds_of(self, state: int, action: int) -> float:
        """Log-odds of error of one pair."""
        return float(self._log_odds[state, action])

    def posterior(self) -> np.ndarray:
        """P(error | decodings) per pair, shape (n_states, n_actions)."""
        return _expit(self._log_odds)

    def posterior_of(self, state: int, action: int) -> float:
        """P(error | decodings) of one pair."""
        return float(_expit(np.asarray(self._log_odds[state, action], dtype=float)))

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
