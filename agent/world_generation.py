"""Generators of the packaged large worlds (``maze50``, ``open200``) and their TOML text.

The packaged files in ``agent/data/`` are the output of :func:`maze_world_toml` and
:func:`open_world_toml` with the parameters below; the tests regenerate them and compare, so
the data and its recipe never drift apart.

* The maze is a perfect maze (a random spanning tree of rooms, iterative depth-first search
  seeded with ``seed``): rooms on the even cells, a carved passage between two rooms is the
  odd cell between them, every other cell an obstacle. Its demonstration is the one simple
  path from the start to the goal.
* The open world has no obstacles; its demonstration is a staircase of long straight runs
  through given corners (many shortest paths exist, the IRL must find the shown one).
"""

from __future__ import annotations

import itertools
from collections import deque
from collections.abc import Sequence

import numpy as np

#: Parameters of the packaged worlds.
MAZE50 = {"size": 50, "seed": 18, "gamma": 0.99, "rbf_spacing": 4}
OPEN200 = {
    "size": 200,
    "corners": ((0, 0), (60, 0), (60, 80), (140, 80), (140, 150), (199, 150), (199, 199)),
    "gamma": 0.99,
    "rbf_spacing": 10,
}


def maze_free_cells(size: int, rng: np.random.Generator) -> set[tuple[int, int]]:
    """Free cells of a perfect maze on a ``size`` × ``size`` grid (rooms at even x, y)."""
    rooms = (size + 1) // 2
    free = {(0, 0)}
    seen = {(0, 0)}
    stack = [(0, 0)]
    while stack:
        i, j = stack[-1]
        options = [
            (i + di, j + dj)
            for di, dj in ((1, 0), (-1, 0), (0, 1), (0, -1))
            if 0 <= i + di < rooms and 0 <= j + dj < rooms and (i + di, j + dj) not in seen
        ]
        if not options:
            stack.pop()
            continue
        ni, nj = options[int(rng.integers(len(options)))]
        seen.add((ni, nj))
        free.add((2 * ni, 2 * nj))
        free.add((i + ni, j + nj))  # the passage cell between the two rooms
        stack.append((ni, nj))
    return {(x, y) for x, y in free if x < size and y < size}


def shortest_cells(
    free: set[tuple[int, int]], start: tuple[int, int], goal: tuple[int, int]
) -> list[tuple[int, int]]:
    """Breadth-first shortest path of free cells from ``start`` to ``goal``."""
    back: dict[tuple[int, int], tuple[int, int] | None] = {start: None}
    queue = deque([start])
    while queue:
        c = queue.popleft()
        if c == goal:
            break
        for dx, dy in ((1, 0), (-1, 0), (0, 1), (0, -1)):
            n = (c[0] + dx, c[1] + dy)
            if n in free and n not in back:
                back[n] = c
                queue.append(n)
    path = [goal]
    while back[path[-1]] is not None:
        path.append(back[path[-1]])
    return path[::-1]


def staircase_cells(corners: Sequence[tuple[int, int]]) -> list[tuple[int, int]]:
    """Cells along axis-parallel runs through ``corners``."""
    cells = [tuple(corners[0])]
    for (x0, y0), (x1, y1) in itertools.pairwise(corners):
        if x0 != x1 and y0 != y1:
            raise ValueError("consecutive corners must share x or y")
        n = abs(x1 - x0) + abs(y1 - y0)
        dx, dy = int(np.sign(x1 - x0)), int(np.sign(y1 - y0))
        cells += [(x0 + dx * k, y0 + dy * k) for k in range(1, n + 1)]
    return cells


def _cells_toml(cells: Sequence[tuple[int, int]], per_line: int = 10) -> str:
    lines = []
    for k in range(0, len(cells), per_line):
        lines.append("  " + ", ".join(f"[{x}, {y}]" for x, y in cells[k : k + per_line]) + ",")
    return "cells = [\n" + "\n".join(lines) + "\n]\n"


def maze_world_toml(size: int, seed: int, gamma: float, rbf_spacing: int) -> str:
    """TOML text of the maze world and its demonstration."""
    free = maze_free_cells(size, np.random.default_rng(seed))
    last = 2 * ((size - 1) // 2)
    goal = (last, last)
    cells = shortest_cells(free, (0, 0), goal)
    rows = [
        '  "' + "".join("." if (x, y) in free else "#" for x in range(size)) + '",'
        for y in range(size - 1, -1, -1)
    ]
    return (
        f"# {size} x {size} perfect maze (agent.world_generation, seed {seed}): '#' obstacle,\n"
        "# '.' free; the first map row is the top (largest y).\n\n"
        "[world]\n"
        f'name = "maze{size}"\n'
        f'description = "{size} x {size} maze, one simple path from start to goal"\n'
        f"width = {size}\nheight = {size}\nx_min = 0\ny_min = 0\n"
        f"start = [0, 0]\ngoal = [{goal[0]}, {goal[1]}]\n"
        f'gamma = {gamma}\nfeatures = "rbf"\nrbf_spacing = {rbf_spacing}\n'
        "map = [\n" + "\n".join(rows) + "\n]\n\n"
        "[[trajectory]]\nid = 1\n"
        f'name = "the maze\'s solution, {len(cells) - 1} moves"\n' + _cells_toml(cells)
    )


def open_world_toml(
    size: int, corners: Sequence[tuple[int, int]], gamma: float, rbf_spacing: int
) -> str:
    """TOML text of the open world and its staircase demonstration."""
    cells = staircase_cells(corners)
    start, goal = cells[0], cells[-1]
    return (
        f"# {size} x {size} open world (agent.world_generation): no obstacles.\n\n"
        "[world]\n"
        f'name = "open{size}"\n'
        f'description = "{size} x {size} open world, staircase demonstration"\n'
        f"width = {size}\nheight = {size}\nx_min = 0\ny_min = 0\n"
        f"start = [{start[0]}, {start[1]}]\ngoal = [{goal[0]}, {goal[1]}]\n"
        f'gamma = {gamma}\nfeatures = "rbf"\nrbf_spacing = {rbf_spacing}\n\n'
        "[[trajectory]]\nid = 1\n"
        f'name = "staircase through {len(corners)} corners, {len(cells) - 1} moves"\n'
        + _cells_toml(cells)
    )


def packaged_world_texts() -> dict[str, str]:
    """File name → TOML text of every generated packaged world."""
    return {
        "maze50.toml": maze_world_toml(**MAZE50),
        "open200.toml": open_world_toml(**OPEN200),
    }


if __name__ == "__main__":  # regenerate the packaged files: python -m agent.world_generation
    from importlib import resources
    from pathlib import Path

    folder = Path(str(resources.files("agent") / "data"))
    for name, text in packaged_world_texts().items():
        (folder / name).write_text(text, encoding="utf-8")
        print(f"wrote {folder / name}")
