"""Every world as a Gymnasium environment."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
from gymnasium.utils.env_checker import check_env

from agent.gridworld import FINAL, UP
from agent.gym_env import ENV_ID, GridWorldEnv
from agent.worlds import load_world


def test_check_env_passes_on_the_report_world_and_the_maze():
    check_env(gym.make(ENV_ID).unwrapped)
    check_env(gym.make(ENV_ID, world=load_world("maze50").world, render_mode="ansi").unwrapped)


def test_episode_follows_the_world_and_rewards():
    env = GridWorldEnv(max_episode_steps=3)
    obs, info = env.reset(seed=0)
    assert obs == env.world.start_state and info["cell"] == (0, 0)
    obs, r, term, trunc, _ = env.step(UP)
    assert obs == env.world.state_index(0, 1) and r == -0.01 and not term and not trunc
    _, r, term, _, _ = env.step(FINAL)
    assert term and r == -1.0


def test_truncation_and_custom_reward():
    world = load_world("report").world
    reward = np.zeros((world.n_states, world.n_actions))
    reward[world.start_state, UP] = 5.0
    env = GridWorldEnv(world, reward=reward, max_episode_steps=2)
    env.reset(seed=1)
    assert env.step(UP)[1] == 5.0
    assert env.step(UP)[3]  # truncated after two moves
