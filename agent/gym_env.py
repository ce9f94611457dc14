"""Any errp-irl grid world as a Gymnasium environment (``gymnasium.Env``).

Observation: the state index (``Discrete(n_states)``); actions: ``Discrete(5)`` in the
project's order (left, right, up, down, final). ``final`` terminates the episode; an episode
is truncated after ``max_episode_steps`` moves. The reward of a step is a given
R(s, a) table (for example a learned reward, :meth:`agent.maxent.MaxEntIRL.reward_table`)
or, by default, the task's: +1 for ``final`` at the goal, −1 for ``final`` elsewhere and
``step_reward`` per move. ``info`` carries the cell ``(x, y)``.

The transitions are the world's precomputed table, so the environment is deterministic;
``reset(seed=...)`` seeds ``self.np_random`` as Gymnasium requires (nothing else draws
from it). Libraries built on Gymnasium (imitation, stable-baselines3) can run on it.
"""

from __future__ import annotations

from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from agent.gridworld import ACTIONS, FINAL, GridWorld


def task_reward(world: GridWorld, step_reward: float = -0.01) -> np.ndarray:
    """+1 for ``final`` at the goal, −1 for ``final`` elsewhere, ``step_reward`` per move."""
    r = np.full((world.n_states, world.n_actions), float(step_reward))
    r[:, FINAL] = -1.0
    r[world.goal_state, FINAL] = 1.0
    return r


class GridWorldEnv(gym.Env):
    """Gymnasium view of a :class:`~agent.gridworld.GridWorld`.

    Parameters
    ----------
    world : GridWorld, optional
        Default: the report's 10 × 10 world.
    reward : ndarray of shape (n_states, n_actions), optional
        Reward table; default :func:`task_reward`.
    max_episode_steps : int
        Moves before truncation.
    render_mode : {"ansi"}, optional
    """

    metadata: ClassVar[dict] = {"render_modes": ["ansi"], "render_fps": 4}

    def __init__(
        self,
        world: GridWorld | None = None,
        reward: np.ndarray | None = None,
        max_episode_steps: int = 200,
        render_mode: str | None = None,
    ) -> None:
        self.world = world or GridWorld()
        self.reward = (
            task_reward(self.world) if reward is None else np.asarray(reward, dtype=float)
        )
        if self.reward.shape != (self.world.n_states, self.world.n_actions):
            raise ValueError("reward must have shape (n_states, n_actions)")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode {render_mode!r} is not supported: use 'ansi'")
        self.render_mode = render_mode
        self.max_episode_steps = int(max_episode_steps)
        self.observation_space = spaces.Discrete(self.world.n_states)
        self.action_space = spaces.Discrete(self.world.n_actions)
        self._state = self.world.start_state
        self._steps = 0

    def _info(self) -> dict[str, Any]:
        return {"cell": self.world.coords(self._state)}

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[int, dict[str, Any]]:
        """Start at the start cell."""
        super().reset(seed=seed)
        self._state = self.world.start_state
        self._steps = 0
        return int(self._state), self._info()

    def step(self, action: int) -> tuple[int, float, bool, bool, dict[str, Any]]:
        """One move: (observation, reward, terminated, truncated, info)."""
        a = int(action)
        if not self.action_space.contains(a):
            raise ValueError(f"action {action} is not in {list(range(len(ACTIONS)))}")
        s = self._state
        reward = float(self.reward[s, a])
        self._state = int(self.world.next_state[s, a])
        self._steps += 1
        terminated = a == FINAL
        truncated = not terminated and self._steps >= self.max_episode_steps
        return int(self._state), reward, terminated, truncated, self._info()

    def render(self) -> str | None:
        """Text picture of the world with the agent as ``A`` (``render_mode="ansi"``)."""
        if self.render_mode != "ansi":
            return None
        from agent.worlds import render

        rows = [list(r) for r in render(self.world).splitlines()]
        x, y = self.world.coords(self._state)
        rows[self.world.y_max - y][x - self.world.x_min] = "A"
        return "\n".join("".join(r) for r in rows) + "\n"


#: Gymnasium id: ``gymnasium.make(ENV_ID, world=..., reward=...)``.
ENV_ID = "errp_irl/GridWorld-v0"
if ENV_ID not in gym.registry:
    gym.register(id=ENV_ID, entry_point="agent.gym_env:GridWorldEnv")
