"""Runs on any world with any method through the experiment runner."""

from __future__ import annotations

import pytest

from agent.errors import AgentInputError
from agent.errp_models import DecoderSpec
from agent.experiment import ExperimentConfig, run_one
from agent.world_runs import needs_world_runs


def test_report_defaults_keep_their_code_path():
    assert not needs_world_runs(ExperimentConfig())
    assert not needs_world_runs(ExperimentConfig(solver="qlearning", algorithm="max-margin"))
    assert needs_world_runs(ExperimentConfig(world="maze50"))
    assert needs_world_runs(ExperimentConfig(algorithm="maxent"))
    assert needs_world_runs(ExperimentConfig(solver="lspi"))


def test_unknown_algorithm_is_refused():
    with pytest.raises(AgentInputError, match="algorithm"):
        ExperimentConfig(algorithm="gp-irl")


@pytest.mark.parametrize(
    ("algorithm", "solver", "task"),
    [("deep-maxent", "value-iteration", "irl"), ("projection", "fitted-q", "online"),
     ("maxent", "value-iteration", "online")],
)
def test_world_run_records(algorithm, solver, task):
    config = ExperimentConfig(task=task, trajectory=1, algorithm=algorithm, solver=solver,
                              errp_feature="evidence" if task == "online" else "naive",
                              max_iterations=40)
    rec = run_one(config, DecoderSpec(1.0, 1.0), 0)
    assert rec["follows_reachable"] == rec["reproduces_demo"]  # no loop in trajectory 1
    assert rec["iterations"] <= 40 and rec["watched_moves"] > 0
    if algorithm == "deep-maxent":
        assert rec["feature_names"] == [] and rec["weights"] == []  # no weight per feature
    else:
        assert rec["feature_names"][-1] == "ErrP"
    again = run_one(config, DecoderSpec(1.0, 1.0), 0)
    assert again == rec  # seeded by the run's identity


def test_self_crossing_trajectory_counts_its_loop_erased_path():
    config = ExperimentConfig(trajectory="3x", algorithm="deep-maxent", max_iterations=150)
    rec = run_one(config, None, 0)
    assert not rec["reproduces_demo"]  # no stationary policy can
    assert rec["follows_reachable"]


@pytest.mark.slow
def test_reach_world_runs():
    config = ExperimentConfig(world="reach", algorithm="deep-maxent", gamma=0.98,
                              max_iterations=60)
    rec = run_one(config, None, 0)
    assert rec["world"] == "reach" and rec["follows_reachable"]
