"""What the agent believes about its ErrP decoder: a confusion model in log-likelihood ratios.

The online learner turns each decoding of a move into evidence about whether that move is an
error. How much one decoding is worth depends on the decoder's sensitivity P(alarm | error)
and specificity P(no alarm | correct): an alarm multiplies the odds of "error" by
sens / (1 − spec), a quiet decoding by (1 − sens) / spec.

A belief is where the session's estimate *starts*: its sensitivity and specificity are the
modes of Beta priors whose strength is the number of calibration epochs of each class
(``n_error``, ``n_correct``). :class:`agent.evidence.EvidenceMemory` re-estimates both rates
in the session, jointly with every pair's posterior, and may move them up or down.

Hard decisions or scores
------------------------
By default the decoder's **hard decisions** are used (P(error) ≥ ``threshold`` is an alarm):
the model file's operating point gives sensitivity and specificity *at that threshold*,
measured on held-out calibration epochs, which is exactly the confusion model above. With
``score_model`` (mean and standard deviation of the decoder's out-of-fold log-odds per class,
``decoder.metrics.score_model``) the decoded probability itself is used: under an
equal-variance normal model of the log-odds score per class, a decoding's evidence is linear
in its score (a logistic, Platt-type calibration), and the memory refits that model online.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, replace

from agent.errors import AgentInputError

#: Calibration epochs per class a belief counts for when none are given (its prior strength).
DEFAULT_PRIOR_EPOCHS = 20.0
#: Least distance from chance (sensitivity + specificity − 1) a belief's prior mode keeps: a
#: calibration at chance still lets decodings carry evidence until the session has measured.
MIN_YOUDEN = 0.02
#: Largest evidence of one scored decoding, in nats (an outlying score is not proof).
MAX_SCORE_LLR = 3.0
#: Decoded probabilities are clipped to [PROB_CLIP, 1 − PROB_CLIP] before taking log-odds.
PROB_CLIP = 1e-4


@dataclass(frozen=True)
class DecoderBelief:
    """The agent's model of its decoder.

    Parameters
    ----------
    sensitivity : float
        P(alarm | the move was an error), in (0, 1].
    specificity : float
        P(no alarm | the move was correct), in (0, 1]. sensitivity + specificity must exceed
        1 (a decoder at or below chance carries no evidence).
    threshold : float
        Decision threshold of the hard decisions (the model's operating point).
    n_error, n_correct : float
        Calibration epochs of each class the rates were measured on: the strength of the
        Beta priors the session's estimate starts from.
    score_model : (float, float, float), optional
        ``(mean_error, mean_correct, sd)`` of the decoder's log-odds score logit(P(error))
        per class (out-of-fold on the calibration block). Given: the scores are the
        evidence (see the module docstring); ``None``: the hard decisions.
    """

    sensitivity: float
    specificity: float
    threshold: float = 0.5
    n_error: float = DEFAULT_PRIOR_EPOCHS
    n_correct: float = DEFAULT_PRIOR_EPOCHS
    score_model: tuple[float, float, float] | None = None

    def __post_init__(self) -> None:
        for name in ("sensitivity", "specificity"):
            v = getattr(self, name)
            if not 0.0 < v <= 1.0:
                raise AgentInputError(f"decoder belief: {name} {v} is not in (0, 1]")
        if self.sensitivity + self.specificity <= 1.0:
            raise AgentInputError(
                f"decoder belief: sensitivity {self.sensitivity} + specificity "
                f"{self.specificity} is not above 1, so decodings carry no evidence: "
                "recalibrate the decoder or give a better operating point"
            )
        if not 0.0 < self.threshold < 1.0:
            raise AgentInputError(f"decoder belief: threshold {self.threshold} is not in (0, 1)")
        if not (self.n_error >= 0 and self.n_correct >= 0):
            raise AgentInputError(
                f"decoder belief: epoch counts {self.n_error}, {self.n_correct} must be >= 0"
            )
        if self.score_model is not None:
            m_err, m_cor, sd = (float(v) for v in self.score_model)
            if not (math.isfinite(m_err) and math.isfinite(m_cor) and sd > 0):
                raise AgentInputError(
                    f"decoder belief: score model {self.score_model} needs finite means and "
                    "a positive standard deviation"
                )
            object.__setattr__(self, "score_model", (m_err, m_cor, float(sd)))

    # --- constructors ---------------------------------------------------------------------
    @classmethod
    def from_operating_point(
        cls, op: Mapping, *, score_model: Mapping | None = None
    ) -> DecoderBelief:
        """Belief from a model file's ``metrics["operating_point"]``: the session's prior.

        ``op`` holds ``threshold``, ``sensitivity``, ``specificity``, ``n_error`` and
        ``n_correct`` (out-of-fold, at the threshold). The point estimates are the prior's
        modes and the epoch counts its strength: the session re-estimates both rates, so a
        conservative bound would only slow it down. A calibration at or below chance is
        kept just above it (:data:`MIN_YOUDEN`); whether the decoder is usable is then the
        session's own estimate's verdict. ``score_model``: ``metrics["score_model"]``
        (``mean_error``, ``mean_correct``, ``sd``), to use the decoder's scores.
        """
        try:
            sens = float(op["sensitivity"])
            spec = float(op["specificity"])
            threshold = float(op["threshold"])
            n_err, n_cor = int(op["n_error"]), int(op["n_correct"])
            scores = None
            if score_model is not None:
                scores = (
                    float(score_model["mean_error"]),
                    float(score_model["mean_correct"]),
                    float(score_model["sd"]),
                )
        except (KeyError, TypeError, ValueError, IndexError) as exc:
            raise AgentInputError(
                f"the model's operating point is incomplete or malformed ({exc!r}): "
                "recalibrate with this version (it stores threshold, sensitivity, "
                "specificity, n_error, n_correct)"
            ) from None
        if n_err < 1 or n_cor < 1:
            raise AgentInputError(
                f"the model's operating point counts {n_err} error and {n_cor} correct "
                "epochs: calibrate on both classes"
            )
        if not (0.0 <= sens <= 1.0 and 0.0 <= spec <= 1.0):
            raise AgentInputError(
                f"the model's operating point has sensitivity {sens} and specificity {spec}: "
                "both must be in [0, 1]"
            )
        sens, spec = clear_of_chance(sens, spec)
        return cls(
            sensitivity=sens,
            specificity=spec,
            threshold=threshold,
            n_error=float(n_err),
            n_correct=float(n_cor),
            score_model=scores,
        )

    @classmethod
    def symmetric(cls, accuracy: float) -> DecoderBelief:
        """Belief in a decoder with sensitivity = specificity = ``accuracy``."""
        return cls(sensitivity=float(accuracy), specificity=float(accuracy))

    # --- evidence -------------------------------------------------------------------------
    @property
    def label(self) -> str:
        """``"0.8"`` or ``"0.7/0.9"`` (sensitivity/specificity, 3 digits)."""
        sens, spec = f"{self.sensitivity:.3g}", f"{self.specificity:.3g}"
        return sens if sens == spec else f"{sens}/{spec}"

    @property
    def youden(self) -> float:
        """Distance from chance: sensitivity + specificity − 1."""
        return self.sensitivity + self.specificity - 1.0

    @property
    def llr_alarm(self) -> float:
        """log P(alarm | error) / P(alarm | correct) (> 0; capped for a perfect decoder)."""
        return _log_ratio(self.sensitivity, 1.0 - self.specificity)

    @property
    def llr_quiet(self) -> float:
        """log P(no alarm | error) / P(no alarm | correct) (< 0; capped when perfect)."""
        return -_log_ratio(self.specificity, 1.0 - self.sensitivity)

    def evidence(self, p_error: float) -> float:
        """Log-likelihood ratio error : correct of one decoding with output ``p_error``."""
        if self.score_model is None:
            return self.llr_alarm if p_error >= self.threshold else self.llr_quiet
        return score_evidence(score(p_error), *self.score_model)

    def with_rates(self, sensitivity: float, specificity: float) -> DecoderBelief:
        """The same belief with other rates (an estimate), kept clear of chance."""
        sens, spec = clear_of_chance(sensitivity, specificity)
        return replace(self, sensitivity=sens, specificity=spec)


def score(p_error: float) -> float:
    """The decoder's log-odds score of one decoding (probability clipped, :data:`PROB_CLIP`)."""
    p = min(max(float(p_error), PROB_CLIP), 1.0 - PROB_CLIP)
    return math.log(p / (1.0 - p))


def score_evidence(s: float, mean_error: float, mean_correct: float, sd: float) -> float:
    """Log-likelihood ratio of score ``s`` under two normals of equal ``sd``, bounded."""
    llr = (mean_error - mean_correct) / sd**2 * (s - 0.5 * (mean_error + mean_correct))
    return min(max(llr, -MAX_SCORE_LLR), MAX_SCORE_LLR)


def score_rates(
    threshold: float, mean_error: float, mean_correct: float, sd: float
) -> tuple[float, float]:
    """Sensitivity and specificity at ``threshold`` implied by the score model."""
    t = score(threshold)

    def cdf(z: float) -> float:
        return 0.5 * (1.0 + math.erf(z / math.sqrt(2.0)))

    return 1.0 - cdf((t - mean_error) / sd), cdf((t - mean_correct) / sd)


def clear_of_chance(sensitivity: float, specificity: float) -> tuple[float, float]:
    """Rates moved up together, if needed, until their sum is 1 + :data:`MIN_YOUDEN`."""
    short = 1.0 + MIN_YOUDEN - (sensitivity + specificity)
    if short > 0:
        sensitivity, specificity = sensitivity + short / 2, specificity + short / 2
        if sensitivity > 1.0:
            sensitivity, specificity = 1.0, specificity + sensitivity - 1.0
        if specificity > 1.0:
            sensitivity, specificity = sensitivity + specificity - 1.0, 1.0
    return min(max(sensitivity, 1e-6), 1.0), min(max(specificity, 1e-6), 1.0)


#: Evidence of one decoding by a perfect decoder: large but finite, so that a contradicting
#: decoding (which a "perfect" belief says cannot happen) still leaves a usable posterior.
MAX_LLR = 9.0


def _log_ratio(num: float, den: float) -> float:
    if den <= 0.0:
        return MAX_LLR
    return min(math.log(num / den), MAX_LLR)


def parse_belief(text: str) -> DecoderBelief:
    """Parse ``--errp-belief``: an accuracy ``0.8`` or ``SENS/SPEC`` such as ``0.9/0.7``."""
    try:
        parts = [float(p) for p in text.strip().split("/")]
    except ValueError:
        parts = []
    if len(parts) == 1:
        parts = parts * 2
    if len(parts) != 2 or not all(0.0 < p <= 1.0 for p in parts):
        raise AgentInputError(
            f"--errp-belief {text!r} is not understood: use an accuracy such as 0.8 or "
            "sensitivity/specificity such as 0.9/0.7"
        )
    return DecoderBelief(sensitivity=parts[0], specificity=parts[1])
