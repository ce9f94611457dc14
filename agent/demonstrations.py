"""Demonstrated trajectories: loading and validating the user-editable TOML file.

A trajectory is a list of cells from the start to the goal, one unit move per step; the
demonstrator takes ``final`` at the last cell. The packaged file
``agent/data/trajectories.toml`` holds the seed report's trajectories 1–3 (our definitions:
the report shows them only as a figure).
"""

from __future__ import annotations

import tomllib
from collections.abc import Sequence
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import numpy as np

from agent.errors import AgentInputError
from agent.gridworld import DELTAS, FINAL, GridWorld

_DELTA_TO_ACTION = {d: a for a, d in enumerate(DELTAS) if a != FINAL}


@dataclass(frozen=True)
class Demonstration:
    """One demonstrated trajectory.

    Attributes
    ----------
    id : int or str
        Trajectory id (``--trajectory N``): a number, or a short name such as ``3x``.
    name : str
        Human-readable description.
    cells : tuple of (int, int)
        Visited cells, start first, goal last.
    pairs : tuple of (int, int)
        The demonstrated (state, action) pairs, ending with ``(goal, final)``.
    """

    id: int | str
    name: str
    cells: tuple[tuple[int, int], ...]
    pairs: tuple[tuple[int, int], ...]

    @property
    def n_moves(self) -> int:
        """Number of move actions (``final`` excluded)."""
        return len(self.pairs) - 1


#: Largest trajectory file read (bytes).
MAX_TRAJECTORY_BYTES = 1_000_000

def demonstration_from_cells(
    cells: Sequence[Sequence[int]], world: GridWorld, *, id: int | str = 0, name: str = ""
) -> Demonstration:
    """Validate a list of cells and turn it into a :class:`Demonstration`.

    Raises
    ------
    AgentInputError
        One line naming the trajectory and the offending cell, when it leaves the grid,
        skips cells (or stays in place), does not start at the start or does not end at
        the goal.
    """
    label = f"trajectory {id}" + (f" ({name})" if name else "")
    parsed: list[tuple[int, int]] = []
    for k, cell in enumerate(cells):
        if (
            not isinstance(cell, Sequence)
            or isinstance(cell, str)
            or len(cell) != 2
            or not all(isinstance(v, int) and not isinstance(v, bool) for v in cell)
        ):
            raise AgentInputError(
                f"{label}: cell {k} is {cell!r}, expected a pair of integers [x, y]"
            )
        x, y = int(cell[0]), int(cell[1])
        if not world.contains(x, y):
            raise AgentInputError(
                f"{label}: cell {k} ({x}, {y}) leaves the grid x in [{world.x_min}, "
                f"{world.x_max}], y in [{world.y_min}, {world.y_max}]"
            )
        if world.is_obstacle(x, y):
            raise AgentInputError(f"{label}: cell {k} ({x}, {y}) is an obstacle of the world")
        parsed.append((x, y))
    if not parsed:
        raise AgentInputError(f"{label} has no cells: list at least the start cell")
    if parsed[0] != world.start:
        raise AgentInputError(
            f"{label} does not start at the start {world.start} but at {parsed[0]}: "
            f"make its first cell {list(world.start)}"
        )
    pairs: list[tuple[int, int]] = []
    for k in range(len(parsed) - 1):
        (x0, y0), (x1, y1) = parsed[k], parsed[k + 1]
        action = _DELTA_TO_ACTION.get((x1 - x0, y1 - y0))
        if action is None:
            what = "stays in place" if (x0, y0) == (x1, y1) else "skips cells"
            raise AgentInputError(
                f"{label} {what} between cell {k} ({x0}, {y0}) and cell {k + 1} ({x1}, {y1}): "
                "consecutive cells must be one step up, down, left or right"
            )
        pairs.append((world.state_index(x0, y0), action))
    if parsed[-1] != world.goal:
        raise AgentInputError(
            f"{label} does not end at the goal {world.goal} but at {parsed[-1]}: "
            f"make its last cell {list(world.goal)}"
        )
    pairs.append((world.goal_state, FINAL))
    return Demonstration(id=id, name=name, cells=tuple(parsed), pairs=tuple(pairs))


def default_trajectories_path() -> Path:
    """Path of the packaged ``trajectories.toml``."""
    return Path(str(resources.files("agent") / "data" / "trajectories.toml"))


def read_toml(file: Path, kind: str) -> dict:
    """Read a trajectory or world TOML file (``kind`` names it in the messages), bounded.

    Raises
    ------
    AgentInputError
        Missing, a folder, larger than :data:`MAX_TRAJECTORY_BYTES`, or not TOML.
    """
    try:
        with file.open("rb") as f:
            # These files are a few kB: read a bounded amount, so a device (/dev/zero) or a
            # huge file given by mistake is refused, not read into memory.
            raw = f.read(MAX_TRAJECTORY_BYTES + 1)
        if len(raw) > MAX_TRAJECTORY_BYTES:
            raise AgentInputError(
                f"{file} is larger than {MAX_TRAJECTORY_BYTES // 1000} kB: it is no {kind} file"
            )
        return tomllib.loads(raw.decode("utf-8"))
    except FileNotFoundError:
        raise AgentInputError(f"{kind} file not found: {file}") from None
    except IsADirectoryError:
        raise AgentInputError(f"{file} is a folder: give a {kind} file (*.toml)") from None
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise AgentInputError(f"{file} is not valid TOML ({exc}): fix the syntax") from None


