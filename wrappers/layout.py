"""Where the sub-goal goes in the observation: the wrapped space and the merge, batched.

Two modes. ``"dict"`` adds a key beside the env's own (a Box observation becomes
``{"observation": ..., key: ...}``). ``"concat"`` appends the sub-goal to a flat vector: to the
``observation`` key of a Dict env that has one (so goal envs keep ``achieved_goal`` and
``desired_goal`` for HER), otherwise to the whole flattened observation.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
from gymnasium import spaces

from hdt_agent.spaces import batch_of_one, first_of_batch, flatten_batch

__all__ = ["MODES", "SubGoalLayout"]

MODES = ("dict", "concat")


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
    :param mode: ``"dict"`` or ``"concat"`` (see the module's docstring).
    :param subgoal_key: the Dict key of the sub-goal in ``"dict"`` mode.
    :raises ValueError: on an unknown mode or a key the env already uses.
    """

    def __init__(self, env_space: spaces.Space, subgoal_dim: int, mode: str = "dict",
                 subgoal_key: str = "subgoal") -> None:
        if mode not in MODES:
            raise ValueError(f"unknown mode {mode!r}; choose one of {list(MODES)}")
        self.env_space = env_space
        self.subgoal_dim = subgoal_dim
        self.mode = mode
        self.subgoal_key = subgoal_key
        self.observation_space: spaces.Dict | spaces.Box
        if mode == "dict":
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

    def merge(self, observations: Any, subgoals: np.ndarray) -> Any:
        """Wrapped observations from a batch of env observations and their sub-goals.

        :param observations: a batch of env observations (arrays, or a mapping of arrays).
        :param subgoals: ``(n, subgoal_dim)``.
        :return: a batch of observations of :attr:`observation_space`.
        """
        subgoals = np.asarray(subgoals, dtype=np.float32)
        space = self.observation_space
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
