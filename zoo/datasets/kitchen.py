"""FrankaKitchen demonstrations from a scripted expert, no human data needed.

:class:`hdt_agent.zoo.experts.kitchen.KitchenExpert` does D4RL's kitchen-complete tasks in their
order on Gymnasium-Robotics' ``FrankaKitchen-v1``; this module plays it into Minari episodes.
:func:`kitchen_episodes` yields its episodes as Minari episode buffers, like
:func:`hdt_agent.zoo.datasets.pointmaze.expert_episodes`; ``python -m
hdt_agent.zoo.datasets.kitchen`` measures the expert (see ``zoo/results/kitchen``).
"""

from __future__ import annotations

import argparse
import itertools
import time
from collections.abc import Iterator, Sequence

import gymnasium as gym
import gymnasium_robotics
import minari
import numpy as np
from gymnasium_robotics.envs.franka_kitchen.kitchen_env import BONUS_THRESH
from hdt_agent.zoo.datasets.recipe import (
    AUTHOR,
    DatasetRecipe,
    make_command,
    play_episodes,
    record_command,
    take_steps,
)
from hdt_agent.zoo.experts.kitchen import KITCHEN_TASKS, KitchenExpert
from minari.data_collector import EpisodeBuffer

__all__ = ["KITCHEN_DATASETS", "KITCHEN_KWARGS", "completion_steps", "eval_env",
           "kitchen_episodes", "make_env", "reference_scores"]

gym.register_envs(gymnasium_robotics)  # importing hdt_agent.zoo first patched it for MuJoCo

# FrankaKitchen-v1 as Minari's D4RL/kitchen/complete-v2 was recorded.
KITCHEN_KWARGS = dict(tasks_to_complete=list(KITCHEN_TASKS), remove_task_when_completed=False,
                      terminate_on_tasks_completed=False, max_episode_steps=280)


def make_env(**kwargs) -> gym.Env:
    """``FrankaKitchen-v1`` configured like kitchen-complete (``kwargs`` override that)."""
    return gym.make("FrankaKitchen-v1", **{**KITCHEN_KWARGS, **kwargs})


def kitchen_episodes(env: gym.Env, noise: float = 0.0, seed: int = 0,
                     **expert_kwargs) -> Iterator[EpisodeBuffer]:
    """Expert episodes one after another, as Minari episode buffers (ids 0, 1, ...).

    :param env: a ``FrankaKitchen-v1`` env (its own termination / time limit end episodes).
    :param noise: action noise of the expert.
    :param seed: episode ``k`` resets with ``seed + k``; the noise generator is seeded once.
    :param expert_kwargs: passed to :class:`KitchenExpert`.
    """
    expert = KitchenExpert(env, noise=noise, seed=seed, **expert_kwargs)
    return play_episodes(env, expert, seed, on_reset=expert.reset)


def completion_steps(episode: EpisodeBuffer, tasks: Sequence[str] = KITCHEN_TASKS
                     ) -> dict[str, int | None]:
    """The first step after which the env's success test held for each task, ``None`` if it
    never did (what ``info["episode_task_completions"]`` lists, read off the observations)."""
    observations = episode.observations
    steps = {}
    for task in tasks:
        achieved = observations["achieved_goal"][task][1:]  # after each step, not the reset
        desired = observations["desired_goal"][task][1:]
        hits = np.flatnonzero(np.linalg.norm(achieved - desired, axis=1) < BONUS_THRESH)
        steps[task] = int(hits[0]) + 1 if len(hits) else None
    return steps


# ---------------------------------------------------------------------- the dataset

DEMO_NOISE = 0.1  # demonstrations vary, and all four tasks still finish (zoo/results/kitchen)
REFERENCE_EPISODES = 100
REFERENCE_SEED = 10_000  # reference episodes never reuse a demonstration's reset seed


def eval_env() -> gym.Env:
    """The task a Kitchen agent is scored on: each of the four tasks pays 1 once, when first
    done (``remove_task_when_completed``), the episode ends when all four are (or at 280
    steps), so a return counts the tasks completed, 0 to 4 (the paper's Kitchen scale)."""
    return make_env(remove_task_when_completed=True, terminate_on_tasks_completed=True)


