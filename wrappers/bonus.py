"""The optional sub-goal reaching bonus: a separate reward term, off by default.

After a step from s_t to s_{t+1}, the sub-goal the action pursued is g_t (the one in the
observation of s_t). The bonus is ``scale`` when ``||s_{t+1}[indices] - g_t[indices]|| <=
threshold``, else 0. For goal envs the default ``indices`` are the ``achieved_goal`` entries of
the flat observation (the point's position in PointMaze), so "reached" means "got there", not
"got there with the sub-goal's velocity"; for other envs they are the whole vector.

A positive bonus paid on every step near the sub-goal can be farmed: in envs that end at the
goal, an agent may learn to linger. Keep ``scale`` small next to the task's reward.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from gymnasium import spaces

__all__ = ["BONUS_KEY", "SubGoalBonus", "bonus_from_info", "flat_indices_of"]

BONUS_KEY = "subgoal_bonus"


def flat_indices_of(space: spaces.Dict, key: str) -> np.ndarray:
    """The entries of the flat observation vector that hold Dict key ``key``.

    :param space: a Dict space (flattened in its key order, as :mod:`hdt_agent.spaces` does).
    :param key: one of its top-level keys.
    """
    start = 0
    for name, child in space.spaces.items():
        size = spaces.flatdim(child)
        if name == key:
            return np.arange(start, start + size)
        start += size
    raise KeyError(f"{key!r} is not a key of {space}")


class SubGoalBonus:
    """Distances to the pursued sub-goal and the bonus they earn.

    :param env_space: the env's observation space.
    :param scale: the bonus paid on reaching the sub-goal (0: off).
    :param threshold: the distance within which the sub-goal counts as reached.
    :param indices: the flat observation entries compared; ``None``: ``achieved_goal``'s for a
        Dict space that has one, else all.
    """

    def __init__(self, env_space: spaces.Space, scale: float = 0.0, threshold: float = 0.5,
                 indices: Sequence[int] | np.ndarray | None = None) -> None:
        if threshold < 0:
            raise ValueError(f"bonus_threshold must be >= 0, got {threshold}")
        self.scale = float(scale)
        self.threshold = float(threshold)
        if indices is None and isinstance(env_space, spaces.Dict) and \
                "achieved_goal" in env_space.spaces:
            indices = flat_indices_of(env_space, "achieved_goal")
        self.indices = None if indices is None else np.asarray(indices, dtype=np.int64)
        size = spaces.flatdim(env_space)
        if self.indices is not None and not np.all((self.indices >= 0) & (self.indices < size)):
            raise ValueError(f"distance_indices {self.indices.tolist()} must lie in [0, {size}), "
                             "the flat observation's entries")

    def distances(self, flat_states: np.ndarray, subgoals: np.ndarray) -> np.ndarray:
        """Euclidean distances over :attr:`indices`, one per row.

        :param flat_states: ``(n, d)`` flat observations.
        :param subgoals: ``(n, d)`` sub-goals, or ``(n, len(indices))`` when they hold only
            those entries.
        """
        states = np.asarray(flat_states, np.float32)
        subgoals = np.asarray(subgoals, np.float32)
        if self.indices is not None:
            states = states[:, self.indices]
            if subgoals.shape[1] != len(self.indices):
                subgoals = subgoals[:, self.indices]
        return np.linalg.norm(states - subgoals, axis=1)

    def rewards(self, distances: np.ndarray) -> np.ndarray:
        """The bonus for each distance: ``scale`` within ``threshold``, else 0 (float32).

        :param distances: ``(n,)``.
        """
        return np.where(distances <= self.threshold, self.scale, 0.0).astype(np.float32)


def bonus_from_info(info: Any) -> float | np.ndarray:
    """The bonus recorded in one info dict, or in a sequence of them (for HER's batches).

    Infos without it (e.g. HER's empty ones when ``copy_info_dict=False``) count 0.

    :param info: a step's info dict, or an array/list of them.
    """
    if isinstance(info, Mapping):
        return float(info.get(BONUS_KEY, 0.0))
    return np.array([float(i.get(BONUS_KEY, 0.0)) for i in info], dtype=np.float32)
