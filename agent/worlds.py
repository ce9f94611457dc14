"""Worlds as data: a grid (any size, obstacles, start, goal) and its demonstrations in one TOML.

A world file is the trajectories file's schema (``[[trajectory]]`` tables with ``id``,
``name`` and ``cells``) plus an optional ``[world]`` table; a file without ``[world]`` is on
the report's 10 × 10 grid. Keys of ``[world]`` (all optional but ``width`` and ``height``)::

    [world]
    name = "maze50"
    description = "..."
    width = 50            # cells
    height = 50
    x_min = 0             # coordinate of the lower-left cell (default 0)
    y_min = 0
    start = [0, 0]        # default: the lower-left cell
    goal = [48, 48]       # default: the upper-right cell
    gamma = 0.995         # the world's discount (long paths need one close to 1)
    features = "rbf"      # report | rbf | tabular (agent.basis_features)
    rbf_spacing = 4       # cells between RBF centres
    map = ["#..", ...]    # rows from the top (largest y): '#' obstacle, '.' free
    obstacles = [[x, y], ...]   # more obstacle cells
    kind = "grid"         # or "reach": the planar arm of agent.reach (its own keys)

Packaged worlds (``--world NAME``): ``report`` (the report's grid and trajectories 1, 2, 3,
3x), ``maze50``, ``open200`` and ``reach``.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path

import numpy as np

from agent.basis_features import FEATURE_KINDS, StateActionFeatures, make_features
from agent.demonstrations import Demonstration, load_demonstrations, read_toml
from agent.errors import AgentInputError
from agent.errp_models import TrajectoryErrPModel
from agent.gridworld import GridWorld

#: Names ``--world`` accepts besides a file.
PACKAGED_WORLDS = ("report", "maze50", "open200", "reach")
#: The report's discount (its tables use it).
REPORT_GAMMA = 0.9


@dataclass
class WorldSpec:
    """A world with everything an experiment needs from it.

    Attributes
    ----------
    name : str
    world : GridWorld
    demonstrations : dict
        Trajectory id → :class:`Demonstration`.
    gamma : float
        The world's discount.
    features : str
        Feature set (:data:`agent.basis_features.FEATURE_KINDS`).
    rbf_spacing : int, optional
    path : Path, optional
        File the world came from (``None`` for generated ones).
    description : str
    state_basis : callable, optional
        ``state_basis() -> (psi, names)``: a task-specific state basis replacing ``features``.
    errp_model : callable, optional
        ``errp_model(demos, **decoder) -> ErrPSource``; default the report's trajectory model.
    success : callable, optional
        ``success(moves, demo) -> bool`` of a final rollout; default: exactly the
        demonstration.
    """

    name: str
    world: GridWorld
    demonstrations: dict
    gamma: float = REPORT_GAMMA
    features: str = "report"
    rbf_spacing: int | None = None
    path: Path | None = None
    description: str = ""
    state_basis: Callable | None = field(default=None, repr=False)
    errp_model: Callable | None = field(default=None, repr=False)
    success: Callable | None = field(default=None, repr=False)

    @property
    def is_report(self) -> bool:
        """Whether this is the report's own world (whose tables must stay as they are)."""
        return self.name == "report"

    def demonstration(self, trajectory: int | str | None) -> Demonstration:
        """Trajectory by id; ``None`` is the first one of the file."""
        if trajectory is None:
            return next(iter(self.demonstrations.values()))
        tid = int(trajectory) if str(trajectory).strip().isdigit() else trajectory
        if tid not in self.demonstrations:
            known = ", ".join(str(k) for k in self.demonstrations)
            raise AgentInputError(
                f"trajectory {trajectory} is not defined for world {self.name}: "
                f"choose one of {known}"
            )
        return self.demonstrations[tid]

    def feature_map(self, use_errp: bool, kind: str | None = None) -> StateActionFeatures:
        """The world's feature map (``kind`` overrides the world's feature set)."""
        if self.state_basis is not None and kind is None:
            psi, names = self.state_basis()
            return StateActionFeatures(self.world, psi, names, use_errp=use_errp)
        return make_features(kind or self.features, self.world, use_errp, self.rbf_spacing)

    def make_errp_model(self, demos: Sequence[Demonstration], **decoder):
        """The simulated ErrP oracle of this world for the intended ``demos``."""
        if self.errp_model is not None:
            return self.errp_model(demos, **decoder)
        return TrajectoryErrPModel(self.world, list(demos), **decoder)

    def is_success(self, moves: Sequence[tuple[int, int]], demo: Demonstration) -> bool:
        """Whether a final rollout does the task (default: is exactly the demonstration)."""
        if self.success is not None:
            return bool(self.success(moves, demo))
        return tuple(moves) == tuple(demo.pairs)


def packaged_path(name: str) -> Path:
    """Path of a packaged data file."""
    return Path(str(resources.files("agent") / "data" / name))


