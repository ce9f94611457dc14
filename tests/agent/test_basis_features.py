"""Sparse feature maps: the report's construction on any grid, RBFs, the ErrP feature."""

from __future__ import annotations

import numpy as np
import pytest

from agent.basis_features import make_features, rbf_basis
from agent.errors import AgentInputError
from agent.features import FeatureMap
from agent.gridworld import GridWorld


def test_report_features_equal_the_report_map():
    w = GridWorld()
    ours, theirs = make_features("report", w), FeatureMap(w)
    assert ours.names == theirs.names and ours.n_features == 26
    assert np.array_equal(ours.base, theirs.base)
    weights = np.random.default_rng(0).normal(size=26)
    errp = np.random.default_rng(1).random((w.n_states, w.n_actions))
    assert np.allclose(ours.reward_table(weights, errp), theirs.reward_table(weights, errp))
    moves = [(w.start_state, 2), (w.state_index(0, 1), 4)]
    vals = np.array([0.0, 1.0])
    assert np.allclose(ours.expectations(moves, vals, 0.9), theirs.expectations(moves, vals, 0.9))
    assert np.allclose(ours(5, 3, 0.5), theirs(5, 3, 0.5))


def test_visitation_expectations_of_a_path_equal_its_discounted_sum():
    w = GridWorld()
    f = make_features("rbf", w)
    moves = [(w.start_state, 2), (w.state_index(0, 1), 2), (w.state_index(0, 2), 4)]
    d = np.zeros((w.n_states, w.n_actions))
    for t, (s, a) in enumerate(moves):
        d[s, a] += 0.9**t
    errp = np.zeros_like(d)
    assert np.allclose(f.visitation_expectations(d, errp), f.expectations(moves, np.zeros(3), 0.9))


def test_rbf_basis_grows_with_the_grid_and_stays_sparse():
    small = GridWorld(width=20, height=20, x_min=0, y_min=0, start=(0, 0), goal=(19, 19))
    big = GridWorld(width=200, height=200, x_min=0, y_min=0, start=(0, 0), goal=(199, 199))
    psi_s, _ = rbf_basis(small, spacing=4)
    psi_b, names = rbf_basis(big, spacing=4)
    assert psi_b.shape[1] > 50 * psi_s.shape[1] and len(names) == psi_b.shape[1]
    assert psi_b.nnz / psi_b.shape[0] < 20  # a few centres per cell
    assert (psi_b.sum(axis=1) > 0).all()
    assert make_features("rbf", big).names[-1] == "ErrP"


def test_unknown_feature_set():
    with pytest.raises(AgentInputError, match="feature set"):
        make_features("fourier", GridWorld())
