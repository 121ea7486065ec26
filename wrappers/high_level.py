"""The high level a wrapper asks for sub-goals: an agent, a saved agent's path, or a callable.

:class:`HighLevel` turns any of them into one thing: batched sub-goals for a batch of
observations, with the recurrent state (the per-env history) kept inside, SB3's
recurrent convention (``episode_start`` clears an env's history).
"""

from __future__ import annotations

import copy
import os
from collections.abc import Callable, Sequence
from typing import Any, Protocol, runtime_checkable

import numpy as np
from gymnasium import spaces

from hdt_agent import HDTAgent
from hdt_agent.spaces import flat_dim, same_layout

__all__ = ["HighLevel", "HighLevelLike", "SubGoalAgent", "SubGoalFunction"]

#: ``(observation, state, episode_start) -> (subgoals, state)``, like
#: :meth:`hdt_agent.HDTAgent.predict_subgoal`: batched observations in, ``(n, d)`` out; called
#: with ``state=None`` first, it must return a fresh state.
SubGoalFunction = Callable[[Any, Any, np.ndarray], tuple[np.ndarray, Any]]


@runtime_checkable
class SubGoalAgent(Protocol):
    """What the wrappers use of an agent such as :class:`~hdt_agent.HDTAgent`."""

    observation_space: spaces.Space

    def reset(self) -> None: ...

    def predict_subgoal(self, observation: Any, state: Any = None,
                        episode_start: np.ndarray | None = None) -> tuple[np.ndarray, Any]: ...


HighLevelLike = HDTAgent | SubGoalAgent | str | os.PathLike[str] | SubGoalFunction


class HighLevel:
    """Sub-goals for batches of observations from an HDT agent, a path to one, or a callable.

    An agent is used through a shallow copy, so the wrapper's history never touches the agent's
    own context (the one ``agent.predict(obs)`` uses); the networks are shared, not copied.

    :param high_level: a :class:`SubGoalAgent`, an object with ``predict_subgoal``, ``reset``
        and ``observation_space`` (an :class:`~hdt_agent.HDTAgent`), a path to a saved
        ``HDTAgent`` (loaded on CPU here, so in the process that steps the env), or a
        :data:`SubGoalFunction`. A callable's ``observation_space`` attribute, when it has
        one, is checked like an agent's.
    :param env_space: the observation space of the env being wrapped.
    :raises ValueError: if the high level was trained on observations of another layout
        (:func:`~hdt_agent.spaces.same_layout`).
    :raises TypeError: if ``high_level`` is none of the above.
    """

    def __init__(self, high_level: HighLevelLike, env_space: spaces.Space) -> None:
        trained_on: spaces.Space | None
        if isinstance(high_level, (str, os.PathLike)):
            high_level = HDTAgent.load(os.fspath(high_level), device="cpu")
        if isinstance(high_level, SubGoalAgent):
            agent = copy.copy(high_level)
            agent.reset()  # the copy starts without the agent's own context
            self.function: SubGoalFunction = agent.predict_subgoal
            trained_on = agent.observation_space
        elif callable(high_level):
            self.function = high_level
            trained_on = getattr(high_level, "observation_space", None)
        else:
            raise TypeError(f"high_level must be an HDTAgent, a path to a saved one or a "
                            f"callable, not {type(high_level).__name__}")
        # The same layout is enough (the networks read float32 vectors): an agent trained on
        # recorded float32 observations serves the env's float64 ones.
        if trained_on is not None and not same_layout(trained_on, env_space):
            raise ValueError(f"the high level was trained on observation space {trained_on}, "
                             f"but the env's observation space is {env_space}")
        self.subgoal_dim = getattr(high_level, "subgoal_dim", None) or flat_dim(env_space)
        # The state entries an agent's sub-goals hold (HDTConfig.subgoal_dims), if only some.
        self.state_dims = getattr(getattr(high_level, "config", None), "subgoal_dims", None)
        self.state: Any = None

    def distance_indices(self, requested: Sequence[int] | None) -> Sequence[int] | None:
        """The flat observation entries a sub-goal bonus compares: ``requested``, else the
        entries the sub-goals hold when they hold only some.

        :raises ValueError: if ``requested`` differs from the entries the sub-goals hold.
        """
        if requested is None:
            return self.state_dims
        if self.state_dims is not None and list(requested) != list(self.state_dims):
            raise ValueError(f"distance_indices {list(requested)} differ from the state entries "
                             f"{self.state_dims} the agent's sub-goals hold")
        return requested

    def _call(self, observations: Any, episode_start: np.ndarray,
              state: Any) -> tuple[np.ndarray, Any]:
        subgoals, state = self.function(observations, state, episode_start)
        subgoals = np.asarray(subgoals, dtype=np.float32)
        if subgoals.shape != (len(episode_start), self.subgoal_dim):
            raise ValueError(f"the high level returned sub-goals of shape {subgoals.shape}; "
                             f"expected ({len(episode_start)}, {self.subgoal_dim}), one flat "
                             "observation-sized vector per env")
        return subgoals, state

    def step(self, observations: Any, episode_start: np.ndarray) -> np.ndarray:
        """The next sub-goal of every env, advancing their histories.

        :param observations: a batch of observations, one per env.
        :param episode_start: ``(n,)`` bool, True where the observation begins an episode.
        :return: ``(n, subgoal_dim)`` float32.
        """
        subgoals, self.state = self._call(observations, np.asarray(episode_start, bool),
                                          self.state)
        return subgoals

    def peek(self, observations: Any, n_envs: int) -> np.ndarray:
        """The sub-goals :meth:`step` would return now (no episode starts), without advancing.

        :param observations: a batch of observations, one per env.
        :param n_envs: the batch size.
        :return: ``(n_envs, subgoal_dim)`` float32.
        """
        subgoals, _ = self._call(observations, np.zeros(n_envs, bool), copy.deepcopy(self.state))
        return subgoals
