"""How a zoo dataset is made: its recipe, and the command that remakes it exactly."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import minari

__all__ = ["AUTHOR", "DatasetRecipe", "make_command", "record_command"]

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
