"""Expert path search and the LP that says when a demonstration can be exactly optimal."""

from __future__ import annotations

import numpy as np
import pytest

from agent.decoder_belief import DecoderBelief
from agent.demonstrations import corrupt_demonstration, load_trajectory, loop_erased
from agent.errp_models import TrajectoryErrPModel
from agent.evidence import EvidenceMemory
from agent.expert import most_plausible_path, pair_costs
from agent.features import FeatureMap
from agent.gridworld import GridWorld
from agent.optimality import demonstration_weights, feature_table
from agent.value_iteration import solve_q


def costs(world, memory, demo):
    return pair_costs(memory.log_odds(), memory.prior, demo.pairs, 0.1, 0.99)


def test_without_evidence_the_expert_is_the_demonstration_or_its_loop_free_part():
    w = GridWorld()
    mem = EvidenceMemory(w.n_states, w.n_actions, DecoderBelief.symmetric(0.8))
    for traj in (1, 2, 3):
        demo = load_trajectory(traj, w)
        assert most_plausible_path(w, costs(w, mem, demo)) == list(demo.pairs)
    crossing = load_trajectory("3x", w)
    cut = loop_erased(crossing, w)
    assert most_plausible_path(w, costs(w, mem, crossing)) == list(cut.pairs)
    assert len(cut.pairs) < len(crossing.pairs) and set(cut.pairs) <= set(crossing.pairs)


def test_decoded_detours_drop_out_and_false_alarms_do_not():
    w = GridWorld()
    intended = load_trajectory(1, w)
    demo = corrupt_demonstration(intended, 0.2, w, np.random.default_rng(0))
    mem = EvidenceMemory(w.n_states, w.n_actions, DecoderBelief.symmetric(0.8))
    oracle = TrajectoryErrPModel(w, [intended])
    for s, a in demo.pairs:  # each demonstrated move decoded three times, perfectly
        for _ in range(3):
            mem.observe(s, a, float(oracle.is_error(s, a)))
    assert most_plausible_path(w, costs(w, mem, demo)) == list(intended.pairs)
    # Three false alarms on one correct demonstrated move do not make the agent leave it.
    mem2 = EvidenceMemory(w.n_states, w.n_actions, DecoderBelief.symmetric(0.8))
    s, a = intended.pairs[4]
    for _ in range(3):
        mem2.observe(s, a, 1.0)
    assert most_plausible_path(w, costs(w, mem2, intended)) == list(intended.pairs)


@pytest.mark.parametrize("traj", [1, 2, 3])
def test_no_weight_vector_makes_a_demonstration_exactly_optimal_without_errp(traj):
    w = GridWorld()
    demo = load_trajectory(traj, w)
    # Position and action features alone: the LP (V ≥ Bellman backup, equality and a unit
    # margin along the path) is infeasible — no w of any size reproduces the demonstration.
    assert demonstration_weights(w, demo, feature_table(FeatureMap(w, use_errp=False))) is None
    # With a perfect ErrP feature it is feasible, and the weights found do reproduce it.
    phi = feature_table(FeatureMap(w), TrajectoryErrPModel(w, [demo]).error_table)
    weights = demonstration_weights(w, demo, phi)
    assert weights is not None
    q, _, _ = solve_q(phi @ weights, w.next_state, 0.9, 1e-10, 5000)
    assert w.rollout(q.argmax(axis=1), 100) == list(demo.pairs)


def test_a_self_crossing_demonstration_is_never_exactly_optimal():
    w = GridWorld()
    demo = load_trajectory("3x", w)
    phi = feature_table(FeatureMap(w), TrajectoryErrPModel(w, [demo]).error_table)
    assert demonstration_weights(w, demo, phi) is None
