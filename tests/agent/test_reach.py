"""The two-link arm reaching task."""

from __future__ import annotations

import numpy as np
import pytest

from agent.errors import AgentInputError
from agent.gridworld import FINAL
from agent.reach import ReachErrPModel, ReachTask
from agent.worlds import load_world


def test_kinematics_round_trip_and_demonstration_is_correct():
    task = ReachTask()
    angles = task.inverse_kinematics(*task.target)
    hand = task.forward_kinematics(np.radians(np.array([angles])))[0]
    assert np.allclose(hand, task.target, atol=1e-9)
    demo = task.demonstration
    assert demo.pairs[-1] == (task.world.goal_state, FINAL)
    assert task.is_success(list(demo.pairs))
    # The hand stays within the tolerance of the straight segment all along.
    pts = task.hand[[s for s, _ in demo.pairs]]
    assert task.progress(pts)[1].max() <= task.tolerance


def test_errp_model_flags_leaving_the_tube_and_wrong_final():
    task = ReachTask()
    model = ReachErrPModel(task)
    s0 = task.world.start_state
    assert model.is_error(s0, FINAL)
    assert not model.is_error(task.world.goal_state, FINAL)
    s, a = task.demonstration.pairs[0]
    assert not model.is_error(s, a)
    assert model.error_table.sum() > 0.9 * model.error_table.size


def test_unreachable_target_fails_with_one_line():
    with pytest.raises(AgentInputError, match="out of the arm's reach"):
        ReachTask(target=(1.0, 1.0))


def test_reach_world_spec(tmp_path):
    spec = load_world("reach")
    fmap = spec.feature_map(True)
    assert fmap.names[0].startswith("hand(") and fmap.names[-1] == "ErrP"
    f = tmp_path / "arm.toml"
    f.write_text('[world]\nkind = "reach"\ntarget = [0.1, 0.4]\nstep_deg = 5\n', encoding="utf-8")
    other = load_world(str(f))
    assert other.world.n_states < spec.world.n_states
    f.write_text('[world]\nkind = "reach"\nelbow = 3\n', encoding="utf-8")
    with pytest.raises(AgentInputError, match="not reach settings"):
        load_world(str(f))