def load_world(name_or_path: str | Path) -> WorldSpec:
    """A packaged world by name (:data:`PACKAGED_WORLDS`) or a world TOML file."""
    text = str(name_or_path)
    if text == "report":
        path = packaged_path("trajectories.toml")
        world = GridWorld()
        return WorldSpec(
            "report", world, load_demonstrations(world, path), path=path,
            description="the report's 10 x 10 grid",
        )
    if text == "reach":
        from agent.reach import reach_world

        return reach_world()
    if text in ("maze50", "open200"):
        return load_world_file(packaged_path(f"{text}.toml"))
    path = Path(text)
    if path.suffix != ".toml" and not path.exists():
        raise AgentInputError(
            f"--world {text!r} is neither a packaged world ({', '.join(PACKAGED_WORLDS)}) "
            "nor an existing .toml file"
        )
    return load_world_file(path)


def _cell(value, key: str, file: Path) -> tuple[int, int]:
    ok = (
        isinstance(value, list)
        and len(value) == 2
        and all(isinstance(v, int) and not isinstance(v, bool) for v in value)
    )
    if not ok:
        raise AgentInputError(f"{file}: [world] {key} must be a pair of integers [x, y]")
    return int(value[0]), int(value[1])


def _int(table: dict, key: str, default: int | None, file: Path) -> int:
    value = table.get(key, default)
    if not isinstance(value, int) or isinstance(value, bool):
        raise AgentInputError(f"{file}: [world] {key} must be an integer")
    return value


def load_world_file(path: str | Path) -> WorldSpec:
    """Load and validate a world TOML file (see the module docstring for the schema)."""
    file = Path(path)
    data = read_toml(file, "world")
    table = data.get("world")
    if table is None:
        world = GridWorld()
        return WorldSpec(file.stem, world, load_demonstrations(world, file), path=file)
    if not isinstance(table, dict):
        raise AgentInputError(f"{file}: [world] must be a table")
    kind = table.get("kind", "grid")
    if kind == "reach":
        from agent.reach import reach_world_from_table

        return reach_world_from_table(table, file)
    if kind != "grid":
        raise AgentInputError(f"{file}: [world] kind {kind!r} is unknown: use grid or reach")
    width = _int(table, "width", None, file) if "width" in table else None
    height = _int(table, "height", None, file) if "height" in table else None
    rows = table.get("map")
    if rows is not None:
        if not isinstance(rows, list) or not rows or not all(isinstance(r, str) for r in rows):
            raise AgentInputError(f"{file}: [world] map must be a list of strings")
        height = height if height is not None else len(rows)
        width = width if width is not None else len(rows[0])
    if width is None or height is None:
        raise AgentInputError(f"{file}: [world] needs width and height (or a map)")
    x_min = _int(table, "x_min", 0, file)
    y_min = _int(table, "y_min", 0, file)
    obstacles: set[tuple[int, int]] = set()
    if rows is not None:
        if len(rows) != height or any(len(r) != width for r in rows):
            raise AgentInputError(
                f"{file}: [world] map must have {height} rows of {width} characters"
            )
        for k, row in enumerate(rows):
            bad = set(row) - {"#", "."}
            if bad:
                raise AgentInputError(
                    f"{file}: map row {k} has {''.join(sorted(bad))!r}: use '#' and '.' only"
                )
            y = y_min + height - 1 - k
            obstacles |= {(x_min + i, y) for i, c in enumerate(row) if c == "#"}
    for k, cell in enumerate(table.get("obstacles", [])):
        obstacles.add(_cell(cell, f"obstacles[{k}]", file))
    start = _cell(table.get("start", [x_min, y_min]), "start", file)
    goal = _cell(table.get("goal", [x_min + width - 1, y_min + height - 1]), "goal", file)
    gamma = table.get("gamma", REPORT_GAMMA)
    if not isinstance(gamma, float | int) or not 0.0 < float(gamma) < 1.0:
        raise AgentInputError(f"{file}: [world] gamma must be a number in (0, 1)")
    features = table.get("features", "report")
    if features not in FEATURE_KINDS:
        raise AgentInputError(
            f"{file}: [world] features {features!r} is unknown: use one of "
            f"{', '.join(FEATURE_KINDS)}"
        )
    spacing = table.get("rbf_spacing")
    if spacing is not None:
        spacing = _int(table, "rbf_spacing", None, file)
    world = GridWorld(
        width=width,
        height=height,
        x_min=x_min,
        y_min=y_min,
        start=start,
        goal=goal,
        obstacles=frozenset(obstacles),
    )
    return WorldSpec(
        name=str(table.get("name", file.stem)),
        world=world,
        demonstrations=load_demonstrations(world, file),
        gamma=float(gamma),
        features=features,
        rbf_spacing=spacing,
        path=file,
        description=str(table.get("description", "")),
    )


def render(world: GridWorld, moves: Sequence[tuple[int, int]] = ()) -> str:
    """Text picture of a world (top row first): ``#`` obstacle, ``*`` path, ``S``/``G``."""
    grid = np.full((world.height, world.width), ".", dtype="<U1")
    for x, y in world.obstacles:
        grid[world.y_max - y, x - world.x_min] = "#"
    for s, _ in moves:
        x, y = world.coords(s)
        grid[world.y_max - y, x - world.x_min] = "*"
    for ch, (x, y) in (("S", world.start), ("G", world.goal)):
        grid[world.y_max - y, x - world.x_min] = ch
    return "\n".join("".join(r) for r in grid)
