"""Local Minari datasets made by the zoo: nothing is downloaded.

Each entry of :data:`DATASETS` names a dataset id, how to make it and its default size.
:func:`make_dataset` writes it under the user's Minari root (``MINARI_DATASETS_PATH``, else
``~/.minari/datasets``) through a scratch folder that is renamed into place only when complete,
so an interrupted run never leaves a dataset that looks finished.
"""

from __future__ import annotations

import shlex
import shutil
import sys
import tempfile
from collections.abc import Callable
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import minari
from minari.storage.datasets_root_dir import get_dataset_path

from zoo.datasets import pointmaze

__all__ = ["DATASETS", "DatasetRecipe", "make_dataset", "dataset_exists"]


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


def _pointmaze_goal_recipe(maze: str, steps: int) -> DatasetRecipe:
    def make(dataset_id: str, n_steps: int, seed: int) -> minari.MinariDataset:
        env = pointmaze.make_env(maze, continuing_task=False)
        buffers = pointmaze.collect_expert_steps(env, n_steps, noise=0.5, seed=seed)
        return minari.create_dataset_from_buffers(
            dataset_id, buffers, env=env.spec, eval_env=env.spec,
            algorithm_name="BFS planner + PD controller, action noise 0.5",
            author="hdt-agent zoo", author_email="zoo@hdt-agent.invalid",
            code_permalink="zoo/datasets/pointmaze.py",
            description=(f"Goal-observed PointMaze {maze}: a noisy scripted expert drives to the "
                         "observed goal; sparse reward; episodes end at the goal. Made by: "
                         + " ".join(shlex.quote(a) for a in ["python", "-m", "zoo", *sys.argv[1:]])
                         + f" (seed {seed})."),
            expert_policy=pointmaze.MazeExpert(env), num_episodes_average_score=100,
            data_format="hdf5",
        )

    return DatasetRecipe(
        description=f"PointMaze {maze}, goal in the observation, noisy scripted expert",
        default_steps=steps, make=make)


DATASETS: dict[str, DatasetRecipe] = {
    "hdt/pointmaze/umaze-goal-v0": _pointmaze_goal_recipe("umaze", 100_000),
    "hdt/pointmaze/medium-goal-v0": _pointmaze_goal_recipe("medium", 250_000),
    "hdt/pointmaze/large-goal-v0": _pointmaze_goal_recipe("large", 500_000),
}


def dataset_exists(dataset_id: str) -> bool:
    """Whether ``dataset_id`` is complete on disk under the current Minari root."""
    return (get_dataset_path(dataset_id) / "data" / "metadata.json").exists()


@contextmanager
def _minari_root(path: Path):
    import os

    previous = os.environ.get("MINARI_DATASETS_PATH")
    os.environ["MINARI_DATASETS_PATH"] = str(path)
    try:
        yield
    finally:
        if previous is None:
            del os.environ["MINARI_DATASETS_PATH"]
        else:
            os.environ["MINARI_DATASETS_PATH"] = previous


def make_dataset(dataset_id: str, steps: int | None = None, seed: int = 0,
                 force: bool = False) -> Path:
    """Make a zoo dataset under the Minari root and return its folder.

    :param dataset_id: a key of :data:`DATASETS`.
    :param steps: transitions to collect (default: the recipe's).
    :param seed: seeds the env resets and the behaviour policy's noise.
    :param force: replace an existing dataset (otherwise it is left untouched).
    :raises FileExistsError: if the dataset exists and ``force`` is False.
    """
    if dataset_id not in DATASETS:
        raise KeyError(f"unknown zoo dataset {dataset_id!r}; known: {sorted(DATASETS)}")
    target = get_dataset_path(dataset_id)
    if dataset_exists(dataset_id) and not force:
        raise FileExistsError(f"{dataset_id} already exists at {target}; use --force to remake")
    recipe = DATASETS[dataset_id]
    root = get_dataset_path()
    with tempfile.TemporaryDirectory(dir=root, prefix=".partial-") as scratch:
        with _minari_root(Path(scratch)):
            recipe.make(dataset_id, steps or recipe.default_steps, seed)
        if target.exists():
            shutil.rmtree(target)
        target.parent.mkdir(parents=True, exist_ok=True)
        (Path(scratch) / dataset_id).replace(target)
    return target