def load_demonstrations(
    world: GridWorld | None = None, path: str | Path | None = None
) -> dict[int, Demonstration]:
    """Load and validate every trajectory of a TOML file (the packaged one by default).

    Returns
    -------
    dict
        Trajectory id → :class:`Demonstration`.
    """
    world = world or GridWorld()
    file = Path(path) if path is not None else default_trajectories_path()
    data = read_toml(file, "trajectory")
    entries = data.get("trajectory")
    if not isinstance(entries, list) or not entries:
        raise AgentInputError(
            f"{file} has no [[trajectory]] tables: add one with id, name and cells"
        )
    demos: dict[int, Demonstration] = {}
    for k, entry in enumerate(entries):
        tid = entry.get("id") if isinstance(entry, dict) else None
        if isinstance(tid, str) and tid.strip().isdigit():
            tid = int(tid)
        valid = (isinstance(tid, int) and not isinstance(tid, bool)) or (
            isinstance(tid, str) and tid.strip() != ""
        )
        if not valid:
            raise AgentInputError(
                f"{file}: trajectory table {k} needs an id (a number or a short name)"
            )
        if tid in demos:
            raise AgentInputError(f"{file}: trajectory id {tid} appears twice")
        cells = entry.get("cells")
        if not isinstance(cells, list):
            raise AgentInputError(f"{file}: trajectory {tid} needs cells = [[x, y], ...]")
        demos[tid] = demonstration_from_cells(cells, world, id=tid, name=str(entry.get("name", "")))
    return demos


def load_trajectory(
    trajectory: int | str, world: GridWorld | None = None, path: str | Path | None = None
) -> Demonstration:
    """Load one trajectory by id (``3`` and ``"3"`` are the same); unknown ids fail with
    the list of known ones."""
    if isinstance(trajectory, str) and trajectory.strip().isdigit():
        trajectory = int(trajectory)
    demos = load_demonstrations(world, path)
    if trajectory not in demos:
        known = ", ".join(str(k) for k in sorted(demos, key=str))
        raise AgentInputError(f"trajectory {trajectory} is not defined: choose one of {known}")
    return demos[trajectory]


def corrupt_demonstration(
    intended: Demonstration, share: float, world: GridWorld, rng: np.random.Generator
) -> Demonstration:
    """A suboptimal demonstration: a share of the intended moves replaced by detours.

    ``round(share × moves)`` moves (at least one when ``share`` > 0), taken in a random
    order, each become the three-move detour c → c + e → c′ + e → c′ (e one of the two
    perpendicular directions, in random order) on cells inside the grid that neither the
    trajectory nor another detour uses, so the result still visits every cell once; a move
    with no free side is skipped for the next one. The person still *intends*
    ``intended``: its ErrPs follow it.

    Raises
    ------
    AgentInputError
        When ``share`` is not in [0, 1].
    """
    if not 0.0 <= share <= 1.0:
        raise AgentInputError(f"--demo-corruption {share} is not a share in [0, 1]")
    cells = list(intended.cells)
    n_moves = len(cells) - 1
    k = min(n_moves, max(1, round(share * n_moves))) if share > 0 else 0
    used = set(cells)
    detours: dict[int, tuple[tuple[int, int], tuple[int, int]]] = {}
    for i in rng.permutation(n_moves).tolist():
        if len(detours) == k:
            break
        (x0, y0), (x1, y1) = cells[i], cells[i + 1]
        dx, dy = x1 - x0, y1 - y0
        sides = [(dy, dx), (-dy, -dx)]  # the two perpendicular unit steps
        for j in rng.permutation(2).tolist():
            ex, ey = sides[j]
            a, b = (x0 + ex, y0 + ey), (x1 + ex, y1 + ey)
            if world.contains(*a) and world.contains(*b) and not {a, b} & used:
                detours[i] = (a, b)
                used |= {a, b}
                break
    if not detours:
        return intended
    out = [cells[0]]
    for i in range(n_moves):
        out += list(detours.get(i, ()))
        out.append(cells[i + 1])
    name = f"{intended.name} with detours ({share:.0%} of moves)"
    return demonstration_from_cells(out, world, id=intended.id, name=name)


def loop_erased(demo: Demonstration, world: GridWorld) -> Demonstration:
    """``demo`` with every loop cut out (chronological loop erasure).

    A stationary policy takes one action per cell, so a trajectory that visits a cell twice
    cannot be reproduced; the path a policy *can* follow along it is this one. A trajectory
    that never revisits a cell is returned as it is.
    """
    path: list[tuple[int, int]] = []
    for cell in demo.cells:
        if cell in path:
            del path[path.index(cell) + 1 :]
        else:
            path.append(cell)
    if len(path) == len(demo.cells):
        return demo
    return demonstration_from_cells(path, world, id=demo.id, name=f"{demo.name} (loop cut)")
