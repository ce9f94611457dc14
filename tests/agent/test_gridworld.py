"""Gridworld transitions, indexing and reproducibility."""

from __future__ import annotations

import numpy as np
import pytest

from agent.errors import AgentInputError
from agent.gridworld import ACTIONS, DOWN, FINAL, LEFT, RIGHT, UP, GridWorld
from app.streams.markers import ACTIONS as MARKER_ACTIONS


def test_default_layout_and_action_order():
    w = GridWorld()
    assert ACTIONS == MARKER_ACTIONS
    assert (w.x_min, w.x_max, w.y_min, w.y_max) == (-4, 5, 0, 9)
    assert w.n_states == 100 and w.n_actions == 5
    assert w.coords(w.start_state) == (0, 0) and w.coords(w.goal_state) == (0, 9)


def test_index_roundtrip_and_bounds():
    w = GridWorld()
    for s in range(w.n_states):
        assert w.state_index(*w.coords(s)) == s
    assert np.array_equal(w.all_coords()[17], w.coords(17))
    with pytest.raises(AgentInputError, match="outside the grid"):
        w.state_index(6, 0)


def test_moves_and_clipping():
    w = GridWorld()
    s = w.state_index(0, 0)
    assert w.coords(w.next_state[s, UP]) == (0, 1)
    assert w.coords(w.next_state[s, RIGHT]) == (1, 0)
    assert w.coords(w.next_state[s, LEFT]) == (-1, 0)
    assert w.next_state[s, DOWN] == s  # clipped at the bottom wall
    corner = w.state_index(-4, 9)
    assert w.next_state[corner, LEFT] == corner and w.next_state[corner, UP] == corner
    assert np.array_equal(w.next_state[:, FINAL], np.arange(w.n_states))
    assert not w.next_state.flags.writeable


def test_step_final_ends_episode():
    w = GridWorld()
    assert w.reset(seed=3) == w.start_state
    r = w.step(UP)
    assert r == type(r)(state=w.state_index(0, 1), done=False)
    assert w.step(FINAL).done
    with pytest.raises(RuntimeError):
        w.step(UP)


def test_same_seed_rollouts_identical():
    w = GridWorld()

    def episode(seed: int) -> list[int]:
        rng = np.random.default_rng(seed)
        states = [w.reset(seed=seed)]
        for a in rng.integers(0, 4, size=40):
            states.append(w.step(int(a)).state)
        return states

    assert episode(7) == episode(7)
    assert episode(7) != episode(8)


def test_configurable_size_start_goal():
    w = GridWorld(width=3, height=2, x_min=0, y_min=0, start=(2, 1), goal=(0, 0))
    assert w.n_states == 6 and w.coords(w.start_state) == (2, 1)
    assert w.coords(w.next_state[w.start_state, RIGHT]) == (2, 1)
    with pytest.raises(AgentInputError, match="goal"):
        GridWorld(goal=(0, 10))


def test_rollout_stops_at_final_or_cap():
    w = GridWorld()
    up = np.full(w.n_states, UP)
    assert len(w.rollout(up, 15)) == 15
    pol = up.copy()
    pol[w.state_index(0, 3)] = FINAL
    moves = w.rollout(pol, 50)
    assert moves[-1] == (w.state_index(0, 3), FINAL) and len(moves) == 4
