"""Returns-to-go at test time, inside SB3's own evaluation loop.

A return-conditioned policy (the decision transformer, HDT with desired returns) starts each
episode from a target return and subtracts every reward it earns. SB3's ``evaluate_policy`` and
``EvalCallback`` never pass rewards to ``predict``, so the agent wraps every env it is given in
:class:`RewardMemory`, a ``VecEnvWrapper`` that remembers the rewards of its last step and the
observation object it returned. ``predict`` recognises that very object (an identity check, so
two envs never mix) and reads the rewards that led to it. In a plain loop, pass
``predict(obs, reward=r)`` instead. Anywhere else the return-to-go cannot be updated; the agent
then keeps it at its last value and warns once.
"""

from __future__ import annotations

import warnings
import weakref
from typing import Any

import numpy as np
import torch
from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper

__all__ = ["RewardMemory", "ReturnConditionedMixin", "resolve_target_return", "return_stats"]


class RewardMemory(VecEnvWrapper):
    """Remembers the last rewards and the last observation object of a VecEnv.

    :param venv: the VecEnv to wrap.
    """

    def __init__(self, venv: VecEnv) -> None:
        super().__init__(venv)
        self.last_observation: Any = None
        self.last_rewards = np.zeros(venv.num_envs, dtype=np.float64)

    def reset(self) -> Any:
        self.last_observation = self.venv.reset()
        self.last_rewards = np.zeros(self.num_envs, dtype=np.float64)
        return self.last_observation

    def step_wait(self):
        observation, rewards, dones, infos = self.venv.step_wait()
        self.last_observation, self.last_rewards = observation, np.asarray(rewards, np.float64)
        return observation, rewards, dones, infos


def resolve_target_return(target: float | str, max_return: float) -> float:
    """A target return from a number or ``"max"`` / ``"half"`` of the dataset's best return."""
    if target == "max":
        return max_return
    if target == "half":
        return max_return / 2
    if isinstance(target, (int, float)) and not isinstance(target, bool):
        return float(target)
    raise ValueError(f"target_return must be a number, 'max' or 'half', got {target!r}")


class ReturnConditionedMixin:
    """Gives an :class:`~hdt_agent.base.OfflineAgent` returns-to-go that count down at test time.

    The agent's config has ``use_returns``, ``target_return`` and ``rtg_scale``; the agent keeps
    a context field ``"rtg"`` of width 1 and calls :meth:`_next_returns_to_go` in its ``_act``
    before pushing the new step.
    """

    @property
    def uses_returns(self) -> bool:
        """Whether the policy is conditioned on returns-to-go (``config.use_returns``)."""
        return self.config.use_returns

    def _data_stats(self, data, config, env) -> dict[str, Any]:
        stats = super()._data_stats(data, config, env)
        return {**stats, **return_stats(config.target_return, config.rtg_scale,
                                        stats["max_return"])}

    def _wrap_env(self, env):
        wrapped = super()._wrap_env(env)
        if not isinstance(wrapped, RewardMemory):
            wrapped = RewardMemory(wrapped)
        if not hasattr(self, "_reward_memories"):
            self._reward_memories = weakref.WeakSet()
        self._reward_memories.add(wrapped)
        return wrapped

    def predict(self, observation, state=None, episode_start=None, deterministic=True,
                reward: float | np.ndarray | None = None):
        """As :meth:`OfflineAgent.predict`; ``reward`` is what the previous action earned (per
        env when batched). Inside SB3's loop on a wrapped env it is found automatically."""
        if reward is None and self.uses_returns:
            for memory in getattr(self, "_reward_memories", ()):
                if memory.last_observation is observation:
                    reward = memory.last_rewards
                    break
        self._pending_rewards = None if reward is None else np.atleast_1d(
            np.asarray(reward, dtype=np.float32))
        try:
            return super().predict(observation, state, episode_start, deterministic)
        finally:
            self._pending_rewards = None

    def _next_returns_to_go(self, context) -> torch.Tensor:
        """(n, 1) scaled returns-to-go for the step about to be pushed into ``context``."""
        target = self.data_stats["target_return"] / self.data_stats["rtg_scale"]
        previous = context.fields["rtg"][:, -1]
        fresh = ~context.mask.any(dim=1, keepdim=True)
        rewards = self._pending_rewards
        if rewards is None:
            if not fresh.all() and not getattr(self, "_warned_no_reward", False):
                warnings.warn(
                    "returns-to-go cannot be updated: predict() got no reward. Evaluate on "
                    "agent.get_env() or agent.wrap_env(env), or pass predict(obs, reward=r).",
                    stacklevel=4)
                self._warned_no_reward = True
            earned = torch.zeros_like(previous)
        else:
            earned = torch.as_tensor(rewards, device=previous.device).reshape(-1, 1)
            earned = earned / self.data_stats["rtg_scale"]
        return torch.where(fresh, torch.full_like(previous, target), previous - earned)


def return_stats(target_return: float | str, rtg_scale: float | None,
                 max_return: float) -> dict[str, float]:
    """The target return and the returns-to-go scale, resolved against the dataset.

    :param target_return: a number, ``"max"`` or ``"half"``.
    :param rtg_scale: returns-to-go are divided by this; ``None`` takes the dataset's best
        return (at least 1), so the best episode starts at 1 (the original DT used 1000 for
        MuJoCo, about a third of its best returns).
    :param max_return: the dataset's best episode return.
    """
    scale = float(rtg_scale) if rtg_scale else max(1.0, abs(max_return))
    return {"target_return": resolve_target_return(target_return, max_return),
            "rtg_scale": scale}
