"""MiniGrid datasets: the BFS planner with random actions, in flat-state MiniGrid envs.

``hdt/minigrid/<layout>-v0`` (``fourrooms``, ``doorkey-8x8``, ``multiroom-n4-s5``) holds
whole episodes of :class:`~hdt_agent.zoo.experts.minigrid.GridExpert` taking a uniformly random
action a fifth of the time, in :mod:`hdt_agent.zoo.gridworld`'s env of the layout (observations:
the symbolic state vector; actions: MiniGrid's ``Discrete(7)``; reward: MiniGrid's, ``1 - 0.9 *
steps / max_steps`` on reaching the goal, else 0). Episode ``k`` resets with ``seed + k``, so
every episode is a new layout, and the random actions draw from ``seed``.

``ref_min_score`` is the mean return of uniformly random actions, ``ref_max_score`` that of the
planner without random actions, each over 100 episodes of the eval env reset with
``REFERENCE_SEED + k`` (layouts no dataset of seed 0 to 9 starts from).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import gymnasium as gym
import minari
import numpy as np
from hdt_agent.zoo.datasets.recipe import (
    AUTHOR,
    DatasetRecipe,
    make_command,
    play_episodes,
    record_command,
    take_steps,
)
from hdt_agent.zoo.experts.minigrid import GridExpert
from hdt_agent.zoo.gridworld import flat_minigrid_id

__all__ = ["MINIGRID_DATASETS", "EPSILON", "REFERENCE_SEED", "reference_scores"]

EPSILON = 0.2  # the share of random actions in the data
REFERENCE_SEED = 1_000_000
REF_EPISODES = 100
LAYOUTS = {"fourrooms": "FourRooms", "doorkey-8x8": "DoorKey-8x8",
           "multiroom-n4-s5": "MultiRoom-N4-S5"}


def _flat_env(stem: str) -> gym.Env:
    return gym.make(flat_minigrid_id(stem))


def _mean_return(env: gym.Env, act: Callable[[Any], int], episodes: int) -> float:
    returns = []
    for k in range(episodes):
        obs, _ = env.reset(seed=REFERENCE_SEED + k)
        total, done = 0.0, False
        while not done:
            obs, reward, terminated, truncated, _ = env.step(act(obs))
            total += float(reward)
            done = terminated or truncated
        returns.append(total)
    return float(np.mean(returns))


def reference_scores(stem: str, episodes: int = REF_EPISODES) -> tuple[float, float]:
    """``(ref_min_score, ref_max_score)`` of a layout: uniformly random actions and the
    noiseless planner (see the module's docstring).

    :param stem: a key of :data:`hdt_agent.zoo.gridworld.FLAT_MINIGRID`.
    :param episodes: episodes each.
    """
    env = _flat_env(stem)
    rng = np.random.default_rng(REFERENCE_SEED)
    n_actions = int(env.action_space.n)
    ref_min = _mean_return(env, lambda _: int(rng.integers(n_actions)), episodes)
    return ref_min, _mean_return(env, GridExpert(env), episodes)


def _recipe(layout: str, steps: int) -> DatasetRecipe:
    stem = LAYOUTS[layout]

    def make(dataset_id: str, n_steps: int, seed: int) -> minari.MinariDataset:
        env = _flat_env(stem)
        expert = GridExpert(env, EPSILON, seed=seed)
        buffers = take_steps(play_episodes(env, expert, seed=seed), n_steps)
        ref_min, ref_max = reference_scores(stem)
        dataset = minari.create_dataset_from_buffers(
            dataset_id, buffers, env=env.spec, eval_env=env.spec,
            algorithm_name=f"BFS planner over (cell, facing), random actions {EPSILON:g}",
            code_permalink="zoo/datasets/minigrid.py", **AUTHOR,
            ref_min_score=ref_min, ref_max_score=ref_max,
            num_episodes_average_score=REF_EPISODES,
            requirements=["hdt-agent", "minigrid"],  # the eval env is hdt_agent.zoo.gridworld's
            description=(
                f"MiniGrid {stem} as a flat symbolic state (hdt_agent.zoo.gridworld): a BFS "
                "planner that fetches keys, opens doors and walks to the goal, taking a "
                f"uniformly random action with probability {EPSILON:g}; a new layout every "
                "episode (reset seed + k); MiniGrid's sparse reward. ref_min_score: uniformly "
                "random actions; ref_max_score: the planner without random actions; each the "
                f"mean return of {REF_EPISODES} episodes (resets seeded {REFERENCE_SEED} + k). "
                f"Made by: {make_command(dataset_id, n_steps, seed)}."),
            data_format="hdf5",
        )
        return record_command(dataset, dataset_id, n_steps, seed)

    return DatasetRecipe(
        description=f"MiniGrid {stem}, flat symbolic state, BFS planner with random actions",
        default_steps=steps, make=make)


MINIGRID_DATASETS: dict[str, DatasetRecipe] = {
    f"hdt/minigrid/{layout}-v0": _recipe(layout, 50_000) for layout in LAYOUTS}
