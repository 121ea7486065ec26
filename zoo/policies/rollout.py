"""Fast batched roll-outs: several envs stepped side by side, one policy call per step.

Episode ``k`` always resets with ``seed + k``, whichever env slot runs it, so results do not
depend on how many envs run in parallel (the stochastic policy's own noise stream aside).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import gymnasium as gym
import numpy as np

__all__ = ["Episode", "evaluate", "random_policy", "run_episodes"]

Policy = Callable[[np.ndarray], np.ndarray]


@dataclass
class Episode:
    """One episode in Minari's layout: T+1 observations, T actions / rewards / flags.

    :param index: start order of the episode (0, 1, ...).
    :param seed: the seed its env was reset with (``None``: reset unseeded, as SB3 resets a
        VecEnv's envs after their first episode).
    """

    index: int
    seed: int | None
    observations: list[np.ndarray] = field(default_factory=list)
    actions: list[np.ndarray] = field(default_factory=list)
    rewards: list[float] = field(default_factory=list)
    terminations: list[bool] = field(default_factory=list)
    truncations: list[bool] = field(default_factory=list)

    @property
    def length(self) -> int:
        """Transitions in the episode."""
        return len(self.actions)

    @property
    def total_return(self) -> float:
        """Undiscounted sum of rewards."""
        return float(sum(self.rewards))


def random_policy(action_space: gym.spaces.Box | gym.spaces.Discrete,
                  seed: int | None = None) -> Policy:
    """Uniform random actions for a batch of observations (the ``ref_min_score`` policy)."""
    rng = np.random.default_rng(seed)

    def act(obs: np.ndarray) -> np.ndarray:
        if isinstance(action_space, gym.spaces.Discrete):
            return action_space.start + rng.integers(action_space.n, size=len(obs))
        return rng.uniform(action_space.low, action_space.high,
                           size=(len(obs), *action_space.shape)).astype(action_space.dtype)

    return act


def run_episodes(policy: Policy, env_id: str, seed: int = 0, *, n_episodes: int | None = None,
                 max_steps: int | None = None, n_envs: int = 16,
                 on_step: Callable[[int], None] | None = None,
                 env_kwargs: dict | None = None) -> list[Episode]:
    """Roll ``policy`` out in ``n_envs`` copies of ``env_id`` and return episodes by index.

    Give ``n_episodes`` (exactly that many whole episodes) or ``max_steps`` (exactly that many
    transitions: episodes still running when the budget is spent end there, marked truncated,
    as in D4RL's fixed-size datasets), or both.

    :param policy: maps a batch of observations ``(n, obs_dim)`` to actions ``(n, act_dim)``.
    :param env_id: Gymnasium id (its own time limit ends episodes).
    :param seed: episode ``k`` resets with ``seed + k``.
    :param n_episodes: number of episodes to run.
    :param max_steps: number of transitions to collect.
    :param n_envs: envs stepped side by side (one batched policy call per step).
    :param on_step: called with the number of transitions each batched step added.
    :param env_kwargs: keyword arguments for ``gym.make``.
    """
    if n_episodes is None and max_steps is None:
        raise ValueError("give n_episodes, max_steps or both")
    if n_episodes is not None:
        n_envs = min(n_envs, n_episodes)
    envs = [gym.make(env_id, **(env_kwargs or {})) for _ in range(n_envs)]
    finished: list[Episode] = []
    running: dict[int, Episode] = {}
    observations: dict[int, np.ndarray] = {}
    next_index, total = 0, 0

    def start(slot: int) -> None:
        nonlocal next_index
        if n_episodes is not None and next_index >= n_episodes:
            return
        episode = Episode(index=next_index, seed=seed + next_index)
        obs, _ = envs[slot].reset(seed=episode.seed)
        episode.observations.append(obs)
        running[slot], observations[slot] = episode, obs
        next_index += 1

    for slot in range(n_envs):
        start(slot)
    while running:
        slots = sorted(running)
        if max_steps is not None:
            slots = slots[:max_steps - total]
        actions = policy(np.stack([observations[s] for s in slots]))
        for slot, action in zip(slots, actions, strict=True):
            episode = running[slot]
            obs, reward, terminated, truncated, _ = envs[slot].step(action)
            episode.observations.append(obs)
            episode.actions.append(action)
            episode.rewards.append(float(reward))
            episode.terminations.append(bool(terminated))
            episode.truncations.append(bool(truncated))
            observations[slot] = obs
            if terminated or truncated:
                finished.append(running.pop(slot))
                start(slot)
        total += len(slots)
        if on_step is not None:
            on_step(len(slots))
        if max_steps is not None and total >= max_steps:
            for episode in running.values():
                if episode.length:
                    episode.truncations[-1] = True
                    finished.append(episode)
            break
    for env in envs:
        env.close()
    return sorted(finished, key=lambda e: e.index)


def evaluate(policy: Policy, env_id: str, n_episodes: int, seed: int = 0,
             n_envs: int = 16) -> np.ndarray:
    """Returns of ``n_episodes`` whole episodes of ``policy`` (see :func:`run_episodes`)."""
    episodes = run_episodes(policy, env_id, seed, n_episodes=n_episodes, n_envs=n_envs)
    return np.array([e.total_return for e in episodes])
