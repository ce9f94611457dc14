"""Decoder belief and evidence memory: Bayes by hand, the feature rule, the re-estimate."""

from __future__ import annotations

import math

import numpy as np
import pytest

from agent.decoder_belief import MAX_LLR, DecoderBelief, parse_belief
from agent.errors import AgentInputError
from agent.evidence import EvidenceMemory

OP = {
    "threshold": 0.42,
    "sensitivity": 0.81,
    "sensitivity_ci95": [0.74, 0.87],
    "specificity": 0.86,
    "specificity_ci95": [0.8, 0.9],
    "n_error": 60,
    "n_correct": 180,
}


def test_belief_from_operating_point_takes_the_lower_bounds():
    b = DecoderBelief.from_operating_point(OP)
    assert (b.sensitivity, b.specificity, b.threshold) == (0.74, 0.8, 0.42)
    assert b.train_error_share == pytest.approx(0.25) and not b.calibrated_probabilities
    assert b.llr_alarm == pytest.approx(math.log(0.74 / 0.2))
    assert b.llr_quiet == pytest.approx(math.log(0.26 / 0.8))
    # Hard decisions at the operating point's threshold.
    assert b.evidence(0.43) == b.llr_alarm and b.evidence(0.41) == b.llr_quiet


def test_calibrated_probabilities_remove_the_training_prior_and_are_bounded():
    b = DecoderBelief.from_operating_point(OP, calibrated_probabilities=True)
    # p = 0.25 is the calibration set's prior: no evidence either way.
    assert b.evidence(0.25) == pytest.approx(0.0, abs=1e-9)
    assert b.llr_quiet < b.evidence(0.1) < 0 < b.evidence(0.5) < b.llr_alarm
    assert b.evidence(0.999999) == b.llr_alarm and b.evidence(0.0) == b.llr_quiet


@pytest.mark.parametrize(
    ("op", "message"),
    [
        ({**OP, "sensitivity_ci95": None}, "operating point"),
        ({k: v for k, v in OP.items() if k != "n_error"}, "operating point"),
        ({**OP, "n_error": 0}, "both classes"),
        ({**OP, "sensitivity_ci95": [0.3, 0.5], "specificity_ci95": [0.6, 0.7]}, "no evidence"),
    ],
)
def test_bad_operating_points_are_one_line_errors(op, message):
    with pytest.raises(AgentInputError, match=message) as e:
        DecoderBelief.from_operating_point(op)
    assert "\n" not in str(e.value)


def test_parse_belief_and_perfect_decoder():
    assert parse_belief("0.8") == DecoderBelief.symmetric(0.8)
    assert parse_belief("0.9/0.7").label == "0.9/0.7"
    for bad in ("loud", "0", "1.2", "0.5/0.5", "0.9/0.7/0.1"):
        with pytest.raises(AgentInputError):
            parse_belief(bad)
    perfect = DecoderBelief.symmetric(1.0)
    assert perfect.llr_alarm == MAX_LLR and perfect.llr_quiet == -MAX_LLR


def test_posterior_is_bayes_and_the_feature_rule_rounds_the_ends():
    b = DecoderBelief(sensitivity=0.7, specificity=0.9)
    mem = EvidenceMemory(3, 5, b, prior=0.5, estimate_accuracy=False)
    for p in (1.0, 0.0, 0.0):
        mem.observe(1, 2, p)
    odds = (0.7 / 0.1) * (0.3 / 0.9) ** 2
    assert mem.posterior_of(1, 2) == pytest.approx(odds / (1 + odds))
    assert mem.counts[1, 2] == 3 and mem.alarms[1, 2] == 1
    assert mem.observe(1, 2, None) == mem.value(1, 2) and mem.counts[1, 2] == 3
    # Unseen: the prior, doubtful; many quiet decodings: 0; many alarms: 1.
    assert mem.value(0, 0) == 0.5 and mem.is_doubtful(0, 0)
    for _ in range(6):
        mem.observe(2, 0, 0.0)
        mem.observe(2, 1, 1.0)
    assert mem.value(2, 0) == 0.0 and mem.is_accepted(2, 0)
    assert mem.value(2, 1) == 1.0 and not mem.is_doubtful(2, 1)
    table = mem.table()
    assert table.shape == (3, 5) and table[2, 0] == 0.0 and table[2, 1] == 1.0
    with pytest.raises(AgentInputError):
        mem.observe(0, 0, float("nan"))


def _decode(mem, rng, accuracy, n_pairs, reps, error_share=0.5):
    truth = rng.random(n_pairs) < error_share
    for i, err in enumerate(truth):
        for _ in range(reps):
            alarm = rng.random() < (accuracy if err else 1 - accuracy)
            mem.observe(i % 50, i // 50, float(alarm))


def test_a_worse_decoder_than_believed_is_noticed_and_posteriors_recomputed():
    rng = np.random.default_rng(3)
    mem = EvidenceMemory(50, 5, DecoderBelief.symmetric(0.9))
    _decode(mem, rng, 0.7, 120, 4)
    before = mem.posterior()
    assert mem.refresh_belief()
    assert 0.62 < mem.effective_belief.sensitivity < 0.78
    assert not np.allclose(before, mem.posterior())  # recomputed with the new belief


def test_the_belief_is_kept_when_right_and_never_raised():
    for accuracy, told in ((0.8, 0.8), (0.95, 0.8)):
        mem = EvidenceMemory(50, 5, DecoderBelief.symmetric(told))
        _decode(mem, np.random.default_rng(5), accuracy, 120, 4)
        assert not mem.refresh_belief() and mem.effective_belief.sensitivity == told
