"""The online learner inside a session: belief from the model, placements, endings, summary."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from agent.errors import AgentInputError
from agent.errp_models import TrajectoryErrPModel
from agent.gridworld import GridWorld
from app.config import SessionConfig, override
from app.errors import UserError
from app.session.assembly import decoder_belief, load_demonstration, make_planner
from app.session.core import Pacing, SessionCore
from app.session.summary import build_summary

OP = {
    "threshold": 0.4,
    "sensitivity": 0.85,
    "sensitivity_ci95": [0.78, 0.9],
    "specificity": 0.88,
    "specificity_ci95": [0.83, 0.92],
    "n_error": 50,
    "n_correct": 150,
}


def run_core(config: SessionConfig, model, accuracy: float, seed: int = 0):
    """A whole online block on a made-up timeline, decisions from a noisy oracle."""
    rng = np.random.default_rng(seed)
    world = GridWorld()
    demo = load_demonstration(config, world)
    planner = make_planner(config, "online", world, demo, rng, model)
    oracle = TrajectoryErrPModel(world, demo, accuracy=accuracy, rng=np.random.default_rng(7))
    events: list[dict] = []
    clock = {"now": 0.0}
    core = SessionCore(
        world,
        planner,
        Pacing(move_interval=0.3, window_end=0.6, lead_in=0.0, iteration_pause=0.0),
        lambda marker: clock["now"],
        mode="online",
        demonstration=demo.pairs,
        log=events.append,
    )
    core.start(0.0)
    t = 0.0
    snapshots = []
    while not core.finished and t < 5000:
        clock["now"] = t
        core.tick(t)
        for r in core.records():
            if not r.resolved and t >= r.window_end:
                p = oracle.p_error(SimpleNamespace(state=r.state, action=r.action))
                core.deliver(r.move_id, p, t)
        if not snapshots or int(t) % 50 == 0 or core.message != snapshots[-1].message:
            snapshots.append(core.snapshot())
        t = round(t + 0.05, 6)
    return core, planner, events, snapshots, demo


def test_noisy_decoder_session_converges_with_placements_and_posteriors():
    model = SimpleNamespace(threshold=0.4, metrics={"operating_point": OP})
    # The oracle's decodings are hard 0/1 decisions: the agent reads them as such.
    config = override(SessionConfig(), irl_evidence="decisions")
    core, _planner, events, snaps, demo = run_core(config, model, 0.8)
    core.threshold = 0.4
    s = build_summary(core).to_dict()
    assert s["ending"] == "converged" and s["irl_stop_reason"] == "converged"
    # Told the operating point's point estimates, weighted by its epochs; then estimated.
    told = s["irl_belief_told"]
    assert (told["sensitivity"], told["specificity"]) == (0.85, 0.88)
    assert (told["n_error"], told["n_correct"]) == (50, 150)
    est = s["irl_belief_estimates"]
    assert est and est[-1]["watched"] == s["irl_watched_moves"]
    # The label (3 digits of the rates) and the estimates (rounded to 4) of the same belief.
    label = [float(v) for v in s["irl_belief"].split("/")] * 2
    assert label[-2:] == pytest.approx([est[-1]["sensitivity"], est[-1]["specificity"]], abs=1e-3)
    # The operator's window shows the estimate with each iteration.
    assert any("decoder estimate" in snap.message for snap in snaps)
    assert s["irl_watched_moves"] == s["moves"] == s["decoded_moves"]
    pairs = {(p["x"], p["y"], p["action"]): p for p in s["irl_pairs"]}
    assert sum(p["decodings"] for p in pairs.values()) == s["decoded_moves"]
    final = [p for p in s["irl_pairs"] if p["on_expert_path"]]
    assert len(final) == len(demo.pairs) and all(p["posterior"] < 0.05 for p in final)
    # Rollouts after the first start where the learner needs them: placements, not moves.
    placements = [e for e in events if e.get("event") == "placement"]
    assert placements and all("move" not in e for e in placements)
    # Every shown move, rate probes included, starts where the agent stands.
    assert 0 <= s["irl_probes"] <= s["irl_watched_moves"]
    here = None
    for e in events:
        if e.get("event") == "placement":
            here = core.world.state_index(e["x"], e["y"])
        elif e.get("event") == "move":
            assert here is None or e["state"] == here
            here = e["next_state"]
    iterations = [e for e in events if e.get("event") == "iteration"]
    assert {e["kind"] for e in iterations} >= {"expert", "policy"}
    # The grid shows the posterior of a pair, not its last decision.
    last = snaps[-1]
    assert last.pair_posteriors and set(last.pair_posteriors) <= set(
        last.evidence_by_state_action()
    )
    key, post = next(iter(last.pair_posteriors.items()))
    assert last.evidence_by_state_action()[key] == post


def test_watched_budget_ends_the_session_with_budget():
    config = override(SessionConfig(), irl_watched_budget=40, task_trajectory=3)
    core, _planner, _, _, _ = run_core(config, None, 0.7)
    s = build_summary(core).to_dict()
    assert s["ending"] == "budget" and s["irl_stop_reason"] == "budget"
    assert s["moves"] == 40 and not s["irl_converged"]
    assert "budget" in core.message


def test_belief_from_model_and_budget_in_minutes():
    assert decoder_belief(None).label == "0.8" and decoder_belief(None).threshold == 0.5
    old = SimpleNamespace(threshold=0.3, metrics={})  # a model without an operating point
    assert decoder_belief(old).threshold == 0.3 and decoder_belief(old).sensitivity == 0.8
    bad = SimpleNamespace(threshold=0.3, metrics={"operating_point": {"threshold": 0.3}})
    with pytest.raises(AgentInputError, match="operating point"):
        decoder_belief(bad)
    # Scores: the model's out-of-fold score model; one without it is a one-line refusal.
    sm = {"mean_error": 0.8, "mean_correct": -0.6, "sd": 1.1, "n_error": 50, "n_correct": 150}
    scored = SimpleNamespace(threshold=0.4, metrics={"operating_point": OP, "score_model": sm})
    assert decoder_belief(scored, scores=True).score_model == (0.8, -0.6, 1.1)
    assert decoder_belief(scored).score_model is None
    with pytest.raises(UserError, match="score model"):
        decoder_belief(SimpleNamespace(threshold=0.4, metrics={"operating_point": OP}), True)
    cfg = override(SessionConfig(), irl_budget_minutes=10.0, pacing_move_interval=1.5)
    assert cfg.irl.settings(cfg.pacing.move_interval).watched_budget == 400
    assert SessionConfig().irl.settings(1.5).watched_budget == 1500
