"""The reward of ``"goal"`` mode: reaching the pursued sub-goal.

A goal-reaching learner (SB3's SAC with ``HerReplayBuffer``) is asked to reach the sub-goal in
``desired_goal``: the reward of a step is 0 when its ``achieved_goal`` lies within
``threshold`` of the desired goal, else -1 (the sparse convention of HER's own tasks, which
keeps the learner's value estimates pessimistic until it reaches something). The env's own
reward stays in ``info["env_reward"]``; a ``Monitor`` inside the wrapper records the real
task's return.
"""

from __future__ import annotations

import numpy as np

__all__ = ["ENV_REWARD_KEY", "goal_rewards"]

ENV_REWARD_KEY = "env_reward"


def goal_rewards(achieved_goal: np.ndarray, desired_goal: np.ndarray,
                 threshold: float) -> float | np.ndarray:
    """0 where ``achieved_goal`` lies within ``threshold`` of ``desired_goal``, else -1.

    :param achieved_goal: one goal ``(d,)`` or a batch ``(n, d)``.
    :param desired_goal: the same shape.
    :param threshold: the distance within which the sub-goal counts as reached.
    :return: a float for one goal, ``(n,)`` float32 for a batch.
    """
    distance = np.linalg.norm(np.asarray(achieved_goal, np.float32)
                              - np.asarray(desired_goal, np.float32), axis=-1)
    rewards = np.where(distance <= threshold, 0.0, -1.0).astype(np.float32)
    return float(rewards) if rewards.ndim == 0 else rewards
