"""The zoo's command line: ``python -m zoo datasets list|make|info`` and ``quickstart``."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

__all__ = ["main"]

QUICKSTART_DATASET = "hdt/pointmaze/umaze-goal-v0"


def _datasets_list(args: argparse.Namespace) -> None:
    from rich.console import Console
    from rich.table import Table

    from zoo.datasets import ALIASES, DATASETS, dataset_exists

    aliases = {dataset_id: alias for alias, dataset_id in ALIASES.items()}
    table = Table()
    table.add_column("dataset id", no_wrap=True)
    table.add_column("alias", no_wrap=True)
    for header in ("default steps", "on disk", "what it is"):
        table.add_column(header)
    for name, recipe in DATASETS.items():
        table.add_row(name, aliases.get(name, ""), f"{recipe.default_steps:,}",
                      "yes" if dataset_exists(name) else "-", recipe.description)
    Console().print(table)


def _datasets_make(args: argparse.Namespace) -> None:
    import time

    from zoo.datasets import make_dataset, resolve_dataset_id

    dataset_id = resolve_dataset_id(args.name)
    start = time.perf_counter()
    try:
        path = make_dataset(dataset_id, steps=args.steps, seed=args.seed, force=args.force)
    except FileExistsError as error:
        print(error)
        return
    except KeyError as error:
        raise SystemExit(error.args[0]) from None
    print(f"made {dataset_id} at {path} in {time.perf_counter() - start:.0f} s")


def _datasets_info(args: argparse.Namespace) -> None:
    from hdt_agent.data import load_minari_dataset
    from zoo.datasets import resolve_dataset_id

    dataset_id = resolve_dataset_id(args.name)
    dataset = load_minari_dataset(dataset_id)
    returns = [float(ep.rewards.sum()) for ep in dataset.iterate_episodes()]
    meta = dataset.storage.metadata
    print(f"{dataset_id}: {dataset.total_episodes} episodes, {dataset.total_steps} steps, "
          f"mean return {sum(returns) / len(returns):.3f}, max {max(returns):.3f}")
    for key in ("ref_min_score", "ref_max_score", "algorithm_name", "zoo_command",
                "description"):
        if key in meta:
            print(f"  {key}: {meta[key]}")


def _quickstart(args: argparse.Namespace) -> None:
    import minari
    import numpy as np
    from stable_baselines3.common.evaluation import evaluate_policy

    from hdt_agent import HDTAgent
    from zoo.config import load_hyperparameters
    from zoo.datasets import dataset_exists, make_dataset

    if not dataset_exists(QUICKSTART_DATASET):
        print(f"making {QUICKSTART_DATASET} ({args.dataset_steps:,} steps) ...")
        make_dataset(QUICKSTART_DATASET, steps=args.dataset_steps, seed=args.seed)
    hyperparameters = load_hyperparameters("hdt", QUICKSTART_DATASET)
    agent = HDTAgent.from_minari(QUICKSTART_DATASET, seed=args.seed, **hyperparameters)
    print(f"training HDT for {args.steps:,} gradient steps on {QUICKSTART_DATASET}")
    agent.learn(args.steps, progress_bar=True)
    path = agent.save(Path(args.out) / "hdt_umaze_goal.zip")

    env = agent.get_env()
    results = {}
    env.seed(args.seed)
    results["HDT"] = evaluate_policy(agent, env, n_eval_episodes=args.episodes)

    def random_policy(obs, state=None, episode_start=None, deterministic=True):
        n = len(next(iter(obs.values())))
        return np.stack([env.action_space.sample() for _ in range(n)]), None

    env.seed(args.seed)
    env.action_space.seed(args.seed)
    results["random"] = evaluate_policy(_Policy(random_policy), env, n_eval_episodes=args.episodes)
    dataset = minari.load_dataset(QUICKSTART_DATASET)
    print(f"\n{args.episodes} evaluation episodes each (sparse reward: return = success rate)")
    for name, (mean, std) in results.items():
        score = float(minari.get_normalized_score(dataset, np.array(mean)))
        print(f"  {name:7s} return {mean:.2f} ± {std:.2f}   normalized score {score:.2f}")
    print(f"saved HDT to {path}")


class _Policy:
    """Adapts a function to the ``predict`` interface ``evaluate_policy`` calls."""

    def __init__(self, function) -> None:
        self.predict = function


def main(argv: list[str] | None = None) -> None:
    """Entry point of ``python -m zoo`` and the ``hdt-zoo`` console script."""
    parser = argparse.ArgumentParser(prog="python -m zoo", description=__doc__)
    commands = parser.add_subparsers(dest="command", required=True)

    datasets = commands.add_parser("datasets", help="make and inspect local Minari datasets")
    actions = datasets.add_subparsers(dest="action", required=True)
    actions.add_parser("list", help="the zoo's datasets and which are on disk").set_defaults(
        func=_datasets_list)
    make = actions.add_parser("make", help="make a dataset locally (offline)")
    make.add_argument("name", help="a dataset id or alias (see `datasets list`)")
    make.add_argument("--steps", type=int, default=None, help="transitions (default: recipe's)")
    make.add_argument("--seed", type=int, default=0)
    make.add_argument("--force", action="store_true", help="replace an existing dataset")
    make.set_defaults(func=_datasets_make)
    info = actions.add_parser("info", help="episodes, steps, returns and reference scores")
    info.add_argument("name", help="a dataset id or alias")
    info.set_defaults(func=_datasets_info)

    quick = commands.add_parser(
        "quickstart", help="make a PointMaze dataset, train HDT, evaluate it against random")
    quick.add_argument("--steps", type=int, default=2000, help="gradient steps")
    quick.add_argument("--dataset-steps", type=int, default=20_000)
    quick.add_argument("--episodes", type=int, default=20, help="evaluation episodes")
    quick.add_argument("--seed", type=int, default=0)
    quick.add_argument("--out", default="logs/quickstart")
    quick.set_defaults(func=_quickstart)

    args = parser.parse_args(argv)
    args.func(args)


if __name__ == "__main__":
    main(sys.argv[1:])
