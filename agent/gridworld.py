"""The seed report's gridworld: a deterministic grid MDP with a precomputed transition table.

The default world is 10 × 10 with x ∈ [−4, 5] and y ∈ [0, 9], start (0, 0) and goal (0, 9);
any W × H grid with obstacle cells works the same way (:mod:`agent.worlds` loads them). Five
actions in the order left, right, up, down, final (:data:`ACTIONS`, the one definition
of the project: markers, features and the GUI use this order); moves are clipped at the
walls, a move into an obstacle stays where it is, and ``final`` ends the episode without
moving. Obstacle cells keep their state index (nothing enters them).

States are indexed row by row: ``s = (y - y_min) * width + (x - x_min)``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from agent.errors import AgentInputError

#: Action names, in the order the feature vector and every marker use. The one definition:
#: other packages import it from here.
ACTIONS = ("left", "right", "up", "down", "final")
LEFT, RIGHT, UP, DOWN, FINAL = range(5)
#: Displacement (dx, dy) of each action; ``final`` does not move.
DELTAS = ((-1, 0), (1, 0), (0, 1), (0, -1), (0, 0))
#: The most cells a world may have: six times ``open200``, the largest measured. Every
#: solver keeps per-state tables (features, values, a sparse transition matrix); a bigger
#: grid would exhaust memory before the first iteration rather than fail with a message.
MAX_STATES = 250_000


@dataclass(frozen=True)
class StepResult:
    """Outcome of :meth:`GridWorld.step`."""

    state: int
    done: bool


@dataclass(eq=False)
class GridWorld:
    """Deterministic gridworld with clipped moves and a terminal ``final`` action.

    Parameters
    ----------
    width, height : int
        Grid size in cells.
    x_min, y_min : int
        Coordinates of the lower-left cell.
    start, goal : tuple of int
        Start and goal cells as (x, y).
    obstacles : frozenset of (int, int)
        Cells no move enters (none by default).

    Attributes
    ----------
    next_state : ndarray of shape (n_states, n_actions)
        ``next_state[s, a]`` is the state reached by action ``a`` in state ``s``
        (``final`` maps a state to itself; the episode then ends).
    """

    width: int = 10
    height: int = 10
    x_min: int = -4
    y_min: int = 0
    start: tuple[int, int] = (0, 0)
    goal: tuple[int, int] = (0, 9)
    obstacles: frozenset[tuple[int, int]] = frozenset()
    next_state: np.ndarray = field(init=False, repr=False)
    _state: int | None = field(init=False, default=None, repr=False)

    def __post_init__(self) -> None:
        if self.width < 1 or self.height < 1:
            raise AgentInputError(
                f"grid size {self.width}x{self.height} is empty: use at least 1x1 cells"
            )
        if self.width * self.height > MAX_STATES:
            raise AgentInputError(
                f"grid size {self.width}x{self.height} has {self.width * self.height} cells, "
                f"more than the {MAX_STATES} a world may have (e.g. 500x500): use a smaller grid"
            )
        self.start = (int(self.start[0]), int(self.start[1]))
        self.goal = (int(self.goal[0]), int(self.goal[1]))
        for name, cell in (("start", self.start), ("goal", self.goal)):
            if not self.contains(*cell):
                raise AgentInputError(
                    f"{name} {cell} is outside the grid x in [{self.x_min}, {self.x_max}], "
                    f"y in [{self.y_min}, {self.y_max}]: choose a cell inside it"
                )
        self.obstacles = frozenset((int(x), int(y)) for x, y in self.obstacles)
        for cell in self.obstacles:
            if not self.contains(*cell):
                raise AgentInputError(f"obstacle {cell} is outside the grid: remove it")
        for name, cell in (("start", self.start), ("goal", self.goal)):
            if cell in self.obstacles:
                raise AgentInputError(f"{name} {cell} is an obstacle: free that cell")
        blocked = np.zeros(self.n_states, dtype=bool)
        for x, y in self.obstacles:
            blocked[self.state_index(x, y)] = True
        xy = self.all_coords()
        s = np.arange(self.n_states)
        table = np.empty((self.n_states, self.n_actions), dtype=np.intp)
        for a, (dx, dy) in enumerate(DELTAS):
            nx = np.clip(xy[:, 0] + dx, self.x_min, self.x_max) - self.x_min
            ny = np.clip(xy[:, 1] + dy, self.y_min, self.y_max) - self.y_min
            to = ny * self.width + nx
            table[:, a] = np.where(blocked[to], s, to)
        table.setflags(write=False)
        self.next_state = table

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, GridWorld):
            return NotImplemented
        return self.layout == other.layout

    def __hash__(self) -> int:
        return hash(self.layout)

    @property
    def layout(self) -> tuple:
        """(width, height, x_min, y_min, start, goal, obstacles): what defines the world."""
        return (
            self.width,
            self.height,
            self.x_min,
            self.y_min,
            self.start,
            self.goal,
            tuple(sorted(self.obstacles)),
        )

    # --- geometry -------------------------------------------------------------------------
    @property
    def x_max(self) -> int:
        """Largest x coordinate."""
        return self.x_min + self.width - 1

    @property
    def y_max(self) -> int:
        """Largest y coordinate."""
        return self.y_min + self.height - 1

    @property
    def n_states(self) -> int:
        """Number of cells."""
        return self.width * self.height

    @property
    def n_actions(self) -> int:
        """Number of actions (5)."""
        return len(ACTIONS)

    @property
    def start_state(self) -> int:
        """Index of the start cell."""
        return self.state_index(*self.start)

    @property
    def goal_state(self) -> int:
        """Index of the goal cell."""
        return self.state_index(*self.goal)

    def contains(self, x: int, y: int) -> bool:
        """Whether (x, y) is a cell of the grid."""
        return self.x_min <= x <= self.x_max and self.y_min <= y <= self.y_max

    def is_obstacle(self, x: int, y: int) -> bool:
        """Whether (x, y) is an obstacle cell."""
        return (x, y) in self.obstacles

    def state_index(self, x: int, y: int) -> int:
        """Index of cell (x, y); raises :class:`AgentInputError` outside the grid."""
        if not self.contains(x, y):
            raise AgentInputError(
                f"cell ({x}, {y}) is outside the grid x in [{self.x_min}, {self.x_max}], "
                f"y in [{self.y_min}, {self.y_max}]"
            )
        return (y - self.y_min) * self.width + (x - self.x_min)

    def coords(self, state: int) -> tuple[int, int]:
        """Cell (x, y) of state index ``state``."""
        if not 0 <= state < self.n_states:
            raise AgentInputError(f"state {state} is not in [0, {self.n_states - 1}]")
        row, col = divmod(int(state), self.width)
        return col + self.x_min, row + self.y_min

    def all_coords(self) -> np.ndarray:
        """Array of shape (n_states, 2) with the (x, y) of every state."""
        s = np.arange(self.n_states)
        return np.stack([s % self.width + self.x_min, s // self.width + self.y_min], axis=1)

    # --- episodes -------------------------------------------------------------------------
    def reset(self, seed: int | None = None) -> int:
        """Start an episode at the start state and return it.

        The world is deterministic; ``seed`` is accepted (and ignored beyond validation) so
        that every environment of the project has the same ``reset(seed=...)`` signature.
        """
        if seed is not None and int(seed) < 0:
            raise AgentInputError(f"seed {seed} is negative: use a non-negative integer")
        self._state = self.start_state
        return self._state

    def step(self, action: int) -> StepResult:
        """Apply ``action`` to the current state; ``final`` ends the episode."""
        if self._state is None:
            raise RuntimeError("call reset() before step()")
        if not 0 <= action < self.n_actions:
            raise AgentInputError(f"action {action} is not in [0, {self.n_actions - 1}]")
        self._state = int(self.next_state[self._state, action])
        done = action == FINAL
        state = self._state
        if done:
            self._state = None
        return StepResult(state=state, done=done)

    def rollout(self, policy: np.ndarray, max_moves: int) -> list[tuple[int, int]]:
        """Greedy deterministic rollout of ``policy`` (one action per state) from the start.

        Returns the executed (state, action) pairs; ends after ``final`` or ``max_moves``.
        """
        moves: list[tuple[int, int]] = []
        s = self.start_state
        nxt = self.next_state
        pol = policy.tolist() if isinstance(policy, np.ndarray) else list(policy)
        for _ in range(max_moves):
            a = pol[s]
            moves.append((s, a))
            if a == FINAL:
                break
            s = int(nxt[s, a])
        return moves
