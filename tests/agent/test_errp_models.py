"""Distance and trajectory ErrP oracles: ground truth and measured decoding noise."""

from __future__ import annotations

import numpy as np
import pytest

from agent.demonstrations import load_trajectory
from agent.errors import AgentInputError
from agent.errp_models import (
    DecoderSpec,
    DistanceErrPModel,
    TrajectoryErrPModel,
    parse_decoder,
)
from agent.errp_source import ErrPSource, Move
from agent.gridworld import DOWN, FINAL, LEFT, RIGHT, UP, GridWorld


def test_distance_model_truth():
    w = GridWorld()
    m = DistanceErrPModel(w)
    s = w.state_index(0, 0)
    assert not m.is_error(s, UP)
    assert m.is_error(s, DOWN)  # wall: distance unchanged
    assert m.is_error(s, LEFT) and m.is_error(s, RIGHT) and m.is_error(s, FINAL)
    assert not m.is_error(w.state_index(2, 5), LEFT)
    assert not m.is_error(w.goal_state, FINAL)
    assert m.is_error(w.goal_state, UP)  # clipped at the goal: not closer


def test_trajectory_model_truth():
    w = GridWorld()
    demo = load_trajectory(2, w)
    m = TrajectoryErrPModel(w, demo)
    assert not any(m.is_error(s, a) for s, a in demo.pairs)
    assert m.error_table.sum() == w.n_states * w.n_actions - len(demo.pairs)
    # Following the demonstration backwards is an error.
    s1, s2 = demo.pairs[3][0], int(w.next_state[demo.pairs[3]])
    back = int(np.flatnonzero(w.next_state[s2] == s1)[0])
    assert m.is_error(s2, back)
    # Only the world and the demonstrations are needed (the synthetic subject's use).
    assert TrajectoryErrPModel(w, [demo]).is_error(w.start_state, DOWN)


def test_backwards_clash_between_demonstrations_rejected():
    from agent.demonstrations import demonstration_from_cells

    w = GridWorld()
    a = demonstration_from_cells([[0, y] for y in range(10)], w, id=1)
    b = demonstration_from_cells(
        [[0, 0], [0, 1], [1, 1], [1, 2], [0, 2], [0, 1], [-1, 1]]
        + [[-1, y] for y in range(2, 10)]
        + [[0, 9]],
        w,
        id=2,
    )
    with pytest.raises(AgentInputError, match="opposite way"):
        TrajectoryErrPModel(w, [a, b])


@pytest.mark.parametrize("accuracy", [1.0, 0.9, 0.8, 0.7])
def test_accuracy_measured(accuracy):
    w = GridWorld()
    m = DistanceErrPModel(w, accuracy=accuracy, rng=np.random.default_rng(1))
    truth = m.error_table
    n = 20_000
    rng = np.random.default_rng(2)
    s = rng.integers(0, w.n_states, n)
    a = rng.integers(0, w.n_actions, n)
    reports = np.array([m.p_error(Move(i, int(s[i]), int(a[i]), 0)) for i in range(n)])
    acc = np.mean((reports == 1.0) == truth[s, a])
    # 5 binomial standard deviations.
    assert abs(acc - accuracy) <= 5 * np.sqrt(accuracy * (1 - accuracy) / n) + 1e-12


def test_sensitivity_specificity_measured():
    w = GridWorld()
    demo = load_trajectory(1, w)
    m = TrajectoryErrPModel(
        w, demo, sensitivity=0.7, specificity=0.95, rng=np.random.default_rng(3)
    )
    err = next((s, a) for s in range(w.n_states) for a in range(5) if m.is_error(s, a))
    ok = demo.pairs[0]
    n = 20_000
    sens = np.mean([m.observe(*err) for _ in range(n)])
    false_alarm = np.mean([m.observe(*ok) for _ in range(n)])
    assert abs(sens - 0.7) < 5 * np.sqrt(0.21 / n)
    assert abs(false_alarm - 0.05) < 5 * np.sqrt(0.0475 / n)
    assert np.allclose(m.expected_report()[err], 0.7)


def test_protocol_and_errors():
    w = GridWorld()
    m = DistanceErrPModel(w)
    assert isinstance(m, ErrPSource)
    assert m.p_error(Move(1, w.start_state, UP, 0)) == 0.0
    with pytest.raises(AgentInputError, match="rng"):
        DistanceErrPModel(w, accuracy=0.9)
    with pytest.raises(AgentInputError, match="not in"):
        DecoderSpec(1.2, 0.5)


def test_parse_decoder():
    assert parse_decoder("none") is None
    assert parse_decoder("0.9") == DecoderSpec(0.9, 0.9)
    assert parse_decoder("0.7/0.95").label == "0.7/0.95"
    for bad in ("high", "1.5", "0.7/2", "0.1/0.2/0.3"):
        with pytest.raises(AgentInputError, match="--errp"):
            parse_decoder(bad)
