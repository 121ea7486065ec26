"""``SubGoalObservationWrapper``: the HDT high level's current sub-goal in the observation.

It keeps the episode's history (observations and the high level's own past sub-goals), so it
is a :class:`gymnasium.Wrapper`, not a stateless ``ObservationWrapper``. ``reset`` clears the
history; every ``step`` asks the high level for the next sub-goal and adds it to the
observation (see :mod:`hdt_agent.wrappers.layout`).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np

from hdt_agent.spaces import batch_of_one, flatten_batch

from .bonus import BONUS_KEY, SubGoalBonus, bonus_from_info
from .goal import ENV_REWARD_KEY, goal_rewards
from .high_level import HighLevel, HighLevelLike
from .layout import subgoal_layout

__all__ = ["SubGoalObservationWrapper"]


class SubGoalObservationWrapper(gym.Wrapper):
    """Adds the HDT high level's current sub-goal to every observation, for any agent.

    Every step's ``info`` gets ``"subgoal"`` (the sub-goal the step's action pursued, i.e. the
    one in the previous observation), ``"subgoal_distance"`` (how far the new state is from it,
    see :mod:`hdt_agent.wrappers.bonus`) and ``"subgoal_bonus"`` (the bonus added to the
    reward, 0 when off). ``reset``'s ``info`` gets the first sub-goal and its distance from the
    first state.

    Goal envs keep ``observation``, ``achieved_goal`` and ``desired_goal``, and
    :meth:`compute_reward` is the env's plus the bonus recorded in ``info``, so SB3's
    ``HerReplayBuffer`` works. HER passes infos to ``compute_reward`` only with
    ``replay_buffer_kwargs=dict(copy_info_dict=True)``; without it relabelled rewards carry no
    bonus.

    ``mode="goal"`` makes the sub-goal the goal of a goal-reaching learner (SAC + HER): the
    observation is ``{"observation", "achieved_goal", "desired_goal"}`` with the sub-goal, in
    ``achieved_goal``'s coordinates, as ``desired_goal``; the reward and :meth:`compute_reward`
    are :func:`~hdt_agent.wrappers.goal.goal_rewards` (0 within ``bonus_threshold`` of the
    sub-goal, else -1); ``info["env_reward"]`` keeps the env's own reward, and the env's own
    termination (and success info) still end the real task.

    For ``SubprocVecEnv`` pass a path (the agent is then loaded in the worker) or use
    :class:`~hdt_agent.wrappers.SubGoalEnvFactory`; on a VecEnv,
    :class:`~hdt_agent.wrappers.SubGoalVecEnvWrapper`
    runs the high level once per step for all envs.

    :param env: the env; its observation space must be the one the high level was trained on.
    :param high_level: an :class:`~hdt_agent.HDTAgent`, a path to a saved one (loaded on CPU),
        or a callable with ``predict_subgoal``'s signature (see
        :mod:`hdt_agent.wrappers.high_level`).
    :param mode: ``"dict"``: a key beside the env's own (a Box observation becomes
        ``{"observation": ..., subgoal_key: ...}``); ``"concat"``: appended to the flat
        observation (to the ``observation`` key of a Dict env that has one); ``"goal"``: the
        sub-goal as the goal (above), its entries those of ``distance_indices``.
    :param subgoal_key: the sub-goal's key in ``"dict"`` mode.
    :param bonus_scale: reward added when the new state is within ``bonus_threshold`` of the
        pursued sub-goal; 0 (the default) turns the bonus off.
    :param bonus_threshold: distance within which a sub-goal counts as reached (the bonus's,
        and in ``"goal"`` mode the reward's).
    :param distance_indices: flat observation entries the distance compares; ``None``:
        ``achieved_goal``'s for goal envs, else all.
    :raises ValueError: if the high level was trained on another observation space (naming
        both), on a bad ``mode`` / ``subgoal_key``, or in ``"goal"`` mode with a bonus or
        without goal entries (a Box env needs ``distance_indices`` or an agent with
        ``subgoal_dims``).

    Example::

        env = SubGoalObservationWrapper(make_env("umaze", continuing_task=False), agent)
        PPO("MultiInputPolicy", env).learn(10_000)
    """

    def __init__(
        self,
        env: gym.Env,
        high_level: HighLevelLike,
        *,
        mode: str = "dict",
        subgoal_key: str = "subgoal",
        bonus_scale: float = 0.0,
        bonus_threshold: float = 0.5,
        distance_indices: Sequence[int] | None = None,
    ) -> None:
        super().__init__(env)
        env_space = env.observation_space
        self.high_level = HighLevel(high_level, env_space)
        self.bonus = SubGoalBonus(env_space, bonus_scale, bonus_threshold,
                                  self.high_level.distance_indices(distance_indices))
        self.layout = subgoal_layout(env_space, self.high_level.subgoal_dim, mode, subgoal_key,
                                     self.bonus)
        self.observation_space = self.layout.observation_space
        self._subgoal: np.ndarray | None = None

    def _next_subgoal(self, observation: Any, episode_start: bool) -> np.ndarray:
        batch = batch_of_one(self.env.observation_space, observation)
        return self.high_level.step(batch, np.array([episode_start]))[0]

    def _distance(self, observation: Any, subgoal: np.ndarray) -> float:
        flat = flatten_batch(self.env.observation_space,
                             batch_of_one(self.env.observation_space, observation))
        return float(self.bonus.distances(flat, subgoal[None])[0])

    def reset(self, *, seed: int | None = None,
              options: dict[str, Any] | None = None) -> tuple[Any, dict[str, Any]]:
        """Reset the env and the history; the first sub-goal comes with the first observation.

        :param seed: passed to the env.
        :param options: passed to the env.
        """
        observation, info = self.env.reset(seed=seed, options=options)
        self._subgoal = self._next_subgoal(observation, episode_start=True)
        info = {**info, "subgoal": self._subgoal,
                "subgoal_distance": self._distance(observation, self._subgoal)}
        return self.layout.merge_one(observation, self._subgoal), info

    def step(self, action: Any) -> tuple[Any, SupportsFloat, bool, bool, dict[str, Any]]:
        """Step the env, pay the bonus for the pursued sub-goal, and show the next one.

        :param action: the env's action.
        """
        if self._subgoal is None:
            raise RuntimeError("call reset() before step()")
        observation, reward, terminated, truncated, info = self.env.step(action)
        pursued = self._subgoal
        distance = self._distance(observation, pursued)
        bonus = float(self.bonus.rewards(np.array([distance]))[0])
        self._subgoal = self._next_subgoal(observation, episode_start=False)
        info = {**info, "subgoal": pursued, "subgoal_distance": distance, BONUS_KEY: bonus}
        if self.layout.mode == "goal":
            info[ENV_REWARD_KEY] = float(reward)
            reached = self.layout.achieved(batch_of_one(self.env.observation_space, observation))
            reward = goal_rewards(reached[0], self.layout.goal_part(pursued[None])[0],
                                  self.bonus.threshold)
        return (self.layout.merge_one(observation, self._subgoal), float(reward) + bonus,
                terminated, truncated, info)

    def compute_reward(self, achieved_goal: np.ndarray, desired_goal: np.ndarray,
                       info: Any) -> float | np.ndarray:
        """The env's ``compute_reward`` plus the bonus recorded in ``info`` (batched too); in
        ``"goal"`` mode, :func:`~hdt_agent.wrappers.goal.goal_rewards`.

        The bonus depends on the sub-goal, not on the goal, so HER's relabelled goals keep it.

        :param achieved_goal: one achieved goal or a batch of them.
        :param desired_goal: the matching desired goal(s).
        :param info: the step's info dict, or a sequence of them for a batch.
        """
        if self.layout.mode == "goal":
            return goal_rewards(achieved_goal, desired_goal, self.bonus.threshold)
        reward = self.env.get_wrapper_attr("compute_reward")(achieved_goal, desired_goal, info)
        return reward + bonus_from_info(info)
