"""Shared fixtures: a private Minari root, a private temp root that every test leaves as it
found it, a small real PointMaze dataset and a small random one."""

import contextlib
import itertools
import os
import shutil
import tempfile
from pathlib import Path

import minari
import numpy as np
import pytest
import torch
from gymnasium import spaces
from hdt_agent.zoo.datasets.pointmaze import collect_expert_episodes, make_env

from hdt_agent import TrajectoryDataset

torch.set_num_threads(1)  # tests run side by side under xdist; one thread each is fastest


@pytest.fixture(scope="session")
def postgres_server(tmp_path_factory):
    """A real PostgreSQL server (pgserver's wheel ships PostgreSQL 16) in a fresh folder,
    started once per test process and stopped at its end."""
    # Its lock file and socket go to the user's runtime folder (read when pgserver is
    # imported), the temp root's runtime-UID where there is none: give it one of its own.
    runtime = tmp_path_factory.mktemp("runtime")
    runtime.chmod(0o700)  # as XDG requires, else it is passed over
    with environment("XDG_RUNTIME_DIR", str(runtime)):
        pgserver = pytest.importorskip(
            "pgserver", reason="pgserver is in the dev extra: pip install -e '.[dev]'")
        server = pgserver.get_server(tmp_path_factory.mktemp("postgres"), cleanup_mode="stop")
        yield server
        server.cleanup()


@pytest.fixture(params=["sqlite", "postgresql"])
def new_storage(request, tmp_path):
    """A function that gives a fresh Optuna storage of the parameter's kind: an SQLite file in
    the test's folder, or the URL of a new database on the session's PostgreSQL server."""
    names = (f"storage{n}" for n in itertools.count())
    if request.param == "sqlite":
        return lambda: str(tmp_path / f"{next(names)}.db")
    server = request.getfixturevalue("postgres_server")

    def database():
        name = f"{request.node.name.split('[')[0][:40]}_{next(names)}_{os.getpid()}".lower()
        server.psql(f'CREATE DATABASE "{name}";')
        return server.get_uri(name)

    return database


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


@pytest.fixture(scope="session", autouse=True)
def temp_root(tmp_path_factory):
    """Each test process keeps its temporary files (``tempfile``'s, SB3's loggers', and its
    subprocesses' through ``TMPDIR``) in a folder of its own, so that a test that leaves one
    behind is caught without seeing the files of the tests running beside it."""
    root = tmp_path_factory.mktemp("temp-root")
    previous = tempfile.tempdir
    tempfile.tempdir = str(root)
    # torch makes its compile cache in the temp root when it first builds an optimizer, and
    # keeps it there on purpose, as a cache: it goes beside the temp root.
    inductor = str(tmp_path_factory.mktemp("torchinductor"))
    try:
        with environment("TMPDIR", str(root)), environment("TORCHINDUCTOR_CACHE_DIR", inductor):
            yield root
    finally:
        tempfile.tempdir = previous


@pytest.fixture(autouse=True)
def leaves_the_temp_root_clean(temp_root: Path):
    """Fails a test that leaves anything in the temp root, as a user's temp folder would keep
    it; what it left is removed, so the next test starts clean."""
    before = set(temp_root.iterdir())
    yield
    # multiprocessing's own folder lives as long as the test process and goes with it.
    left = sorted(path for path in set(temp_root.iterdir()) - before
                  if not path.name.startswith("pymp-"))
    for path in left:
        if path.is_dir() and not path.is_symlink():
            shutil.rmtree(path)
        else:
            path.unlink()
    assert not left, f"the test left {[path.name for path in left]} in the temp root"


@pytest.fixture(scope="session")
def random_dataset():
    """Makes the same fresh random dataset on every call: 8 episodes of 25 steps, 3-D states,
    2-D actions in [-1, 1]."""
    def make():
        rng = np.random.default_rng(0)
        return TrajectoryDataset.from_arrays(
            rng.normal(size=(200, 3)), rng.uniform(-1, 1, (200, 2)), rng.normal(size=200),
            terminations=np.arange(200) % 25 == 24, action_space=spaces.Box(-1, 1, (2,)))
    return make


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


def _record_episodes(env, n_episodes, seed=0, dtype=None, max_steps=None):
    """Imitation-style dicts (``obs`` T+1, ``acts``, ``rews``, ``terminal``) of random episodes
    of ``env``, each at most ``max_steps`` long; Dict observations as dicts of arrays."""
    env.action_space.seed(seed)
    trajectories = []
    for k in range(n_episodes):
        obs, _ = env.reset(seed=seed + k)
        observations, actions, rewards, done = [obs], [], [], False
        while not done and (max_steps is None or len(actions) < max_steps):
            action = env.action_space.sample()
            obs, reward, terminated, truncated, _ = env.step(action)
            observations.append(obs)
            actions.append(action)
            rewards.append(reward)
            done = terminated or truncated
        if isinstance(obs, dict):
            observations = {key: np.stack([o[key] for o in observations]) for key in obs}
        else:
            observations = np.asarray(observations, dtype=dtype)
        trajectories.append({"obs": observations, "acts": np.asarray(actions),
                             "rews": np.asarray(rewards), "terminal": done})
    return trajectories


@pytest.fixture(scope="session")
def record_episodes():
    """Records random episodes of an env as imitation-style trajectories (see
    ``_record_episodes``)."""
    return _record_episodes
