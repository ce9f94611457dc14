"""Worlds as data: obstacles, world TOML files, packaged worlds, the generator recipe."""

from __future__ import annotations

import numpy as np
import pytest

from agent.demonstrations import load_demonstrations
from agent.errors import AgentInputError
from agent.gridworld import DOWN, FINAL, LEFT, RIGHT, UP, GridWorld
from agent.world_generation import packaged_world_texts
from agent.worlds import load_world, packaged_path, render


def test_obstacles_block_moves_and_keep_the_default_table():
    w = GridWorld(width=3, height=3, x_min=0, y_min=0, start=(0, 0), goal=(2, 2),
                  obstacles=frozenset({(1, 0)}))
    s = w.start_state
    assert w.next_state[s, RIGHT] == s  # into the obstacle: stays
    assert w.next_state[s, UP] == w.state_index(0, 1)
    assert w.next_state[s, LEFT] == s and w.next_state[s, FINAL] == s
    # The report's world is unchanged: moves clipped at the walls only.
    d = GridWorld()
    assert d.next_state[d.start_state, DOWN] == d.start_state
    assert d.next_state[d.start_state, UP] == d.state_index(0, 1)
    assert d.layout[-1] == ()


def test_start_on_an_obstacle_is_refused():
    with pytest.raises(AgentInputError, match="obstacle"):
        GridWorld(width=2, height=2, x_min=0, y_min=0, start=(0, 0), goal=(1, 1),
                  obstacles=frozenset({(0, 0)}))


def test_world_file_round_trip(tmp_path):
    f = tmp_path / "w.toml"
    f.write_text(
        '[world]\nname = "tiny"\nmap = ["...", ".#.", "..."]\nstart = [0, 0]\n'
        'goal = [2, 2]\ngamma = 0.95\n\n[[trajectory]]\nid = 1\n'
        "cells = [[0, 0], [1, 0], [2, 0], [2, 1], [2, 2]]\n",
        encoding="utf-8",
    )
    spec = load_world(str(f))
    assert spec.name == "tiny" and spec.gamma == 0.95
    assert spec.world.obstacles == frozenset({(1, 1)})
    assert spec.demonstration(1).n_moves == 4
    assert render(spec.world).splitlines()[1] == ".#."


def test_demonstration_through_an_obstacle_is_refused(tmp_path):
    f = tmp_path / "w.toml"
    f.write_text(
        '[world]\nmap = ["..", "#."]\nstart = [1, 0]\ngoal = [0, 1]\n\n[[trajectory]]\n'
        "id = 1\ncells = [[1, 0], [0, 0], [0, 1]]\n",
        encoding="utf-8",
    )
    with pytest.raises(AgentInputError, match="obstacle"):
        load_world(str(f))


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ('[world]\nmap = ["..", "x."]\n', "use '#' and '.'"),
        ("[world]\nwidth = 3\n", "needs width and height"),
        ('[world]\nwidth = 2\nheight = 2\ngamma = 1.5\n', "gamma"),
        ('[world]\nwidth = 2\nheight = 2\nfeatures = "fourier"\n', "features"),
        ("[world]\nwidth = 100000\nheight = 100000\n", "more than the 250000"),
    ],
)
def test_bad_world_files_fail_with_one_line(tmp_path, text, message):
    f = tmp_path / "bad.toml"
    f.write_text(text + '\n[[trajectory]]\nid = 1\ncells = [[0, 0]]\n', encoding="utf-8")
    with pytest.raises(AgentInputError, match=message):
        load_world(str(f))


def test_unknown_world_name():
    with pytest.raises(AgentInputError, match="packaged world"):
        load_world("maze51")


def test_packaged_files_are_their_recipe():
    for name, text in packaged_world_texts().items():
        assert packaged_path(name).read_text(encoding="utf-8") == text


def test_packaged_large_worlds():
    maze = load_world("maze50")
    assert maze.world.n_states == 2500 and len(maze.world.obstacles) > 1000
    demo = maze.demonstration(None)
    assert demo.n_moves > 300 and len(set(demo.cells)) == len(demo.cells)
    open_ = load_world("open200")
    assert open_.world.n_states == 40000 and not open_.world.obstacles
    assert open_.demonstration(1).n_moves == 398
    # The report's trajectories load on the report world as before.
    report = load_world("report")
    assert report.demonstrations.keys() == load_demonstrations().keys()
    assert np.array_equal(report.world.next_state, GridWorld().next_state)


def test_a_world_file_is_read_bounded_like_a_trajectory_file(tmp_path):
    # A folder, a device or a huge file given as --world is one clear error, never a traceback
    # or an unbounded read.
    with pytest.raises(AgentInputError, match="is a folder: give a world file"):
        load_world(tmp_path)
    huge = tmp_path / "huge.toml"
    huge.write_text("# " + "x" * 1_100_000 + "\n", encoding="utf-8")
    with pytest.raises(AgentInputError, match="no world file"):
        load_world(huge)
    with pytest.raises(AgentInputError, match="world file not found"):
        load_world(tmp_path / "missing.toml")
