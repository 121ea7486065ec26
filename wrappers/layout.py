"""Where the sub-goal goes in the observation: the wrapped space and the merge, batched.

Three modes. ``"dict"`` adds a key beside the env's own (a Box observation becomes
``{"observation": ..., key: ...}``). ``"concat"`` appends the sub-goal to a flat vector: to the
``observation`` key of a Dict env that has one (so goal envs keep ``achieved_goal`` and
``desired_goal`` for HER), otherwise to the whole flattened observation. ``"goal"`` makes the
sub-goal the goal of a goal-reaching learner: ``{"observation", "achieved_goal",
"desired_goal"}`` where ``achieved_goal`` is the state's goal entries (a goal env's own
``achieved_goal``, or chosen entries of a Box observation) and ``desired_goal`` the sub-goal in
the same coordinates, in place of the env's own goal.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
from gymnasium import spaces

from hdt_agent.spaces import batch_of_one, first_of_batch, flatten_batch

from .bonus import SubGoalBonus

__all__ = ["MODES", "SubGoalLayout", "subgoal_layout"]

MODES = ("dict", "concat", "goal")


def _unbounded(dim: int) -> spaces.Box:
    return spaces.Box(-np.inf, np.inf, (dim,), np.float32)


def _appended(box: spaces.Space, dim: int) -> spaces.Box:
    """``box`` flattened with ``dim`` unbounded entries after it, in a dtype that holds both."""
    if not isinstance(box, spaces.Box):
        raise TypeError(f"'concat' mode appends the sub-goal to a Box, not to {box}")
    dtype = np.result_type(box.dtype, np.float32)
    low = np.concatenate([box.low.reshape(-1).astype(dtype), np.full(dim, -np.inf, dtype)])
    high = np.concatenate([box.high.reshape(-1).astype(dtype), np.full(dim, np.inf, dtype)])
    return spaces.Box(low, high, dtype=dtype)


class SubGoalLayout:
    """The wrapped observation space, and how to merge env observations with sub-goals.

    :param env_space: the env's observation space (Box, or Dict of Box).
    :param subgoal_dim: length of one sub-goal vector.
    :param mode: ``"dict"``, ``"concat"`` or ``"goal"`` (see the module's docstring).
    :param subgoal_key: the Dict key of the sub-goal in ``"dict"`` mode.
    :param goal_indices: in ``"goal"`` mode, the flat observation entries that make a goal (a
        goal env's ``achieved_goal`` entries; for a Box env, e.g. PointMaze's position,
        ``[0, 1]``); a sub-goal of ``subgoal_dim == len(goal_indices)`` holds only those.
    :raises ValueError: on an unknown mode or a key the env already uses, or, in ``"goal"``
        mode, without goal entries or on a Dict env that is no goal env.
    """

    def __init__(self, env_space: spaces.Space, subgoal_dim: int, mode: str = "dict",
                 subgoal_key: str = "subgoal",
                 goal_indices: np.ndarray | None = None) -> None:
        if mode not in MODES:
            raise ValueError(f"unknown mode {mode!r}; choose one of {list(MODES)}")
        self.env_space = env_space
        self.subgoal_dim = subgoal_dim
        self.mode = mode
        self.subgoal_key = subgoal_key
        self.goal_indices = goal_indices
        self.observation_space: spaces.Dict | spaces.Box
        if mode == "goal":
            self.observation_space = self._goal_space()
        elif mode == "dict":
            own = (list(env_space.spaces.items()) if isinstance(env_space, spaces.Dict)
                   else [("observation", env_space)])
            if subgoal_key in dict(own):
                raise ValueError(f"the observation already has a key {subgoal_key!r}; pass "
                                 "another subgoal_key")
            # A list of pairs keeps the env's key order (a plain dict would be sorted).
            self.observation_space = spaces.Dict(own + [(subgoal_key, _unbounded(subgoal_dim))])
        elif isinstance(env_space, spaces.Dict) and "observation" in env_space.spaces:
            self.observation_space = spaces.Dict([
                (k, _appended(child, subgoal_dim) if k == "observation" else child)
                for k, child in env_space.spaces.items()
            ])
        else:
            flat = spaces.flatten_space(env_space)
            self.observation_space = _appended(flat, subgoal_dim)

    def _goal_space(self) -> spaces.Dict:
        env_space, indices = self.env_space, self.goal_indices
        if indices is None:
            raise ValueError("'goal' mode needs the observation entries a goal holds: "
                             "distance_indices, the sub-goal's subgoal_dims, or a goal env")
        if isinstance(env_space, spaces.Dict):
            if not {"observation", "achieved_goal", "desired_goal"} <= set(env_space.spaces):
                raise ValueError(f"'goal' mode on a Dict env needs a goal env's observation, "
                                 f"achieved_goal and desired_goal keys, got {env_space}")
            observation = env_space["observation"]
        else:
            observation = spaces.flatten_space(env_space)
        goal = _unbounded(len(indices))
        return spaces.Dict([("observation", observation), ("achieved_goal", goal),
                            ("desired_goal", goal)])

    def goal_part(self, subgoals: np.ndarray) -> np.ndarray:
        """``(n, len(goal_indices))``: the goal entries of sub-goals (all of a sub-goal that
        holds only those), the coordinates of ``achieved_goal``."""
        assert self.goal_indices is not None  # set in "goal" mode, the only caller
        subgoals = np.asarray(subgoals, dtype=np.float32)
        if subgoals.shape[1] == len(self.goal_indices):
            return subgoals
        return subgoals[:, self.goal_indices]

    def achieved(self, observations: Any) -> np.ndarray:
        """``(n, len(goal_indices))``: the goal entries of a batch of env observations."""
        assert self.goal_indices is not None
        flat = flatten_batch(self.env_space, observations)
        return flat[:, self.goal_indices]

    def merge(self, observations: Any, subgoals: np.ndarray) -> Any:
        """Wrapped observations from a batch of env observations and their sub-goals.

        :param observations: a batch of env observations (arrays, or a mapping of arrays).
        :param subgoals: ``(n, subgoal_dim)``.
        :return: a batch of observations of :attr:`observation_space`.
        """
        subgoals = np.asarray(subgoals, dtype=np.float32)
        space = self.observation_space
        if self.mode == "goal":
            own = (observations["observation"] if isinstance(observations, Mapping)
                   else np.asarray(observations).reshape(len(subgoals), -1))
            return {"observation": own, "achieved_goal": self.achieved(observations),
                    "desired_goal": self.goal_part(subgoals)}
        if isinstance(space, spaces.Dict) and self.mode == "dict":
            own = (observations if isinstance(observations, Mapping)
                   else {"observation": observations})
            merged = {k: own[k] for k in space.spaces if k != self.subgoal_key}
            merged[self.subgoal_key] = subgoals
            return merged
        if isinstance(space, spaces.Dict):  # "concat" onto the Dict's observation key
            merged = {k: observations[k] for k in space.spaces}
            observation = np.asarray(merged["observation"])
            merged["observation"] = np.concatenate(
                [observation.reshape(len(observation), -1), subgoals], axis=1,
            ).astype(space["observation"].dtype, copy=False)
            return merged
        if isinstance(self.env_space, spaces.Box):
            # Reshaped rather than flatten_batch-ed, which would round a float64 Box to float32.
            flat = np.asarray(observations).reshape(len(subgoals), -1)
        else:
            flat = flatten_batch(self.env_space, observations)
        return np.concatenate([flat, subgoals], axis=1).astype(space.dtype, copy=False)

    def merge_one(self, observation: Any, subgoal: np.ndarray) -> Any:
        """:meth:`merge` for one observation and its ``(subgoal_dim,)`` sub-goal.

        :param observation: one env observation.
        :param subgoal: its sub-goal.
        """
        merged = self.merge(batch_of_one(self.env_space, observation), np.asarray(subgoal)[None])
        return first_of_batch(self.observation_space, merged)


def subgoal_layout(env_space: spaces.Space, subgoal_dim: int, mode: str, subgoal_key: str,
                   bonus: SubGoalBonus) -> SubGoalLayout:
    """The layout a wrapper uses: in ``"goal"`` mode, with the bonus's distance entries as the
    goal's (and no bonus: the reward is reaching the sub-goal itself).

    :raises ValueError: for a bonus in ``"goal"`` mode, or as :class:`SubGoalLayout`.
    """
    if mode == "goal" and bonus.scale:
        raise ValueError("'goal' mode pays for reaching the sub-goal itself: leave "
                         "bonus_scale at 0")
    return SubGoalLayout(env_space, subgoal_dim, mode, subgoal_key,
                         bonus.indices if mode == "goal" else None)
