"""Projection and max-margin steps, reproducibility, and the report's trajectory-1 result."""

from __future__ import annotations

import numpy as np
import pytest

from agent.demonstrations import load_trajectory
from agent.errors import AgentInputError
from agent.errp_models import TrajectoryErrPModel
from agent.features import FeatureMap
from agent.gridworld import GridWorld
from agent.irl import (
    IRLLoop,
    MaxMarginUpdater,
    ProjectionUpdater,
    expert_feature_expectations,
    run_irl,
)
from agent.qlearning import QLearningSolver


def test_projection_step_hand_computed():
    up = ProjectionUpdater(np.array([1.0, 1.0]))
    t, w = up.add(np.array([0.0, 0.0]))  # μ̄_0 = μ_0
    assert np.isclose(t, np.sqrt(2)) and np.allclose(w, [1, 1])
    # μ̄_1 = (0,0) + [(2,0)·(1,1) / 4] (2,0) = (1, 0)
    t, w = up.add(np.array([2.0, 0.0]))
    assert np.allclose(up.mu_bar, [1, 0]) and np.isclose(t, 1.0) and np.allclose(w, [0, 1])
    # d = (0, 2), step = (0,2)·(0,1) / 4 = 0.5 -> μ̄ = (1, 1) = μ_E
    t, _ = up.add(np.array([1.0, 2.0]))
    assert np.isclose(t, 0.0)


def test_max_margin_hand_computed():
    mm = MaxMarginUpdater(np.array([0.0, 2.0]))
    mm.add(np.array([0.0, 0.0]))
    t, w = mm.add(np.array([2.0, 0.0]))
    assert np.isclose(t, 2.0) and np.allclose(w, [0, 2])  # closest hull point (0, 0)
    t, w = mm.add(np.array([2.0, 2.0]))
    # Closest point of the triangle to (0, 2) is (1, 1) on the diagonal edge.
    assert np.isclose(t, np.sqrt(2), atol=1e-6)
    assert np.allclose(w / np.linalg.norm(w), [-1 / np.sqrt(2), 1 / np.sqrt(2)], atol=1e-6)
    assert np.isclose(mm.lambdas.sum(), 1.0)


def test_expert_expectations():
    w = GridWorld()
    demo = load_trajectory(1, w)
    f = FeatureMap(w)
    mu = expert_feature_expectations([demo], f, 0.9)
    assert np.isclose(mu[f.names.index("x=0")], (1 - 0.9**10) / 0.1)
    assert np.isclose(mu[f.names.index("action_final")], 0.9**9)
    assert mu[-1] == 0.0


def run(traj, accuracy, seed, **kw):
    w = GridWorld()
    demo = load_trajectory(traj, w)
    src = None
    if accuracy is not None:
        src = TrajectoryErrPModel(w, demo, accuracy=accuracy, rng=np.random.default_rng(seed + 99))
    return run_irl(w, demo, src, rng=np.random.default_rng(seed), **kw)


def test_same_seed_reproducible():
    a = run(1, 0.8, seed=4, max_iterations=60)
    b = run(1, 0.8, seed=4, max_iterations=60)
    c = run(1, 0.8, seed=5, max_iterations=60)
    assert a.t_history == b.t_history and a.env_steps == b.env_steps
    assert np.array_equal(a.weights, b.weights)
    assert a.t_history != c.t_history


def test_trajectory1_errp_converges_with_strong_negative_errp_weight():
    for seed in range(5):
        rec = run(1, 1.0, seed)
        assert rec.converged and rec.reproduces_demo and rec.iterations < 100
        top3 = np.argsort(-np.abs(rec.weights))[:3]
        assert rec.feature_names.index("ErrP") in top3
        assert rec.weights[-1] < -0.2


def test_qlearning_inner_solver_and_max_margin():
    rec = run(1, 1.0, seed=1, solver=QLearningSolver(), max_iterations=50)
    assert rec.converged and rec.env_steps > 10 * rec.iterations
    mm = run(2, 1.0, seed=1, algorithm="max-margin", max_iterations=200)
    assert mm.converged and mm.reproduces_demo


def test_bad_arguments():
    w = GridWorld()
    demo = load_trajectory(1, w)
    with pytest.raises(AgentInputError, match="gamma"):
        IRLLoop(w, demo, rng=np.random.default_rng(0), gamma=1.0)
    with pytest.raises(AgentInputError, match="algorithm"):
        IRLLoop(w, demo, rng=np.random.default_rng(0), algorithm="svm")
    with pytest.raises(AgentInputError, match="Generator"):
        IRLLoop(w, demo, rng=0)
