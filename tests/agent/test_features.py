"""The 26/25-dimensional binary feature map."""

from __future__ import annotations

import numpy as np
import pytest

from agent.errors import AgentInputError
from agent.features import FeatureMap
from agent.gridworld import UP, GridWorld


def test_names_and_sizes():
    w = GridWorld()
    f = FeatureMap(w)
    assert f.n_features == 26 and len(f.names) == 26
    assert f.names[0] == "x=-4" and f.names[4] == "x=0" and f.names[19] == "y=9"
    assert f.names[20:25] == (
        "action_left",
        "action_right",
        "action_up",
        "action_down",
        "action_final",
    )
    assert f.names[-1] == "ErrP" and f.errp_index == 25
    g = FeatureMap(w, use_errp=False)
    assert g.n_features == 25 and "ErrP" not in g.names and g.errp_index is None


def test_one_hot_vector():
    w = GridWorld()
    f = FeatureMap(w)
    phi = f(w.state_index(0, 9), UP, errp=1.0)
    on = {f.names[i] for i in np.flatnonzero(phi)}
    assert on == {"x=0", "y=9", "action_up", "ErrP"}
    assert set(np.unique(phi)) <= {0.0, 1.0}
    assert f(w.state_index(2, 3), 0, errp=0.25)[-1] == 0.25  # decoded probability
    with pytest.raises(AgentInputError):
        f(0, 0, errp=1.5)


def test_reward_table_and_expectations():
    w = GridWorld()
    f = FeatureMap(w)
    weights = np.zeros(26)
    weights[f.names.index("action_up")] = 1.0
    weights[-1] = -2.0
    errp = np.zeros((w.n_states, w.n_actions))
    errp[5, UP] = 1.0
    r = f.reward_table(weights, errp)
    assert r[0, UP] == 1.0 and r[5, UP] == -1.0 and r[0, 0] == 0.0
    moves = [(0, UP), (10, UP)]
    mu = f.expectations(moves, np.array([0.0, 1.0]), gamma=0.5)
    expected = f(0, UP, 0.0) + 0.5 * f(10, UP, 1.0)
    assert np.allclose(mu, expected)
