"""A picklable env factory for ``SubprocVecEnv``: the agent is loaded inside each worker.

Only a path and plain arguments cross the process boundary, so it works with every start
method (``forkserver``, SB3's default on Linux, and ``spawn``); torch in each worker runs on one
thread, since the workers already run side by side on the machine's cores.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import gymnasium as gym
import torch

from .subgoal import SubGoalObservationWrapper

__all__ = ["SubGoalEnvFactory"]


@dataclass(frozen=True)
class SubGoalEnvFactory:
    """Makes ``SubGoalObservationWrapper(make_env(), HDTAgent.load(agent_path))`` when called.

    :param env: a gymnasium env id (``"module:Env-v0"`` imports ``module`` first, e.g.
        ``"gymnasium_robotics:PointMaze_UMaze-v3"``), or a picklable callable that returns the
        env (a module-level function or a ``functools.partial`` of one).
    :param agent_path: a saved :class:`~hdt_agent.HDTAgent`, loaded on CPU in the worker.
    :param env_kwargs: keyword arguments for ``gym.make`` or the callable.
    :param wrapper_kwargs: keyword arguments for :class:`SubGoalObservationWrapper` (``mode``,
        ``bonus_scale``, ...).
    :param torch_threads: torch threads in the process that calls the factory (``None``: leave
        them as they are, e.g. when the factory runs in the main process).

    Example::

        factory = SubGoalEnvFactory("gymnasium_robotics:PointMaze_UMaze-v3", "hdt.zip")
        env = SubprocVecEnv([factory] * 4)
    """

    env: str | Callable[..., gym.Env]
    agent_path: str | os.PathLike
    env_kwargs: Mapping[str, Any] = field(default_factory=dict)
    wrapper_kwargs: Mapping[str, Any] = field(default_factory=dict)
    torch_threads: int | None = 1

    def __call__(self) -> SubGoalObservationWrapper:
        """Make the env, load the agent and wrap the env (in the calling process)."""
        if self.torch_threads is not None:
            torch.set_num_threads(self.torch_threads)
        if isinstance(self.env, str):
            env = gym.make(self.env, **self.env_kwargs)
        else:
            env = self.env(**self.env_kwargs)
        return SubGoalObservationWrapper(env, os.fspath(self.agent_path), **self.wrapper_kwargs)
