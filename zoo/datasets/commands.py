"""``zoo datasets list|make|info``, and making a zoo dataset on the way to another command."""

from __future__ import annotations

import argparse
import time
from typing import Any

import numpy as np
from hdt_agent.zoo.arguments import add_command, positive_int
from hdt_agent.zoo.datasets import (
    ALIASES,
    DATASETS,
    dataset_exists,
    load_dataset,
    make_dataset,
    resolve_dataset_id,
)

__all__ = ["add_commands", "ensure_dataset"]


def ensure_dataset(name: str, steps: int | None, seed: int) -> str:
    """The dataset id of ``name`` (an id or alias), made first when it is a zoo dataset not
    yet on disk (``steps`` transitions, ``None``: the recipe's)."""
    dataset_id = resolve_dataset_id(name)
    if dataset_id in DATASETS and not dataset_exists(dataset_id):
        print(f"making {dataset_id} ...")
        make_dataset(dataset_id, steps=steps, seed=seed)
    return dataset_id


def _list(args: argparse.Namespace) -> None:
    from rich.console import Console
    from rich.table import Table

    aliases = {dataset_id: alias for alias, dataset_id in ALIASES.items()}
    # The id and its alias share a cell and the description takes what is left: on an
    # 80-column terminal a column each squeezed the description to four letters a line.
    table = Table()
    table.add_column("dataset id (alias)", no_wrap=True)
    table.add_column("steps", justify="right", no_wrap=True)
    table.add_column("on disk", no_wrap=True)
    table.add_column("what it is", ratio=1)
    for name, recipe in DATASETS.items():
        alias = aliases.get(name)
        table.add_row(f"{name}\n({alias})" if alias else name, f"{recipe.default_steps:,}",
                      "yes" if dataset_exists(name) else "-", recipe.description)
    Console().print(table)


def _make(args: argparse.Namespace) -> None:
    dataset_id = resolve_dataset_id(args.name)
    start = time.perf_counter()
    try:
        path = make_dataset(dataset_id, steps=args.steps, seed=args.seed, force=args.force)
    except FileExistsError as error:
        print(error)
        return
    print(f"made {dataset_id} at {path} in {time.perf_counter() - start:.0f} s")


def _info(args: argparse.Namespace) -> None:
    from hdt_agent.data import TrajectoryDataset
    from hdt_agent.diagnostics import reward_ahead

    dataset_id = resolve_dataset_id(args.name)
    dataset = load_dataset(dataset_id)
    data = TrajectoryDataset.from_minari(dataset)  # cached after once
    returns = data.episode_returns()
    meta = dataset.storage.metadata
    print(f"{dataset_id}: {dataset.total_episodes} episodes, {dataset.total_steps} steps, "
          f"mean return {returns.mean():.3f}, max {returns.max():.3f}")
    # The return distribution: mixed data (medium-expert) shows as a spread or two modes.
    quantiles = np.quantile(returns, [0.0, 0.1, 0.25, 0.5, 0.75, 0.9, 1.0])
    print("  episode returns: std {:.3f}; min / 10% / 25% / median / 75% / 90% / max "
          "{}".format(returns.std(), " / ".join(f"{q:.3f}" for q in quantiles)))
    ahead = reward_ahead(data)
    print(f"  steps rewarded {ahead['rewarded']:.1%}; with reward ahead in their episode "
          f"{ahead['in_episode']:.1%}; within 100 / 300 / 1000 steps of the stored stream "
          f"{ahead['within_100']:.1%} / {ahead['within_300']:.1%} / {ahead['within_1000']:.1%}")
    for key in ("ref_min_score", "ref_max_score", "algorithm_name", "zoo_command",
                "description"):
        if key in meta:
            print(f"  {key}: {meta[key]}")


def add_commands(commands: Any) -> None:
    """Add ``datasets list|make|info`` to the zoo's command line."""
    datasets = commands.add_parser("datasets", help="make and inspect local Minari datasets")
    actions = datasets.add_subparsers(dest="action", required=True)
    add_command(actions, "list", _list, "the zoo's datasets and which are on disk")
    make = add_command(actions, "make", _make, "make a dataset locally (offline)",
                       errors=(KeyError,))
    make.add_argument("name", help="a dataset id or alias (see `datasets list`)")
    make.add_argument("--steps", type=positive_int, default=None,
                      help="transitions (default: recipe's)")
    make.add_argument("--seed", type=int, default=0)
    make.add_argument("--force", action="store_true", help="replace an existing dataset")
    info = add_command(actions, "info", _info, "episodes, steps, returns and reference scores",
                       errors=(FileNotFoundError,))
    info.add_argument("name", help="a dataset id or alias")
