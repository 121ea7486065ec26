"""Local Minari datasets made by the zoo: nothing is downloaded.

Each entry of :data:`DATASETS` names a dataset id, how to make it and its default size;
:data:`ALIASES` gives short names (``pointmaze-medium``, ``hopper-medium``).
:func:`make_dataset` writes a dataset under the user's Minari root (``MINARI_DATASETS_PATH``,
else ``~/.minari/datasets``) through a scratch folder that is renamed into place only when
complete, so an interrupted run never leaves a dataset that looks finished.
"""

from __future__ import annotations

import shutil
import tempfile
from contextlib import contextmanager
from pathlib import Path

import gymnasium as gym
import minari
from hdt_agent.zoo.datasets import pointmaze
from hdt_agent.zoo.datasets.adroit import ADROIT_DATASETS
from hdt_agent.zoo.datasets.kitchen import KITCHEN_DATASETS
from hdt_agent.zoo.datasets.locomotion import LOCOMOTION_DATASETS
from hdt_agent.zoo.datasets.minigrid import MINIGRID_DATASETS
from hdt_agent.zoo.datasets.recipe import AUTHOR, DatasetRecipe, make_command, record_command
from hdt_agent.zoo.envs import MAZE2D, d4rl_env_id
from hdt_agent.zoo.experts.pointmaze import MazeExpert
from minari.storage.datasets_root_dir import get_dataset_path

from hdt_agent.data import load_minari_dataset

__all__ = ["ALIASES", "DATASETS", "DatasetRecipe", "dataset_exists", "load_dataset",
           "make_command", "make_dataset", "resolve_dataset_id"]

def _pointmaze_goal_recipe(maze: str, steps: int) -> DatasetRecipe:
    def make(dataset_id: str, n_steps: int, seed: int) -> minari.MinariDataset:
        env = pointmaze.make_env(maze, continuing_task=False)
        buffers = pointmaze.collect_expert_steps(env, n_steps, noise=0.5, seed=seed)
        dataset = minari.create_dataset_from_buffers(
            dataset_id, buffers, env=env.spec, eval_env=env.spec,
            algorithm_name="BFS planner + PD controller, action noise 0.5",
            code_permalink="zoo/datasets/pointmaze.py", **AUTHOR,
            description=(f"Goal-observed PointMaze {maze}: a noisy scripted expert drives to the "
                         "observed goal; sparse reward; episodes end at the goal. Made by: "
                         f"{make_command(dataset_id, n_steps, seed)}."),
            expert_policy=MazeExpert(env), num_episodes_average_score=100,
            data_format="hdf5",
        )
        return record_command(dataset, dataset_id, n_steps, seed)

    return DatasetRecipe(
        description=f"PointMaze {maze}, goal in the observation, noisy scripted expert",
        default_steps=steps, make=make)


_MAZE2D_NOISE = 0.5  # D4RL maze2d's action noise


def _pointmaze_d4rl_recipe(maze: str, reward_type: str, steps: int) -> DatasetRecipe:
    def make(dataset_id: str, n_steps: int, seed: int) -> minari.MinariDataset:
        env = gym.make(d4rl_env_id(maze, reward_type))
        buffers = pointmaze.collect_d4rl_steps(env, n_steps, noise=_MAZE2D_NOISE, seed=seed)
        ref_min, ref_max = pointmaze.reference_scores(maze, reward_type, n_episodes=100)
        reward = ("1 within 0.5 of the target, else 0" if reward_type == "sparse"
                  else "exp(-distance to the target)")
        dataset = minari.create_dataset_from_buffers(
            dataset_id, buffers, env=env.spec, eval_env=env.spec,
            algorithm_name=(f"BFS planner + PD controller to random targets, action noise "
                            f"{_MAZE2D_NOISE} (D4RL maze2d)"),
            code_permalink="zoo/datasets/pointmaze.py", **AUTHOR,
            ref_min_score=ref_min, ref_max_score=ref_max, num_episodes_average_score=100,
            requirements=["hdt-agent"],  # the eval env's entry point is hdt_agent.zoo.envs
            description=(
                f"D4RL maze2d-style PointMaze {maze} ({reward_type} reward): observation is "
                "position and velocity only. A noisy scripted expert drove to random targets one "
                "after another in one continuing run; an episode ends (truncation) when it "
                f"reaches its target or after {MAZE2D[maze][3]} steps. Every reward is against "
                f"the one fixed evaluation target, cell {MAZE2D[maze][2]}: {reward}. "
                "ref_min_score: uniform random actions; ref_max_score: the noiseless expert; "
                "each the mean return of 100 episodes of the eval env "
                f"(resets seeded {pointmaze.REFERENCE_SEED} + k). Made by: "
                f"{make_command(dataset_id, n_steps, seed)}."),
            data_format="hdf5",
        )
        return record_command(dataset, dataset_id, n_steps, seed)

    return DatasetRecipe(
        description=(f"D4RL maze2d {maze}, {reward_type} reward: 4-D obs, expert to random "
                     "targets, rewards for one fixed target (the paper's setting)"),
        default_steps=steps, make=make)


