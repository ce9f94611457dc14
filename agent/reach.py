"""A reaching task: a planar two-link arm moves its hand to a target along a shown path.

The arm's state is its joint angles (θ₁ shoulder, θ₂ elbow), continuous in principle; the
actions are discrete joint increments of ``step_deg`` (left/right: θ₁ −/+, up/down:
θ₂ +/−, ``final``: "I am at the target"). From the start posture those actions reach exactly
the lattice θ = θ_min + k · step, so the task is a :class:`~agent.gridworld.GridWorld` over
joint indices whose cells are postures — no discretisation error beyond the action size.
Postures outside the joint ranges are walls.

* **Demonstration**: the hand moves on the straight Cartesian segment from its start
  position to the target; every point of the segment is mapped to a posture by inverse
  kinematics (elbow branch θ₂ ≥ 0) and the postures are joined by single joint moves.
* **ErrP model** (:class:`ReachErrPModel`, the report's trajectory model in task space): a
  move is an error when the hand ends farther than ``tolerance`` from the demonstrated
  segment, when it moves back along the segment by more than half the tolerance, when it
  bumps a joint limit, or when ``final`` is taken away from the target posture.
* **Features**: Gaussian RBFs of the *hand position* (task space, not joint space) on a
  lattice ``rbf_spacing`` apart, plus the action indicators and the ErrP feature.
* **Success**: the final rollout takes only correct moves and ends with ``final`` at the
  target (many joint paths stay inside the tube; any of them does the task).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from agent.basis_features import points_rbf_basis
from agent.demonstrations import Demonstration, demonstration_from_cells, loop_erased
from agent.errors import AgentInputError
from agent.errp_models import _NoisyOracle
from agent.gridworld import FINAL, GridWorld

#: Defaults of the packaged task (lengths in metres, angles in degrees).
REACH_DEFAULTS = {
    "link1": 0.30,
    "link2": 0.25,
    "theta1_range": [-30.0, 150.0],
    "theta2_range": [0.0, 150.0],
    "step_deg": 3.0,
    "start_posture": [0.0, 90.0],
    "target": [-0.20, 0.35],
    "tolerance": 0.02,
    "rbf_spacing": 0.04,
    "gamma": 0.98,
}


@dataclass
class ReachTask:
    """Geometry of the arm, its joint lattice and the demonstrated reach.

    Parameters
    ----------
    link1, link2 : float
        Upper-arm and forearm lengths (m).
    theta1_range, theta2_range : (float, float)
        Joint limits (degrees).
    step_deg : float
        Joint increment of one action (degrees).
    start_posture : (float, float)
        Start joint angles (degrees; rounded to the lattice).
    target : (float, float)
        Hand target (m); must be reachable inside the joint limits.
    tolerance : float
        Largest distance of the hand from the demonstrated segment (m) for a correct move.
    rbf_spacing : float
        Distance between the task-space RBF centres (m; also their σ).
    gamma : float
        Discount of the task.
    """

    link1: float = REACH_DEFAULTS["link1"]
    link2: float = REACH_DEFAULTS["link2"]
    theta1_range: tuple[float, float] = tuple(REACH_DEFAULTS["theta1_range"])
    theta2_range: tuple[float, float] = tuple(REACH_DEFAULTS["theta2_range"])
    step_deg: float = REACH_DEFAULTS["step_deg"]
    start_posture: tuple[float, float] = tuple(REACH_DEFAULTS["start_posture"])
    target: tuple[float, float] = tuple(REACH_DEFAULTS["target"])
    tolerance: float = REACH_DEFAULTS["tolerance"]
    rbf_spacing: float = REACH_DEFAULTS["rbf_spacing"]
    gamma: float = REACH_DEFAULTS["gamma"]
    world: GridWorld = field(init=False, repr=False)
    hand: np.ndarray = field(init=False, repr=False)
    demonstration: Demonstration = field(init=False, repr=False)

    def __post_init__(self) -> None:
        if self.link1 <= 0 or self.link2 <= 0 or self.step_deg <= 0 or self.tolerance <= 0:
            raise AgentInputError("link lengths, step_deg and tolerance must be positive")
        for name in ("theta1_range", "theta2_range"):
            lo, hi = getattr(self, name)
            if not lo < hi:
                raise AgentInputError(f"{name} {[lo, hi]} must be [low, high] with low < high")
        n1 = round((self.theta1_range[1] - self.theta1_range[0]) / self.step_deg) + 1
        n2 = round((self.theta2_range[1] - self.theta2_range[0]) / self.step_deg) + 1
        start = self.posture_cell(*self.start_posture, n1, n2)
        goal_angles = self.inverse_kinematics(*self.target)
        if goal_angles is None:
            raise AgentInputError(
                f"target {list(self.target)} is out of the arm's reach inside its joint "
                "limits: move it closer"
            )
        goal = self.posture_cell(*goal_angles, n1, n2)
        self.world = GridWorld(width=n1, height=n2, x_min=0, y_min=0, start=start, goal=goal)
        xy = self.world.all_coords()
        self.hand = self.forward_kinematics(self.angles(xy[:, 0], xy[:, 1]))
        self._p0 = self.hand[self.world.start_state]
        self._p1 = self.hand[self.world.goal_state]
        self._length = float(np.linalg.norm(self._p1 - self._p0))
        self.demonstration = self._demonstrate()

    # --- kinematics -----------------------------------------------------------------------
    def angles(self, i: np.ndarray, j: np.ndarray) -> np.ndarray:
        """Joint angles (radians), shape (n, 2), of lattice indices ``i`` (θ₁) and ``j`` (θ₂)."""
        t1 = self.theta1_range[0] + np.asarray(i) * self.step_deg
        t2 = self.theta2_range[0] + np.asarray(j) * self.step_deg
        return np.radians(np.stack([t1, t2], axis=-1))

    def forward_kinematics(self, theta: np.ndarray) -> np.ndarray:
        """Hand positions (m), shape (n, 2), of joint angles (radians) of shape (n, 2)."""
        t1, t2 = theta[..., 0], theta[..., 1]
        x = self.link1 * np.cos(t1) + self.link2 * np.cos(t1 + t2)
        y = self.link1 * np.sin(t1) + self.link2 * np.sin(t1 + t2)
        return np.stack([x, y], axis=-1)

    def inverse_kinematics(self, x: float, y: float) -> tuple[float, float] | None:
        """Joint angles (degrees, elbow θ₂ ≥ 0) putting the hand at (x, y); ``None`` if out of
        reach or outside the joint limits."""
        c2 = (x * x + y * y - self.link1**2 - self.link2**2) / (2 * self.link1 * self.link2)
        if not -1.0 <= c2 <= 1.0:
            return None
        t2 = math.acos(c2)
        t1 = math.atan2(y, x) - math.atan2(self.link2 * math.sin(t2), self.link1 + self.link2 * c2)
        d1, d2 = math.degrees(t1), math.degrees(t2)
        ok = (
            self.theta1_range[0] <= d1 <= self.theta1_range[1]
            and self.theta2_range[0] <= d2 <= self.theta2_range[1]
        )
        return (d1, d2) if ok else None

    def posture_cell(self, d1: float, d2: float, n1: int, n2: int) -> tuple[int, int]:
        """Nearest lattice cell of a posture (degrees)."""
        i = round((d1 - self.theta1_range[0]) / self.step_deg)
        j = round((d2 - self.theta2_range[0]) / self.step_deg)
        if not (0 <= i < n1 and 0 <= j < n2):
            raise AgentInputError(f"posture {[d1, d2]} is outside the joint limits")
        return i, j

    # --- the demonstrated path ------------------------------------------------------------
    def progress(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(position along the segment in [0, 1], distance to the segment) of hand points."""
        d = self._p1 - self._p0
        u = np.clip(((points - self._p0) @ d) / float(d @ d), 0.0, 1.0)
        nearest = self._p0 + u[..., None] * d
        return u, np.linalg.norm(points - nearest, axis=-1)

    def _demonstrate(self) -> Demonstration:
        w = self.world
        n = max(2, int(np.linalg.norm(self._p1 - self._p0) / 0.002))
        cells = [w.start]
        for p in np.linspace(self._p0, self._p1, n)[1:]:
            angles = self.inverse_kinematics(*p)
            if angles is None:
                raise AgentInputError("the straight reach leaves the joint limits: move the target")
            target = self.posture_cell(*angles, w.width, w.height)
            while cells[-1] != target:
                i, j = cells[-1]
                di, dj = target[0] - i, target[1] - j
                cells.append((i + int(np.sign(di)), j) if abs(di) >= abs(dj) else
                             (i, j + int(np.sign(dj))))
        if cells[-1] != w.goal:
            raise AgentInputError("the demonstrated reach does not end at the target posture")
        demo = demonstration_from_cells(cells, w, id=1, name="straight reach to the target")
        return loop_erased(demo, w)

    # --- ErrP ground truth and success ----------------------------------------------------
    def error_table(self) -> np.ndarray:
        """Ground truth per (state, action): is the move an error? (see the module docstring)"""
        w = self.world
        u, dist = self.progress(self.hand)
        nxt = w.next_state
        # Backwards by more than the tolerance (the straight reach itself needs small
        # backward joint steps where the lattice staircase meets the line).
        back = (u[nxt] - u[:, None]) * self._length < -self.tolerance / 2
        stuck = nxt == np.arange(w.n_states)[:, None]
        table = (dist[nxt] > self.tolerance) | back | stuck
        table[:, FINAL] = True
        table[w.goal_state, FINAL] = False
        return table

    def is_success(self, moves: list[tuple[int, int]]) -> bool:
        """Only correct moves, and ``final`` at the target at the end."""
        if not moves or moves[-1] != (self.world.goal_state, FINAL):
            return False
        table = self.error_table()
        return not any(table[s, a] for s, a in moves)

    def state_basis(self):
        """Task-space RBFs of the hand position (see :func:`points_rbf_basis`)."""
        lo, hi = self.hand.min(axis=0), self.hand.max(axis=0)
        sp_ = self.rbf_spacing
        cx = np.arange(lo[0], hi[0] + sp_, sp_)
        cy = np.arange(lo[1], hi[1] + sp_, sp_)
        centres = np.array([(x, y) for y in cy for x in cx])
        psi, _ = points_rbf_basis(self.hand, centres, sp_)
        keep = np.flatnonzero(psi.getnnz(axis=0) > 0)
        names = tuple(f"hand({centres[j][0]:.2f},{centres[j][1]:.2f})" for j in keep)
        return psi[:, keep], names


