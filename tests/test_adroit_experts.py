"""The Adroit demonstrators succeed by the env's own ``info["success"]`` and keep it, acting
only through actions in the env's space (float32, in [-1, 1])."""

import gymnasium as gym
import numpy as np
import pytest
from hdt_agent.zoo.datasets.adroit import ADROIT_TASKS, make_expert


def _play(env: gym.Env, expert, seed: int) -> list[bool]:
    """One episode's ``info["success"]`` at every step."""
    obs, _ = env.reset(seed=seed)
    expert.reset()
    successes, done = [], False
    while not done:
        action = expert(obs)
        assert action.shape == env.action_space.shape
        assert action.dtype == np.float32 and np.abs(action).max() <= 1.0
        obs, _, terminated, truncated, info = env.step(action)
        successes.append(bool(info["success"]))
        done = terminated or truncated
    return successes


# Seeded episodes each demonstrator solves and holds to the end; Pen's are 60 steps (the
# planner costs ~60 ms a step) and it succeeds by step 30 on them.
EPISODES = {"door": ((0, 1, 2), None), "hammer": ((0, 1, 2), None), "pen": ((1, 7), 60),
            "relocate": ((0, 1, 2), None)}


@pytest.mark.parametrize("task", sorted(EPISODES))
def test_the_demonstrator_succeeds_and_keeps_its_success(task):
    seeds, steps = EPISODES[task]
    env = gym.make(ADROIT_TASKS[task].env_id, max_episode_steps=steps)
    for seed in seeds:
        successes = _play(env, make_expert(task, env, seed=0), seed)
        assert any(successes[:30] if task == "pen" else successes) and successes[-1], seed
    env.close()