def reference_scores(n_episodes: int = REFERENCE_EPISODES) -> tuple[float, float]:
    """``(ref_min_score, ref_max_score)``: the mean return on :func:`eval_env` of uniform random
    actions and of the noiseless expert, over ``n_episodes`` episodes (resets seeded
    ``REFERENCE_SEED + k``)."""
    env = eval_env()
    rng = np.random.default_rng(REFERENCE_SEED)
    expert = KitchenExpert(env)
    policies = {"random": (lambda _: rng.uniform(-1.0, 1.0, 9), None),
                "expert": (expert, expert.reset)}
    returns = {name: [sum(episode.rewards) for episode in itertools.islice(
        play_episodes(env, act, REFERENCE_SEED, on_reset), n_episodes)]
        for name, (act, on_reset) in policies.items()}
    env.close()
    return float(np.mean(returns["random"])), float(np.mean(returns["expert"]))


def _make_complete(dataset_id: str, steps: int, seed: int) -> minari.MinariDataset:
    env = make_env(terminate_on_tasks_completed=True)
    buffers = take_steps(kitchen_episodes(env, noise=DEMO_NOISE, seed=seed), steps)
    ref_min, ref_max = reference_scores(REFERENCE_EPISODES)
    dataset = minari.create_dataset_from_buffers(
        dataset_id, buffers, env=env.spec, eval_env=eval_env().spec,
        algorithm_name=f"scripted end-effector expert, action noise {DEMO_NOISE}",
        code_permalink="zoo/datasets/kitchen.py", **AUTHOR,
        ref_min_score=ref_min, ref_max_score=ref_max, num_episodes_average_score=100,
        requirements=["hdt-agent"],  # FrankaKitchen-v1 runs on new MuJoCo with the zoo's patch
        description=(
            "FrankaKitchen-v1 kitchen-complete made locally: a scripted end-effector expert "
            "(zoo/experts/kitchen.py) opens the microwave, moves the kettle, flips the light "
            "switch and slides the cabinet, in that order, with Gaussian action noise "
            f"{DEMO_NOISE}; episodes end when all four hold. Recorded as D4RL/kitchen/"
            "complete-v2 was (tasks kept when done, so a step's reward counts the tasks holding "
            "then); the eval env pays each task once, so its return counts tasks completed. "
            "ref_min_score: uniform random actions; ref_max_score: the noiseless expert; each "
            f"the mean return of {REFERENCE_EPISODES} eval episodes (resets seeded "
            f"{REFERENCE_SEED} + k). Made by: {make_command(dataset_id, steps, seed)}."),
        data_format="hdf5",
    )
    return record_command(dataset, dataset_id, steps, seed)


KITCHEN_DATASETS = {
    "hdt/kitchen/complete-v0": DatasetRecipe(
        description=("FrankaKitchen complete: microwave, kettle, light switch, slide cabinet "
                     "by a noisy scripted expert (D4RL kitchen-complete's layout)"),
        default_steps=50_000, make=_make_complete),
}


def main(argv: list[str] | None = None) -> None:
    """Play seeded expert episodes and print how often each sub-task gets done."""
    parser = argparse.ArgumentParser(prog="python -m hdt_agent.zoo.datasets.kitchen",
                                     description=main.__doc__)
    parser.add_argument("--episodes", type=int, default=20)
    parser.add_argument("--noise", type=float, default=0.0, help="action noise std")
    parser.add_argument("--seed", type=int, default=0, help="episode k resets with seed + k")
    parser.add_argument("--terminate", action="store_true",
                        help="end episodes once all tasks are done (kitchen-complete did not)")
    args = parser.parse_args(argv)
    env = make_env(terminate_on_tasks_completed=args.terminate)
    start = time.perf_counter()
    results = [(len(episode.rewards), completion_steps(episode)) for episode in itertools.islice(
        kitchen_episodes(env, noise=args.noise, seed=args.seed), args.episodes)]
    wall = time.perf_counter() - start
    env.close()
    print(f"{args.episodes} episodes, noise {args.noise}, seed {args.seed}")
    for task in KITCHEN_TASKS:
        steps = [done[task] for _, done in results if done[task] is not None]
        mean = f", first done at step {np.mean(steps):.0f} on average" if steps else ""
        print(f"  {task:14s} success {len(steps) / len(results):.2f}{mean}")
    counts = [sum(step is not None for step in done.values()) for _, done in results]
    finished = [max(done.values()) for _, done in results if None not in done.values()]
    print(f"  sub-tasks completed per episode: {np.mean(counts):.2f} of {len(KITCHEN_TASKS)}"
          f" (all {len(KITCHEN_TASKS)} in {len(finished) / len(results):.2f} of episodes)")
    print(f"  episode length: {np.mean([length for length, _ in results]):.1f} steps"
          + (f"; all tasks done by step {np.mean(finished):.0f} on average" if finished else ""))
    print(f"  wall time: {wall:.1f} s ({wall / len(results):.2f} s per episode)")


if __name__ == "__main__":
    main()
