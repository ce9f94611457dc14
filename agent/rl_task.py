"""The report's plain-RL experiment: Q-learning from start to goal, ErrP as a reward penalty.

Reward: ``goal_reward`` for ``final`` at the goal, ``wrong_final_reward`` for ``final``
elsewhere (``final`` always ends the episode: it is a guess that the goal is reached),
``step_reward`` for every move, minus ``errp_penalty`` times the decoded ErrP bit of the
move when an ErrP source (the distance model) is given. Learning stops at the first episode
after which the greedy rollout from the start is a shortest path to the goal, then ``final``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from agent.errp_source import ErrPSource, Move
from agent.gridworld import FINAL, GridWorld
from agent.qlearning import epsilon_greedy


@dataclass
class RLRunRecord:
    """One plain-RL run.

    Attributes
    ----------
    converged : bool
        Whether the greedy policy became a shortest path within ``max_episodes``.
    episodes : int
    env_steps : int
    episode_lengths : list of int
    """

    converged: bool
    episodes: int
    env_steps: int
    episode_lengths: list[int]


def is_shortest_path(world: GridWorld, q: list[list[float]]) -> bool:
    """Whether the greedy rollout of ``q`` reaches the goal in the fewest moves, then stops."""
    gx, gy = world.goal
    x, y = world.start
    shortest = abs(gx - x) + abs(gy - y)
    s = world.start_state
    nxt = world.next_state
    for _ in range(shortest):
        row = q[s]
        a = row.index(max(row))
        if a == FINAL:
            return False
        s2 = int(nxt[s, a])
        x2, y2 = world.coords(s2)
        if abs(gx - x2) + abs(gy - y2) >= abs(gx - x) + abs(gy - y):
            return False
        s, x, y = s2, x2, y2
    row = q[s]
    return s == world.goal_state and row.index(max(row)) == FINAL


def run_rl(
    world: GridWorld,
    source: ErrPSource | None,
    *,
    rng: np.random.Generator,
    alpha: float = 0.5,
    epsilon: float = 0.1,
    gamma: float = 0.9,
    goal_reward: float = 1.0,
    wrong_final_reward: float = -1.0,
    step_reward: float = -0.01,
    errp_penalty: float = 1.0,
    max_episodes: int = 1000,
    max_episode_steps: int = 100,
) -> RLRunRecord:
    """Q-learning until the greedy policy is a shortest path (or ``max_episodes``)."""
    n_actions = world.n_actions
    nxt = world.next_state.tolist()
    q = [[0.0] * n_actions for _ in range(world.n_states)]
    goal = world.goal_state
    steps = 0
    lengths: list[int] = []
    move_id = 0
    block = 8192
    u = rng.random(block).tolist()
    k = 0
    for _ in range(max_episodes):
        s = world.start_state
        n = 0
        for n in range(1, max_episode_steps + 1):  # noqa: B007 - n is the episode length
            if k + 2 >= block:
                u = rng.random(block).tolist()
                k = 0
            row = q[s]
            a = epsilon_greedy(row, u[k], u[k + 1], epsilon)
            k += 2
            s2 = nxt[s][a]
            r = step_reward
            if a == FINAL:
                r = goal_reward if s == goal else wrong_final_reward
            if source is not None:
                move_id += 1
                p = source.p_error(Move(move_id, s, a, s2))
                if p is not None:
                    r -= errp_penalty * p
            steps += 1
            if a == FINAL:
                row[a] += alpha * (r - row[a])
                break
            row[a] += alpha * (r + gamma * max(q[s2]) - row[a])
            s = s2
        lengths.append(n)
        if is_shortest_path(world, q):
            return RLRunRecord(True, len(lengths), steps, lengths)
    return RLRunRecord(False, len(lengths), steps, lengths)
