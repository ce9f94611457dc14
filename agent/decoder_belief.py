"""What the agent believes about its ErrP decoder: a confusion model in log-likelihood ratios.

The online learner turns each decoding of a move into evidence about whether that move is an
error. How much one decoding is worth depends on the decoder's sensitivity P(alarm | error)
and specificity P(no alarm | correct): an alarm multiplies the odds of "error" by
sens / (1 − spec), a quiet decoding by (1 − sens) / spec.

Hard decisions or probabilities
-------------------------------
By default the decoder's **hard decisions** are used (P(error) ≥ ``threshold`` is an alarm):
the model file's operating point gives sensitivity and specificity *at that threshold* with
confidence intervals measured on held-out calibration epochs, which is exactly the confusion
model above. A classifier's probabilities are usually not calibrated — LDA and shrinkage
LDA are over-confident on small calibration sets, and the calibration block's share of
errors (its class prior) is not the online one — so reading them as likelihoods would
overstate single decodings. With ``calibrated_probabilities=True`` (a decoder whose
probabilities were calibrated on held-out data, e.g. Platt or isotonic), a decoding's evidence
is its log-odds minus the log prior odds of the calibration set, bounded by the hard-decision
evidence so that no single epoch counts for more than the confusion model allows.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

from agent.errors import AgentInputError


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
    calibrated_probabilities : bool
        Use the decoded probabilities (``True``) or only the hard decisions (``False``).
    threshold : float
        Decision threshold of the hard decisions (the model's operating point).
    train_error_share : float
        Share of error epochs the probabilities were calibrated on (their prior); only used
        with ``calibrated_probabilities``.
    """

    sensitivity: float
    specificity: float
    calibrated_probabilities: bool = False
    threshold: float = 0.5
    train_error_share: float = 0.5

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
        if not 0.0 < self.train_error_share < 1.0:
            raise AgentInputError(
                f"decoder belief: train_error_share {self.train_error_share} is not in (0, 1)"
            )

    # --- constructors ---------------------------------------------------------------------
    @classmethod
    def from_operating_point(
        cls, op: Mapping, *, calibrated_probabilities: bool = False
    ) -> DecoderBelief:
        """Belief from a model file's ``metrics["operating_point"]``, conservatively.

        ``op`` holds ``threshold``, ``sensitivity``, ``sensitivity_ci95`` ``[lo, hi]``,
        ``specificity``, ``specificity_ci95``, ``n_error``, ``n_correct``. The lower ends of
        the 95 % intervals are used: believing the decoder better than it is makes the
        agent stop on too little evidence, believing it worse only costs watched moves.
        """
        try:
            sens_lo = float(op["sensitivity_ci95"][0])
            spec_lo = float(op["specificity_ci95"][0])
            threshold = float(op["threshold"])
            n_err, n_cor = int(op["n_error"]), int(op["n_correct"])
        except (KeyError, TypeError, ValueError, IndexError) as exc:
            raise AgentInputError(
                f"the model's operating point is incomplete or malformed ({exc!r}): "
                "recalibrate with this version (it stores threshold, sensitivity_ci95, "
                "specificity_ci95, n_error, n_correct)"
            ) from None
        if n_err < 1 or n_cor < 1:
            raise AgentInputError(
                f"the model's operating point counts {n_err} error and {n_cor} correct "
                "epochs: calibrate on both classes"
            )
        return cls(
            sensitivity=min(sens_lo, 1.0),
            specificity=min(spec_lo, 1.0),
            calibrated_probabilities=calibrated_probabilities,
            threshold=threshold,
            train_error_share=n_err / (n_err + n_cor),
        )

    @classmethod
    def symmetric(cls, accuracy: float) -> DecoderBelief:
        """Belief in a decoder with sensitivity = specificity = ``accuracy``."""
        return cls(sensitivity=float(accuracy), specificity=float(accuracy))

    # --- evidence -------------------------------------------------------------------------
    @property
    def label(self) -> str:
        """``"0.8"`` or ``"0.7/0.9"`` (sensitivity/specificity)."""
        if self.sensitivity == self.specificity:
            return f"{self.sensitivity:g}"
        return f"{self.sensitivity:g}/{self.specificity:g}"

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
        if not self.calibrated_probabilities:
            return self.llr_alarm if p_error >= self.threshold else self.llr_quiet
        p = min(max(p_error, 1e-6), 1.0 - 1e-6)
        prior = self.train_error_share
        llr = math.log(p / (1.0 - p)) - math.log(prior / (1.0 - prior))
        return min(max(llr, self.llr_quiet), self.llr_alarm)

    def shrunk(self, factor: float) -> DecoderBelief:
        """The same decoder with sensitivity and specificity pulled toward chance (0.5).

        ``factor`` 1 keeps the belief, smaller values shrink both distances to 0.5 by it.
        """
        f = min(max(float(factor), 0.05), 1.0)
        return DecoderBelief(
            sensitivity=0.5 + f * (self.sensitivity - 0.5),
            specificity=0.5 + f * (self.specificity - 0.5),
            calibrated_probabilities=self.calibrated_probabilities,
            threshold=self.threshold,
            train_error_share=self.train_error_share,
        )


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
