"""Decoder belief and evidence memory: Bayes by hand, the feature rule, the re-estimate."""

from __future__ import annotations

import math

import numpy as np
import pytest

from agent.decoder_belief import (
    MAX_LLR,
    MAX_SCORE_LLR,
    MIN_YOUDEN,
    DecoderBelief,
    parse_belief,
)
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


def test_belief_from_operating_point_is_the_point_estimate_with_its_counts():
    b = DecoderBelief.from_operating_point(OP)
    assert (b.sensitivity, b.specificity, b.threshold) == (0.81, 0.86, 0.42)
    assert (b.n_error, b.n_correct) == (60, 180) and b.score_model is None
    assert b.llr_alarm == pytest.approx(math.log(0.81 / 0.14))
    assert b.llr_quiet == pytest.approx(math.log(0.19 / 0.86))
    # Hard decisions at the operating point's threshold.
    assert b.evidence(0.43) == b.llr_alarm and b.evidence(0.41) == b.llr_quiet


def test_a_calibration_at_chance_is_kept_just_above_it_for_the_session_to_judge():
    b = DecoderBelief.from_operating_point({**OP, "sensitivity": 0.45, "specificity": 0.5})
    assert b.youden == pytest.approx(MIN_YOUDEN)
    assert b.sensitivity - 0.45 == pytest.approx(b.specificity - 0.5)


def test_scored_decodings_are_linear_in_the_log_odds_and_bounded():
    sm = {"mean_error": 1.0, "mean_correct": -1.0, "sd": 1.0}
    b = DecoderBelief.from_operating_point(OP, score_model=sm)
    assert b.score_model == (1.0, -1.0, 1.0)
    # Midway between the class means: no evidence; the slope is (m1 - m0) / sd².
    assert b.evidence(0.5) == pytest.approx(0.0, abs=1e-9)
    assert b.evidence(1 / (1 + math.exp(-0.5))) == pytest.approx(1.0)
    assert b.evidence(1 / (1 + math.exp(0.5))) == pytest.approx(-1.0)
    assert b.evidence(1.0) == MAX_SCORE_LLR and b.evidence(0.0) == -MAX_SCORE_LLR
    with pytest.raises(AgentInputError, match="score model"):
        DecoderBelief(0.8, 0.8, score_model=(1.0, 0.0, 0.0))


