"""Active queries for weak decoders: the information criterion and the probes it adds."""

from __future__ import annotations

from itertools import pairwise
from pathlib import Path

import numpy as np
import pytest

from agent.decoder_belief import DecoderBelief
from agent.demonstrations import load_trajectory
from agent.errors import AgentInputError
from agent.errp_models import TrajectoryErrPModel
from agent.errp_source import Move
from agent.evidence import EvidenceMemory
from agent.gridworld import FINAL, GridWorld
from agent.online import OnlineIRL, run_online
from agent.rate_probes import RateInformation, probe_candidates
from agent.settings import IRLSettings

LONG_PATHS = Path(__file__).parents[2] / "bench" / "data" / "long_paths.toml"


def _memory(belief: DecoderBelief, path: list[tuple[int, int]], rng: np.random.Generator):
    """A memory whose path pairs (probably correct) were each decoded 30 times at 60 %."""
    label = np.full((10, 5), 0.9)
    for pair in path:
        label[pair] = 0.1
    mem = EvidenceMemory(10, 5, belief, label_prior=label)
    for pair in path:
        for _ in range(30):
            mem.observe(*pair, float(rng.random() < 0.4))
    mem.refresh_belief()
    return mem


PATH = [(0, 1), (1, 1), (2, 1), (3, 1)]


def test_an_undecoded_likely_error_tells_more_about_the_rates_than_a_quiet_one():
    mem = _memory(DecoderBelief.symmetric(0.6), PATH, np.random.default_rng(0))
    for _ in range(6):
        mem.observe(5, 2, 0.0)  # a pair off the path, quiet six times: maybe not an error
    mem.refresh_belief()
    info = RateInformation(mem, PATH)
    fresh, quiet = info.through_rates(6, 2), info.through_rates(5, 2)
    assert fresh > quiet > 0
    # Off the demonstration the label prior says "error": what it says about the rates is
    # about the sensitivity, which the path's decodings leave loose.
    assert info.through_rates(6, 2) > info.through_rates(*PATH[0])


def test_a_probe_is_worth_its_move_only_while_the_rates_are_loose():
    rng = np.random.default_rng(1)
    loose = _memory(DecoderBelief.symmetric(0.6), PATH, rng)
    tight = _memory(
        DecoderBelief(0.6, 0.6, n_error=1e5, n_correct=1e5), PATH, np.random.default_rng(1)
    )
    candidates = [("after", (4, 2)), ("after", (4, 3))]
    piece = PATH[1:3]
    choice = RateInformation(loose, PATH).worth_showing(piece, candidates)
    assert choice is not None and choice in candidates
    assert RateInformation(tight, PATH).worth_showing(piece, candidates) is None


def test_the_score_model_has_the_same_criterion():
    belief = DecoderBelief(0.62, 0.62, score_model=(0.3, -0.3, 1.0))
    mem = _memory(belief, PATH, np.random.default_rng(2))
    info = RateInformation(mem, PATH)
    assert info.var.shape == (2,) and np.all(info.var > 0)
    assert info.through_rates(6, 2) > 0


def test_probe_candidates_keep_the_rollout_contiguous():
    world = GridWorld()
    demo = load_trajectory(1, world)
    piece = list(demo.pairs)[2:5]
    excluded = frozenset(demo.pairs) | set(piece)
    cands = probe_candidates(world.next_state, piece, excluded, FINAL)
    assert {w for w, _ in cands} == {"before", "after"}
    end = int(world.next_state[piece[-1]])
    for where, (s, a) in cands:
        assert a != FINAL and (s, a) not in excluded
        assert int(world.next_state[s, a]) != s
        if where == "before":
            assert int(world.next_state[s, a]) == piece[0][0]
        else:
            assert s == end
    # Nothing after `final`.
    last = list(demo.pairs)[-2:]
    assert all(w == "before" for w, _ in probe_candidates(world.next_state, last, excluded, FINAL))


def _weak_run(seed: int, probes: bool, pooled_prior: bool = True):
    world = GridWorld()
    demo = load_trajectory("h21", world, LONG_PATHS)
    irl = OnlineIRL(
        world,
        [demo],
        belief=DecoderBelief.symmetric(0.6),
        rng=np.random.default_rng(seed),
        rate_probes=probes,
        pooled_prior=pooled_prior,
    )
    src = TrajectoryErrPModel(world, [demo], accuracy=0.6, rng=np.random.default_rng(10**6 + seed))
    return irl, run_online(irl, src, world), demo


@pytest.mark.slow  # two learner runs at 60 % on a 21-move path, ~10 s of CPU
def test_probes_rescue_a_weak_decoder_run_that_runs_out_of_budget_without_them():
    # Every pair from 0.5: the run needs ~40 decodings a pair and its sensitivity estimate
    # ends low.
    irl_off, off, demo = _weak_run(5003, probes=False, pooled_prior=False)
    assert off.stop_reason == "budget" and irl_off.probes == 0
    irl_on, on, _ = _weak_run(5003, probes=True, pooled_prior=False)
    assert on.converged and on.final_path == list(demo.pairs)
    assert irl_on.probes > 0
    decoded = irl_on.memory.pair_decodings()
    assert sum(map(len, decoded.values())) == on.watched_moves


def test_every_rollout_with_a_probe_is_one_contiguous_piece():
    world = GridWorld()
    demo = load_trajectory("h21", world, LONG_PATHS)
    irl = OnlineIRL(
        world, [demo], belief=DecoderBelief.symmetric(0.6), rng=np.random.default_rng(7),
        watched_budget=300, rate_probes=True, pooled_prior=False,
    )  # fmt: skip
    src = TrajectoryErrPModel(world, [demo], accuracy=0.6, rng=np.random.default_rng(8))
    probed = 0
    while not irl.done:
        before = irl.probes
        moves = irl.plan_rollout()
        probed += irl.probes > before
        if moves:
            assert irl.start_state == moves[0][0]
        for (s, a), (s2, _) in pairwise(moves):
            assert int(world.next_state[s, a]) == s2
        for s, a in moves:
            irl.observe(s, a, src.p_error(Move(irl.next_move_id(), s, a, world.next_state[s, a])))
        irl.end_iteration()
    assert probed > 0


def test_the_settings_switch_the_probes_on_and_refuse_a_non_boolean():
    world = GridWorld()
    demo = load_trajectory(1, world)
    rng = np.random.default_rng(0)
    assert not OnlineIRL(world, [demo], rng=rng).rate_probes  # off by default
    on = OnlineIRL.from_settings(world, [demo], IRLSettings(rate_probes=True), rng=rng)
    assert on.rate_probes
    with pytest.raises(AgentInputError, match="rate_probes"):
        IRLSettings(rate_probes="yes")
