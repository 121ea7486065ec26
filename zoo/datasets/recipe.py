"""How a zoo dataset is made: its recipe, and the command that remakes it exactly."""

from __future__ import annotations

import itertools
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import minari
import numpy as np
from hdt_agent.zoo.progress import progress
from minari.data_collector import EpisodeBuffer

__all__ = ["AUTHOR", "DatasetRecipe", "make_command", "play_episodes", "record_command",
           "take_steps"]

AUTHOR = {"author": "hdt-agent zoo", "author_email": "zoo@hdt-agent.invalid"}


@dataclass(frozen=True)
class DatasetRecipe:
    """How to make one zoo dataset.

    :param description: one line for ``datasets list``.
    :param default_steps: transitions collected by default.
    :param make: ``(dataset_id, steps, seed) -> MinariDataset``, writing to the current root.
    """

    description: str
    default_steps: int
    make: Callable[[str, int, int], minari.MinariDataset]


def make_command(dataset_id: str, steps: int, seed: int) -> str:
    """The command that makes ``dataset_id`` exactly so, recorded in its metadata.

    :param dataset_id: the full dataset id.
    :param steps: transitions.
    :param seed: the seed.
    """
    return f"python -m hdt_agent.zoo datasets make {dataset_id} --steps {steps} --seed {seed}"


def record_command(dataset: minari.MinariDataset, dataset_id: str, steps: int,
                    seed: int) -> minari.MinariDataset:
    dataset.storage.update_metadata(
        {"zoo_command": make_command(dataset_id, steps, seed), "zoo_seed": seed})
    return dataset


def play_episodes(env: gym.Env, act: Callable[[Any], np.ndarray], seed: int = 0,
                  on_reset: Callable[[], None] | None = None) -> Iterator[EpisodeBuffer]:
    """Episodes of ``act`` one after another, as Minari episode buffers (ids 0, 1, ...).

    :param env: the env to act in (its own termination / time limit end episodes).
    :param act: observation -> action (a scripted expert, say).
    :param seed: episode ``k`` resets with ``seed + k``.
    :param on_reset: called after each reset (a stateful expert starts its plan over).
    """
    for index in itertools.count():
        obs, _ = env.reset(seed=seed + index)
        if on_reset is not None:
            on_reset()
        observations, actions, rewards, terminations, truncations = [obs], [], [], [], []
        done = False
        while not done:
            action = act(obs)
            obs, reward, terminated, truncated, _ = env.step(action)
            observations.append(obs)
            actions.append(action)
            rewards.append(float(reward))
            terminations.append(bool(terminated))
            truncations.append(bool(truncated))
            done = terminated or truncated
        yield EpisodeBuffer(id=index, seed=seed + index, observations=_stack(observations),
                            actions=np.stack(actions), rewards=rewards,
                            terminations=terminations, truncations=truncations, infos={})


def _stack(observations: list) -> dict | np.ndarray:
    """Observations stacked along a new first axis, Dicts (nested too) leaf by leaf."""
    if isinstance(observations[0], dict):
        return {key: _stack([o[key] for o in observations]) for key in observations[0]}
    return np.stack(observations)


def take_steps(episodes: Iterator[EpisodeBuffer], n_steps: int) -> list[EpisodeBuffer]:
    """Whole episodes from ``episodes`` until at least ``n_steps`` transitions, with a progress
    bar."""
    buffers: list[EpisodeBuffer] = []
    total = 0
    with progress(total=n_steps, desc="collecting", unit="step") as bar:
        for episode in episodes:
            buffers.append(episode)
            total += len(episode.rewards)
            bar.update(len(episode.rewards))
            if total >= n_steps:
                break
    return buffers