@pytest.mark.parametrize(
    ("op", "message"),
    [
        ({**OP, "sensitivity": None}, "operating point"),
        ({k: v for k, v in OP.items() if k != "n_error"}, "operating point"),
        ({**OP, "n_error": 0}, "both classes"),
        ({**OP, "sensitivity": 1.3}, "in \\[0, 1\\]"),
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


def _session(rng, sens, spec, *, n_pairs=60, max_reps=8, score=None):
    """Decodings as a session makes them: half the pairs demonstrated (correct, label prior
    0.1), half off the demonstration (errors, 0.9), each decoded 1 to ``max_reps`` times."""
    label_prior = np.full((n_pairs, 1), 0.9)
    label_prior[: n_pairs // 2] = 0.1
    decodings = []
    for i in range(n_pairs):
        error = i >= n_pairs // 2
        for _ in range(int(rng.integers(1, max_reps + 1))):
            if score is None:
                alarm = rng.random() < (sens if error else 1 - spec)
                decodings.append((i, float(alarm)))
            else:
                s = rng.normal(score[0] if error else score[1], score[2])
                decodings.append((i, 1 / (1 + math.exp(-s))))
    return label_prior, decodings


def _memory(told, label_prior, decodings):
    mem = EvidenceMemory(label_prior.shape[0], 1, told, label_prior=label_prior)
    for i, p in decodings:
        mem.observe(i, 0, p)
    return mem


@pytest.mark.parametrize(("told", "truth"), [(0.6, (0.8, 0.75)), (0.9, (0.65, 0.7))])
def test_em_recovers_known_rates_up_or_down_from_the_told_ones(told, truth):
    errors = []
    for seed in range(5):
        rng = np.random.default_rng(seed)
        label_prior, decodings = _session(rng, *truth, n_pairs=120)
        mem = _memory(DecoderBelief(told, told), label_prior, decodings)
        before = mem.posterior()
        assert mem.refresh_belief()
        est = mem.effective_belief
        errors.append((est.sensitivity - truth[0], est.specificity - truth[1]))
        assert not np.allclose(before, mem.posterior())  # recomputed with the estimate
        # The posteriors are Bayes under the estimate.
        n, k = mem.counts[0, 0], mem.alarms[0, 0]
        lo = k * est.llr_alarm + (n - k) * est.llr_quiet
        assert mem.log_odds_of(0, 0) == pytest.approx(lo)
    err = np.array(errors)
    # Pulled from the told rates toward the truth: within 0.06 on average, both ways.
    assert np.all(np.abs(err.mean(axis=0)) < 0.06), err
    assert np.all(np.abs(err).max(axis=0) < 0.12), err


def test_the_calibration_counts_weigh_against_few_decodings():
    rng = np.random.default_rng(0)
    label_prior, decodings = _session(rng, 0.9, 0.9, n_pairs=6, max_reps=2)
    strong = _memory(DecoderBelief(0.65, 0.65, n_error=500, n_correct=500), label_prior, decodings)
    weak = _memory(DecoderBelief(0.65, 0.65, n_error=2, n_correct=2), label_prior, decodings)
    strong.refresh_belief()
    weak.refresh_belief()
    assert abs(strong.effective_belief.sensitivity - 0.65) < 0.02
    assert weak.effective_belief.sensitivity > 0.72


def test_em_refits_the_score_model_and_scores_beat_hard_decisions():
    truth = (1.2, -1.0, 1.0)
    rng = np.random.default_rng(4)
    label_prior, decodings = _session(rng, 0, 0, n_pairs=100, score=truth)
    told = DecoderBelief(0.6, 0.6, score_model=(0.4, -0.4, 1.5))
    mem = _memory(told, label_prior, decodings)
    assert mem.refresh_belief()
    m1, m0, sd = mem.effective_belief.score_model
    assert abs(m1 - truth[0]) < 0.25 and abs(m0 - truth[1]) < 0.25 and abs(sd - 1.0) < 0.2
    hard = _memory(DecoderBelief(0.6, 0.6), label_prior, decodings)
    hard.refresh_belief()
    # Same decodings: the scores separate the error pairs from the correct ones better.
    post_soft, post_hard = mem.posterior()[:, 0], hard.posterior()[:, 0]
    is_error = np.arange(100) >= 50

    def log_loss(post):
        p = np.clip(np.where(is_error, post, 1 - post), 1e-9, 1)
        return -np.mean(np.log(p))

    assert log_loss(post_soft) < log_loss(post_hard)


def test_a_decoder_at_chance_is_refused_only_by_the_session_estimate():
    rng = np.random.default_rng(1)
    label_prior, decodings = _session(rng, 0.5, 0.5, n_pairs=400, max_reps=10)
    told = DecoderBelief(0.6, 0.6)
    mem = _memory(told, label_prior, decodings[:150])
    mem.refresh_belief()
    assert not mem.at_chance  # too few decodings to say
    mem = _memory(told, label_prior, decodings)
    mem.refresh_belief()
    assert mem.at_chance and mem.youden_upper < 0.1
    # As many decodings from a weak but working decoder are not at chance.
    label_prior, good = _session(rng, 0.6, 0.6, n_pairs=400, max_reps=10)
    mem = _memory(told, label_prior, good)
    mem.refresh_belief()
    assert not mem.at_chance


def test_without_the_estimate_the_told_rates_stay():
    rng = np.random.default_rng(5)
    _, decodings = _session(rng, 0.95, 0.95)
    mem = EvidenceMemory(60, 1, DecoderBelief.symmetric(0.8), estimate_accuracy=False)
    for i, p in decodings:
        mem.observe(i, 0, p)
    assert not mem.refresh_belief() and mem.effective_belief.sensitivity == 0.8


def test_posterior_of_a_pair_decoded_hundreds_of_times_stays_in_range():
    # A looping rollout can decode one pair far past exp's range (log-odds beyond ±709).
    memory = EvidenceMemory(
        2, 5, DecoderBelief(sensitivity=0.95, specificity=0.95), estimate_accuracy=False
    )
    for _ in range(400):
        memory.observe(0, 1, 0.0)
        memory.observe(1, 2, 1.0)
    assert memory.log_odds_of(0, 1) < -709 < 709 < memory.log_odds_of(1, 2)
    assert memory.posterior_of(0, 1) == 0.0 and memory.posterior_of(1, 2) == 1.0
    assert np.all(np.isfinite(memory.posterior()))


def test_label_posterior_starts_at_the_label_prior_and_follows_the_evidence():
    rng = np.random.default_rng(9)
    label_prior, decodings = _session(rng, 0.8, 0.8, n_pairs=40)
    mem = EvidenceMemory(40, 1, DecoderBelief(0.8, 0.8), label_prior=label_prior)
    assert np.allclose(mem.label_posterior(), label_prior)
    for i, p in decodings:
        mem.observe(i, 0, p)
    # label prior odds times the decodings' likelihood ratio: the memory's posterior with
    # its own (0.5) prior replaced by the demonstration's
    lo = np.log(mem.posterior() / (1 - mem.posterior()))
    expected = 1 / (1 + np.exp(-(lo + np.log(label_prior / (1 - label_prior)))))
    assert np.allclose(mem.label_posterior(), expected)
    assert mem.label_posterior()[:20].mean() < 0.1 < 0.9 < mem.label_posterior()[20:].mean()


def test_replacing_the_decodings_equals_a_memory_that_saw_only_them():
    rng = np.random.default_rng(10)
    label_prior, decodings = _session(rng, 0, 0, n_pairs=40, score=(1.0, -1.0, 1.0))
    old = DecoderBelief(0.6, 0.6, score_model=(0.3, -0.3, 1.2))
    new = DecoderBelief(0.7, 0.75, n_error=30, n_correct=60, score_model=(0.9, -0.8, 1.1))
    mem = _memory(old, label_prior, decodings[: len(decodings) // 2])
    mem.refresh_belief()
    table: dict[tuple[int, int], list[float]] = {}
    for i, p in decodings:
        table.setdefault((i, 0), []).append(p)
    mem.replace_decodings(new, table)
    fresh = _memory(new, label_prior, decodings)
    fresh.refresh_belief()
    assert mem.belief == new and mem.decodings == len(decodings)
    assert mem.effective_belief == fresh.effective_belief
    assert np.allclose(mem.posterior(), fresh.posterior())
    assert np.array_equal(mem.counts, fresh.counts)


def _pooled(rng, n_demo, wrong, accuracy, reps):
    """A memory pooling its label prior: ``n_demo`` demonstrated pairs (the first ``wrong``
    of them seen as errors) and as many others (errors), each decoded ``reps`` times."""
    n = 2 * n_demo
    mem = EvidenceMemory(n, 1, DecoderBelief.symmetric(accuracy))
    demo = np.zeros((n, 1), dtype=bool)
    demo[:n_demo] = True
    mem.set_shares(demo, (0.2, 0.9))
    for i in range(n):
        error = i < wrong or i >= n_demo
        for _ in range(reps):
            mem.observe(i, 0, float(rng.random() < (accuracy if error else 1 - accuracy)))
    mem.refresh_belief()
    return mem


def test_pooled_label_prior_follows_the_demonstrations_share_of_wrong_pairs():
    rng = np.random.default_rng(3)
    clean = _pooled(rng, 20, 0, 0.8, 12)
    detours = _pooled(rng, 20, 8, 0.8, 12)
    # A clean demonstration: the share falls from its hyper-prior mean 0.2 towards half of
    # it (its strength is the demonstration's own pairs), never below.
    assert 0.1 <= clean.shares[0] < 0.13
    # Eight wrong pairs of twenty (0.4), shrunk towards 0.2 by as many pseudo-pairs: 0.3.
    assert 0.27 < detours.shares[0] < 0.33
    # The others are errors: their share rises from 0.9.
    assert clean.shares[1] > 0.9 and detours.shares[1] > 0.9
    # The demonstrated pairs' posteriors start from the share, the others' from the prior.
    p0 = clean.prior_log_odds()
    assert p0[0, 0] == pytest.approx(math.log(clean.shares[0] / (1 - clean.shares[0])))
    assert p0[-1, 0] == 0.0
    lo = clean.log_odds() - clean.decoded_log_odds()
    assert np.allclose(lo, p0)
    # A demonstrated pair is never accepted on the pooled prior alone.
    assert clean.shares[0] > clean.accept


def test_pooled_prior_accepts_correct_pairs_sooner_and_distrusts_a_detoured_demo():
    rng = np.random.default_rng(4)
    mem = _pooled(rng, 20, 8, 0.8, 3)
    clean = _pooled(rng, 20, 0, 0.8, 3)
    flat = EvidenceMemory(40, 1, DecoderBelief.symmetric(0.8))
    for (i, _a), ps in mem.pair_decodings().items():
        for p in ps:
            flat.observe(i, 0, p)
    flat.refresh_belief()
    correct, wrong = range(8, 20), range(8)
    accepted = [sum(m.is_accepted(i, 0) for i in correct) for m in (mem, flat)]
    assert accepted[0] > accepted[1]
    # The wrong pairs keep the share above a clean demonstration's: their posteriors stay
    # higher than the same decodings would give in a clean one.
    assert mem.shares[0] > clean.shares[0] + 0.05
    decoded = mem.decoded_log_odds()[list(wrong), 0]
    clean_lo = math.log(clean.shares[0] / (1 - clean.shares[0]))
    assert np.all(mem.log_odds()[list(wrong), 0] > decoded + clean_lo)


def test_set_shares_checks_its_arguments():
    mem = EvidenceMemory(4, 1, DecoderBelief.symmetric(0.8))
    demo = np.array([[True], [True], [False], [False]])
    with pytest.raises(AgentInputError, match="mask"):
        mem.set_shares(np.zeros((3, 1), dtype=bool), (0.2, 0.9))
    with pytest.raises(AgentInputError, match="mask"):
        mem.set_shares(np.zeros((4, 1), dtype=bool), (0.2, 0.9))
    with pytest.raises(AgentInputError, match="share means"):
        mem.set_shares(demo, (0.0, 0.9))
    with pytest.raises(AgentInputError, match="strength"):
        mem.set_shares(demo, (0.2, 0.9), strength=0)
    mem.set_shares(demo, (0.2, 0.9))
    assert mem.pools_shares and mem.share_strength == 2 and mem.shares is None
    # Until decodings have estimated the shares every pair starts at the prior.
    assert mem.posterior_of(0, 0) == 0.5 == mem.posterior_of(2, 0)
    assert not mem.refresh_belief()
    mem.observe(0, 0, 0.0)
    assert mem.refresh_belief() and mem.shares is not None
    assert mem.prior_log_odds()[0, 0] < 0 == mem.prior_log_odds()[2, 0]


def test_with_fixed_rates_only_the_pooled_shares_are_estimated():
    told = DecoderBelief.symmetric(0.7)
    mem = EvidenceMemory(4, 1, told, estimate_accuracy=False)
    mem.set_shares(np.array([[True], [True], [False], [False]]), (0.2, 0.9))
    for i in range(4):
        for _ in range(6):
            mem.observe(i, 0, 0.0 if i < 2 else 1.0)
    assert mem.refresh_belief()
    assert mem.effective_belief == told
    assert mem.shares[0] < 0.2 and mem.shares[1] > 0.9
    share = mem.shares[0]
    assert mem.prior_log_odds()[0, 0] == pytest.approx(math.log(share / (1 - share)))


def test_a_decoder_that_may_be_at_chance_does_not_pool_the_prior():
    rng = np.random.default_rng(5)
    # 0.58/0.58 on few decodings: the lower bound of sens + spec − 1 is below 0.1.
    weak = _pooled(rng, 10, 0, 0.58, 2)
    assert weak.youden_lower <= 0.1 and weak.shares is not None
    assert np.all(weak.prior_log_odds() == 0.0)
    strong = _pooled(rng, 10, 0, 0.8, 6)
    assert strong.youden_lower > 0.1
    assert strong.prior_log_odds()[0, 0] < -1.0