class ReachErrPModel(_NoisyOracle):
    """The reaching task's ErrP oracle: :meth:`ReachTask.error_table` plus decoding noise.

    Parameters
    ----------
    task : ReachTask
    accuracy, sensitivity, specificity, rng
        As in :class:`agent.errp_models.TrajectoryErrPModel`.
    """

    def __init__(
        self,
        task: ReachTask,
        *,
        accuracy: float = 1.0,
        sensitivity: float | None = None,
        specificity: float | None = None,
        rng: np.random.Generator | None = None,
    ) -> None:
        super().__init__(
            accuracy=accuracy, sensitivity=sensitivity, specificity=specificity, rng=rng
        )
        self.world = task.world
        table = task.error_table()
        table.setflags(write=False)
        self.error_table = table


def reach_spec(task: ReachTask, path: Path | None = None):
    """The :class:`~agent.worlds.WorldSpec` of a reaching task."""
    from agent.worlds import WorldSpec

    return WorldSpec(
        name="reach",
        world=task.world,
        demonstrations={1: task.demonstration},
        gamma=task.gamma,
        features="rbf",
        path=path,
        description="planar two-link arm reaching a target along a straight path",
        state_basis=task.state_basis,
        errp_model=lambda demos, **decoder: ReachErrPModel(task, **decoder),
        success=lambda moves, demo: task.is_success(list(moves)),
    )


def reach_world():
    """The packaged reaching task (:data:`REACH_DEFAULTS`)."""
    return reach_spec(ReachTask())


def reach_world_from_table(table: dict, file: Path):
    """A reaching task from a world file's ``[world]`` table (``kind = "reach"``)."""
    known = set(REACH_DEFAULTS)
    extra = set(table) - known - {"kind", "name", "description"}
    if extra:
        raise AgentInputError(
            f"{file}: [world] keys {', '.join(sorted(extra))} are not reach settings: use "
            f"{', '.join(sorted(known))}"
        )
    kwargs = {}
    for key, value in table.items():
        if key not in known:
            continue
        if isinstance(REACH_DEFAULTS[key], list):
            ok = isinstance(value, list) and len(value) == 2 and all(
                isinstance(v, int | float) and not isinstance(v, bool) for v in value)
            if not ok:
                raise AgentInputError(f"{file}: [world] {key} must be a pair of numbers")
            kwargs[key] = (float(value[0]), float(value[1]))
        else:
            if not isinstance(value, int | float) or isinstance(value, bool):
                raise AgentInputError(f"{file}: [world] {key} must be a number")
            kwargs[key] = float(value)
    return reach_spec(ReachTask(**kwargs), path=file)
