"""Shared fixtures: a private Minari root and a small real PointMaze dataset."""

import contextlib
import os

import minari
import pytest
import torch

from zoo.datasets.pointmaze import collect_expert_episodes, make_env

torch.set_num_threads(1)  # tests run side by side under xdist; one thread each is fastest


@contextlib.contextmanager
def environment(name, value):
    """Set environment variable ``name`` for the block, then restore it."""
    previous = os.environ.get(name)
    os.environ[name] = value
    try:
        yield
    finally:
        if previous is None:
            del os.environ[name]
        else:
            os.environ[name] = previous


@pytest.fixture(scope="session", autouse=True)
def minari_root(tmp_path_factory):
    """Every test writes and reads Minari datasets in a fresh folder, never ~/.minari."""
    root = tmp_path_factory.mktemp("minari")
    with environment("MINARI_DATASETS_PATH", str(root)):
        yield root


@pytest.fixture(scope="session", autouse=True)
def dataset_cache(tmp_path_factory):
    """from_minari caches arrays in a fresh folder too, never ~/.cache."""
    root = tmp_path_factory.mktemp("hdt-cache")
    with environment("HDT_AGENT_CACHE", str(root)):
        yield root


@pytest.fixture(scope="session")
def umaze_dataset(minari_root):
    """40 noisy expert episodes of goal-observed PointMaze UMaze (sparse reward, ends at goal)."""
    env = make_env("umaze", continuing_task=False)
    buffers = collect_expert_episodes(env, n_episodes=40, noise=0.3, seed=0)
    return minari.create_dataset_from_buffers(
        "test/pointmaze/umaze-v0",
        buffers,
        env=env.spec,
        eval_env=env.spec,
        algorithm_name="scripted BFS + PD expert",
        author="hdt-agent tests",
        author_email="tests@hdt-agent.invalid",
        code_permalink="tests/conftest.py",
        description="Noisy scripted expert on goal-observed PointMaze UMaze.",
        data_format="hdf5",
    )
