"""``SubGoalVecEnvWrapper``: the sub-goal wrapper on an SB3 VecEnv, high level batched.

One batched high-level call per VecEnv step serves every env (``episode_start`` from the
dones clears the envs whose episode just restarted). On steps where some episode ends, one more
batched call, on a copy of the history, gives the terminal observations their sub-goals, so
``infos[i]["terminal_observation"]`` has the same keys as any observation (PPO and SAC bootstrap
from it on truncation) and the same sub-goal the per-env wrapper would show.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper
from stable_baselines3.common.vec_env.base_vec_env import VecEnvIndices, VecEnvStepReturn

from hdt_agent.spaces import flatten_batch

from .bonus import BONUS_KEY, SubGoalBonus, bonus_from_info
from .goal import ENV_REWARD_KEY, goal_rewards
from .high_level import HighLevel, HighLevelLike
from .layout import subgoal_layout

__all__ = ["SubGoalVecEnvWrapper"]


class SubGoalVecEnvWrapper(VecEnvWrapper):
    """:class:`~hdt_agent.wrappers.SubGoalObservationWrapper` for a whole VecEnv, the high level
    batched.

    Same observations, rewards and infos as wrapping each env, but one high-level call per step
    for all envs instead of one per env. ``env_method("compute_reward", ...)`` (what
    ``HerReplayBuffer`` calls) adds the bonus recorded in the infos to the envs' reward; in
    ``"goal"`` mode it is the sub-goal's reward (:func:`~hdt_agent.wrappers.goal.goal_rewards`),
    as every step's reward, with the env's own in ``info["env_reward"]``.

    :param venv: the VecEnv; its observation space must be the one the high level was trained
        on.
    :param high_level: an :class:`~hdt_agent.HDTAgent`, a path to a saved one, or a callable
        with ``predict_subgoal``'s signature.
    :param mode: ``"dict"``, ``"concat"`` or ``"goal"``, as for the per-env wrapper.
    :param subgoal_key: the sub-goal's key in ``"dict"`` mode.
    :param bonus_scale: sub-goal reaching bonus (0: off).
    :param bonus_threshold: distance within which a sub-goal counts as reached.
    :param distance_indices: flat observation entries the distance compares (``None``:
        ``achieved_goal``'s for goal envs, else all).
    :raises ValueError: if the high level was trained on another observation space.
    """

    def __init__(
        self,
        venv: VecEnv,
        high_level: HighLevelLike,
        *,
        mode: str = "dict",
        subgoal_key: str = "subgoal",
        bonus_scale: float = 0.0,
        bonus_threshold: float = 0.5,
        distance_indices: Sequence[int] | None = None,
    ) -> None:
        env_space = venv.observation_space
        self.high_level = HighLevel(high_level, env_space)
        self.bonus = SubGoalBonus(env_space, bonus_scale, bonus_threshold,
                                  self.high_level.distance_indices(distance_indices))
        self.layout = subgoal_layout(env_space, self.high_level.subgoal_dim, mode, subgoal_key,
                                     self.bonus)
        super().__init__(venv, observation_space=self.layout.observation_space)
        self._subgoals: np.ndarray | None = None

    def reset(self) -> Any:
        """Reset every env and history; the first sub-goals come with the first observations."""
        observations = self.venv.reset()
        self._subgoals = self.high_level.step(observations, np.ones(self.num_envs, bool))
        return self.layout.merge(observations, self._subgoals)

    def step_wait(self) -> VecEnvStepReturn:
        """Step every env, pay the bonus for the pursued sub-goals, and show the next ones."""
        if self._subgoals is None:
            raise RuntimeError("call reset() before step()")
        observations, rewards, dones, infos = self.venv.step_wait()
        pursued = self._subgoals
        ended = np.flatnonzero(dones)
        # The states the actions led to: for an ended episode, its terminal observation.
        reached = _with_rows(observations, ended,
                             [infos[i]["terminal_observation"] for i in ended])
        distances = self.bonus.distances(flatten_batch(self.venv.observation_space, reached),
                                         pursued)
        bonuses = self.bonus.rewards(distances)
        if self.layout.mode == "goal":
            for info, reward in zip(infos, rewards, strict=True):
                info[ENV_REWARD_KEY] = float(reward)
            rewards = np.asarray(goal_rewards(self.layout.achieved(reached),
                                              self.layout.goal_part(pursued),
                                              self.bonus.threshold), dtype=rewards.dtype)
        if len(ended):
            # Before step(), which advances the histories that peek() copies.
            terminal_subgoals = self.high_level.peek(reached, self.num_envs)
            for env in ended:
                infos[env]["terminal_observation"] = self.layout.merge_one(
                    infos[env]["terminal_observation"], terminal_subgoals[env])
        self._subgoals = self.high_level.step(observations, dones)
        for i, info in enumerate(infos):
            info.update({"subgoal": pursued[i], "subgoal_distance": float(distances[i]),
                         BONUS_KEY: float(bonuses[i])})
        return (self.layout.merge(observations, self._subgoals),
                rewards + bonuses.astype(rewards.dtype), dones, infos)

    def env_method(self, method_name: str, *method_args: Any, indices: VecEnvIndices = None,
                   **method_kwargs: Any) -> list[Any]:
        """Call a method of the envs; ``compute_reward`` gets the bonus from its infos added.

        :param method_name: the method.
        :param method_args: its positional arguments (``compute_reward``: achieved goals,
            desired goals, infos).
        :param indices: which envs (``None``: all).
        :param method_kwargs: its keyword arguments.
        """
        if method_name == "compute_reward" and self.layout.mode == "goal":
            args = [*method_args, *(method_kwargs[k] for k in ("achieved_goal", "desired_goal")
                                    if k in method_kwargs)]
            reward = goal_rewards(args[0], args[1], self.bonus.threshold)
            n = self.num_envs if indices is None else (
                1 if isinstance(indices, int) else len(list(indices)))
            return [reward] * n
        results = self.venv.env_method(method_name, *method_args, indices=indices,
                                       **method_kwargs)
        if method_name != "compute_reward":
            return results
        info = method_args[2] if len(method_args) > 2 else method_kwargs["info"]
        bonus = bonus_from_info(info)
        return [reward + bonus for reward in results]


def _with_rows(observations: Any, rows: np.ndarray, replacements: list[Any]) -> Any:
    """A batch of observations with ``rows`` replaced by single observations (a copy if any)."""
    if len(rows) == 0:
        return observations
    if isinstance(observations, Mapping):
        return {k: _with_rows(value, rows, [r[k] for r in replacements])
                for k, value in observations.items()}
    batch = np.array(observations, copy=True)
    for row, replacement in zip(rows, replacements, strict=True):
        batch[row] = replacement
    return batch
