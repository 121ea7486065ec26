"""Returns-to-go at test time, inside SB3's own evaluation loop.

A return-conditioned policy (the decision transformer, HDT with desired returns) starts each
episode from a target return and subtracts every reward it earns. SB3's ``evaluate_policy`` and
``EvalCallback`` never pass rewards to ``predict``, so the agent wraps every env it is given in
:class:`RewardMemory`, a ``VecEnvWrapper`` that remembers the rewards of its last step and the
observation object it returned. ``predict`` recognises that very object (an identity check, so
two envs never mix) and reads the rewards that led to it. In a plain loop, pass
``predict(obs, reward=r)`` instead. Anywhere else the return-to-go cannot be updated; the agent
then keeps it at its last value and warns once (:class:`hdt_agent.sequence.SequenceAgent`).
"""

from __future__ import annotations

from typing import Any, TypedDict

import numpy as np
from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper

__all__ = ["ReturnStats", "RewardMemory", "resolve_target_return", "return_stats"]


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


class ReturnStats(TypedDict):
    """The :class:`~hdt_agent.config.DataStats` fields of a return-conditioned agent."""

    target_return: float
    rtg_scale: float


def return_stats(target_return: float | str, rtg_scale: float | None,
                 max_return: float) -> ReturnStats:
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