# Every zoo dataset: the D4RL-style and goal-observed mazes here, locomotion, Kitchen, Adroit
# and MiniGrid in their modules.
DATASETS: dict[str, DatasetRecipe] = {
    **{f"hdt/pointmaze/{maze}{'-dense' if reward_type == 'dense' else ''}-v0":
       _pointmaze_d4rl_recipe(maze, reward_type, 1_000_000)
       for maze in MAZE2D for reward_type in ("sparse", "dense")},
    "hdt/pointmaze/umaze-goal-v0": _pointmaze_goal_recipe("umaze", 100_000),
    "hdt/pointmaze/medium-goal-v0": _pointmaze_goal_recipe("medium", 250_000),
    "hdt/pointmaze/large-goal-v0": _pointmaze_goal_recipe("large", 500_000),
    **LOCOMOTION_DATASETS,
    **KITCHEN_DATASETS,
    **ADROIT_DATASETS,
    **MINIGRID_DATASETS,
}

# Short names for every zoo dataset, `hdt/FAMILY/NAME-v0` as `FAMILY-NAME` (`pointmaze-medium`,
# `pointmaze-umaze-goal`, `hopper-medium`), for `datasets make`, `train` and `benchmark`.
ALIASES: dict[str, str] = {
    dataset_id.removeprefix("hdt/").removesuffix("-v0").replace("/", "-"): dataset_id
    for dataset_id in DATASETS
}


def resolve_dataset_id(name: str) -> str:
    """The dataset id for ``name``: an alias from :data:`ALIASES`, or ``name`` itself."""
    return ALIASES.get(name, name)


def dataset_exists(dataset_id: str) -> bool:
    """Whether ``dataset_id`` (or an alias) is complete on disk under the current Minari root.

    :param dataset_id: a dataset id or alias.
    """
    return (get_dataset_path(resolve_dataset_id(dataset_id)) / "data" / "metadata.json").exists()


def load_dataset(dataset_id: str) -> minari.MinariDataset:
    """The local Minari dataset ``dataset_id``, as :func:`hdt_agent.load_minari_dataset` loads
    it; when it is not on disk, the error also says how the zoo makes it.

    :param dataset_id: a Minari dataset id, e.g. ``"hdt/pointmaze/medium-v0"``.
    :raises FileNotFoundError: the library's message, which names the zoo command that makes
        an ``hdt/...`` id; for any other id, followed by how the zoo makes local datasets.
    """
    try:
        return load_minari_dataset(dataset_id)
    except FileNotFoundError as error:
        if dataset_id.startswith("hdt/"):
            raise  # the library's message already names the zoo command for hdt/ ids
        hint = ("The zoo makes local datasets of its own, e.g. `python -m hdt_agent.zoo "
                "datasets make pointmaze-medium` (`python -m hdt_agent.zoo datasets list` "
                "shows them all).")
        raise FileNotFoundError(f"{error} {hint}") from None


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

    :param dataset_id: a key of :data:`DATASETS` or of :data:`ALIASES`.
    :param steps: transitions to collect (default: the recipe's).
    :param seed: seeds the env resets and the behaviour policy's noise.
    :param force: replace an existing dataset (otherwise it is left untouched).
    :raises FileExistsError: if the dataset exists and ``force`` is False.
    """
    dataset_id = resolve_dataset_id(dataset_id)
    if dataset_id not in DATASETS:
        raise KeyError(f"unknown zoo dataset {dataset_id!r}; known: {sorted(DATASETS)}, "
                       f"aliases: {sorted(ALIASES)}")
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

