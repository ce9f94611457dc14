"""Runs on any world with any method through the experiment runner."""

from __future__ import annotations

import pytest

from agent.errors import AgentInputError
from agent.errp_models import DecoderSpec
from agent.experiment import ExperimentConfig, run_one
from agent.settings import IRLSettings
from agent.world_runs import needs_world_runs


def _config(method=None, algorithm="projection", max_iterations=1000, gamma=0.9, **kw):
    irl = IRLSettings(algorithm=algorithm, max_iterations=max_iterations, gamma=gamma)
    return ExperimentConfig(method=method, irl=irl, **kw)


def test_report_defaults_keep_their_code_path():
    assert not needs_world_runs(ExperimentConfig())
    assert not needs_world_runs(_config(algorithm="max-margin", solver="value-iteration"))
    assert needs_world_runs(ExperimentConfig(world="maze50"))
    assert needs_world_runs(_config(method="maxent"))
    assert needs_world_runs(ExperimentConfig(solver="lspi"))
    assert _config(method="deep-maxent").algorithm == "deep-maxent"


def test_unknown_method_is_refused():
    with pytest.raises(AgentInputError, match="method"):
        _config(method="gp-irl")


@pytest.mark.parametrize(
    ("method", "solver", "task"),
    [("deep-maxent", "value-iteration", "irl"), (None, "fitted-q", "online"),
     ("maxent", "value-iteration", "online")],
)
def test_world_run_records(method, solver, task):
    config = _config(method=method, task=task, trajectory=1, solver=solver,
                     errp_feature="evidence" if task == "online" else "naive",
                     max_iterations=40)
    rec = run_one(config, DecoderSpec(1.0, 1.0), 0)
    assert rec["follows_reachable"] == rec["reproduces_demo"]  # no loop in trajectory 1
    assert rec["iterations"] <= 40 and rec["watched_moves"] > 0
    if method == "deep-maxent":
        assert rec["feature_names"] == [] and rec["weights"] == []  # no weight per feature
    else:
        assert rec["feature_names"][-1] == "ErrP"
    again = run_one(config, DecoderSpec(1.0, 1.0), 0)
    assert again == rec  # seeded by the run's identity


def test_self_crossing_trajectory_counts_its_loop_erased_path():
    config = _config(method="deep-maxent", trajectory="3x", max_iterations=150)
    rec = run_one(config, None, 0)
    assert not rec["reproduces_demo"]  # no stationary policy can
    assert rec["follows_reachable"]


@pytest.mark.slow
def test_reach_world_runs():
    config = _config(method="deep-maxent", world="reach", gamma=0.98, max_iterations=60)
    rec = run_one(config, None, 0)
    assert rec["world"] == "reach" and rec["follows_reachable"]


def test_online_projection_on_another_world_is_the_online_learner(tmp_path):
    """``--task online`` with projection on a world file runs :class:`agent.online.OnlineIRL`
    (its stop rules, its evidence memory) on that world's features and solver."""
    world_file = tmp_path / "tiny.toml"
    world_file.write_text(
        '[world]\nname = "tiny"\nmap = ["....", ".#..", "...."]\nstart = [0, 0]\n'
        'goal = [3, 2]\nfeatures = "tabular"\n\n[[trajectory]]\nid = 1\n'
        "cells = [[0, 0], [1, 0], [2, 0], [3, 0], [3, 1], [3, 2]]\n",
        encoding="utf-8",
    )
    for solver in (None, "value-iteration", "lspi"):  # None: simulate's (no --solver online)
        kw = {} if solver is None else {"solver": solver}
        config = _config(task="online", world=str(world_file), trajectory=1,
                         errp_feature="evidence", max_iterations=200, **kw)
        rec = run_one(config, DecoderSpec(0.9, 0.9), 0)
        assert rec["stop_reason"] in ("converged", "stalled", "budget", "iterations", "chance")
        assert rec["watched_moves"] > 0
        if solver != "lspi":
            assert rec["stop_reason"] == "converged" and rec["follows_reachable"]


def test_deep_maxent_follows_the_self_crossing_path_with_a_noisy_decoder():
    """With ErrPs the loop of 3x is confirmed pair by pair; the crossing cut keeps the policy
    from circling it (without the cut most runs did, within 200 iterations)."""
    config = _config(method="deep-maxent", task="online", trajectory="3x",
                     errp_feature="evidence", max_iterations=200)
    for run in range(3):
        rec = run_one(config, DecoderSpec(0.7, 0.7), run)
        assert rec["follows_reachable"] and rec["converged"]
