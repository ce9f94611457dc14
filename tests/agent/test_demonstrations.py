"""Trajectories file: the packaged trajectories and the validator's messages."""

from __future__ import annotations

import numpy as np
import pytest

from agent.demonstrations import (
    corrupt_demonstration,
    demonstration_from_cells,
    load_demonstrations,
    load_trajectory,
    loop_erased,
)
from agent.errors import AgentInputError
from agent.errp_models import TrajectoryErrPModel
from agent.gridworld import ACTIONS, FINAL, GridWorld


def test_packaged_trajectories():
    w = GridWorld()
    demos = load_demonstrations(w)
    assert set(demos) >= {1, 2, 3}
    t1, t2, t3 = demos[1], demos[2], demos[3]
    assert all(x == 0 for x, _ in t1.cells) and t1.n_moves == 9
    for d in (t1, t2, t3):
        assert d.cells[0] == w.start and d.cells[-1] == w.goal
        assert d.pairs[-1] == (w.goal_state, FINAL)
    moves2 = {ACTIONS[a] for _, a in t2.pairs[:-1]}
    assert len(moves2) == 3 and len({x for x, _ in t2.cells}) > 1
    moves3 = {ACTIONS[a] for _, a in t3.pairs[:-1]}
    assert t3.n_moves >= 25 and moves3 == {"left", "right", "up", "down"}


@pytest.mark.parametrize(
    ("cells", "message"),
    [
        ([[0, 0], [0, 1], [0, 3]], "skips cells"),
        ([[0, 0], [1, 1]], "skips cells"),
        ([[0, 0], [0, 0], [0, 1]], "stays in place"),
        ([[0, 1], [0, 2]], "does not start at the start"),
        ([[0, 0], [-1, 0], [-2, 0], [-3, 0], [-4, 0], [-5, 0]], "leaves the grid"),
        ([[0, 0], [0, 1]], "does not end at the goal"),
        ([[0, 0], "up"], "expected a pair of integers"),
    ],
)
def test_validator_messages(cells, message):
    w = GridWorld()
    with pytest.raises(AgentInputError, match=message) as exc:
        demonstration_from_cells(cells, w, id=7)
    assert "\n" not in str(exc.value) and "trajectory 7" in str(exc.value)


def test_file_errors(tmp_path):
    bad = tmp_path / "t.toml"
    bad.write_text("[[trajectory]]\nid = 1\ncells = [[0, 0], [0, 2]]\n")
    with pytest.raises(AgentInputError, match="skips cells"):
        load_demonstrations(path=bad)
    bad.write_text("this is = not toml [")
    with pytest.raises(AgentInputError, match="not valid TOML"):
        load_demonstrations(path=bad)
    with pytest.raises(AgentInputError, match="not found"):
        load_demonstrations(path=tmp_path / "missing.toml")
    with pytest.raises(AgentInputError, match="choose one of 1, 2, 3"):
        load_trajectory(9)


def test_self_crossing_variant_and_named_ids():
    w = GridWorld()
    t3x = load_trajectory("3x", w)
    assert load_demonstrations(w)["3x"] is not None and load_trajectory("3", w).id == 3
    assert t3x.cells.count((0, 3)) == 2 and len(set(t3x.cells)) == len(t3x.cells) - 1
    cut = loop_erased(t3x, w)
    assert cut.cells.count((0, 3)) == 1 and set(cut.pairs) <= set(t3x.pairs)
    assert loop_erased(load_trajectory(3, w), w) == load_trajectory(3, w)


@pytest.mark.parametrize("traj", [1, 2, 3])
def test_corrupted_demonstrations_are_valid_detours_the_errp_model_rejects(traj):
    w = GridWorld()
    intended = load_trajectory(traj, w)
    oracle = TrajectoryErrPModel(w, [intended])
    for seed in range(5):
        demo = corrupt_demonstration(intended, 0.2, w, np.random.default_rng(seed))
        again = corrupt_demonstration(intended, 0.2, w, np.random.default_rng(seed))
        assert demo == again  # seeded
        detours = (demo.n_moves - intended.n_moves) // 2
        assert detours == max(1, round(0.2 * intended.n_moves)) or traj == 3
        assert detours >= 1 and len(set(demo.cells)) == len(demo.cells)
        # Each detour adds three moves off the intended path, the first always an error.
        wrong = [p for p in demo.pairs if oracle.is_error(*p)]
        assert len(wrong) >= detours
        assert set(demo.pairs) - set(wrong) <= set(intended.pairs)
    assert corrupt_demonstration(intended, 0.0, w, np.random.default_rng(0)) == intended
    with pytest.raises(AgentInputError, match="demo-corruption"):
        corrupt_demonstration(intended, 1.5, w, np.random.default_rng(0))
