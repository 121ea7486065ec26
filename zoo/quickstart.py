"""``zoo quickstart``: HDT on goal-observed PointMaze UMaze in a minute, against a random policy.

It makes the dataset if it is not on disk, trains HDT with its defaults (no options at all),
saves it, and evaluates both on the same seeded episodes with SB3's ``evaluate_policy``.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

import minari
import numpy as np
from hdt_agent.zoo.arguments import add_command, positive_int
from hdt_agent.zoo.datasets import dataset_exists, make_dataset
from stable_baselines3.common.evaluation import evaluate_policy

from hdt_agent import HDTAgent

__all__ = ["QUICKSTART_DATASET", "add_commands"]

QUICKSTART_DATASET = "hdt/pointmaze/umaze-goal-v0"


class _RandomPolicy:
    """Uniform random actions in ``evaluate_policy``'s ``predict`` interface."""

    def __init__(self, action_space: Any) -> None:
        self.action_space = action_space

    def predict(self, obs: dict[str, np.ndarray], state: Any = None,
                episode_start: Any = None, deterministic: bool = True
                ) -> tuple[np.ndarray, None]:
        n = len(next(iter(obs.values())))
        return np.stack([self.action_space.sample() for _ in range(n)]), None


def _quickstart(args: argparse.Namespace) -> None:
    if not dataset_exists(QUICKSTART_DATASET):
        print(f"making {QUICKSTART_DATASET} ({args.dataset_steps:,} steps) ...")
        make_dataset(QUICKSTART_DATASET, steps=args.dataset_steps, seed=args.seed)
    agent = HDTAgent.from_minari(QUICKSTART_DATASET, seed=args.seed)  # no options: defaults
    print(f"training HDT (its defaults) for {args.steps:,} gradient steps on "
          f"{QUICKSTART_DATASET}")
    agent.learn(args.steps, progress_bar=True)
    path = agent.save(Path(args.out) / "hdt_umaze_goal.zip")

    env = agent.get_env()
    results = {}
    env.seed(args.seed)
    results["HDT"] = evaluate_policy(agent, env, n_eval_episodes=args.episodes)
    env.seed(args.seed)
    env.action_space.seed(args.seed)
    results["random"] = evaluate_policy(_RandomPolicy(env.action_space), env,
                                        n_eval_episodes=args.episodes)
    dataset = minari.load_dataset(QUICKSTART_DATASET)
    print(f"\n{args.episodes} evaluation episodes each (sparse reward: return = success rate)")
    for name, (mean, std) in results.items():
        score = float(minari.get_normalized_score(dataset, np.array(mean)))
        print(f"  {name:7s} return {mean:.2f} ± {std:.2f}   normalized score {score:.2f}")
    print(f"saved HDT to {path}")


def add_commands(commands: Any) -> None:
    """Add ``quickstart`` to the zoo's command line."""
    quick = add_command(commands, "quickstart", _quickstart,
                        "make a PointMaze dataset, train HDT, evaluate it against random")
    quick.add_argument("--steps", type=positive_int, default=2000, help="gradient steps")
    quick.add_argument("--dataset-steps", type=positive_int, default=20_000)
    quick.add_argument("--episodes", type=positive_int, default=20, help="evaluation episodes")
    quick.add_argument("--seed", type=int, default=0)
    quick.add_argument("--out", default="logs/quickstart")
