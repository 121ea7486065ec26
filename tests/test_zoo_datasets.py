"""Zoo datasets: the D4RL-style maze makers, make_dataset's safety, and official ids on disk.

The official-id tests write small synthetic Minari datasets in exactly the spaces (and env
specs) of ``D4RL/pointmaze/medium-v2``, ``D4RL/kitchen/complete-v2`` and ``D4RL/pen/human-v2``,
then train an HDTAgent on each for two steps and evaluate it on the recovered env.
"""

import dataclasses
import io
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import gymnasium as gym
import minari
import numpy as np
import pytest
from gymnasium import spaces
from hdt_agent.zoo.cli import main as zoo_main
from hdt_agent.zoo.config import load_budget, load_hyperparameters
from hdt_agent.zoo.datasets import (
    ALIASES,
    DATASETS,
    DatasetRecipe,
    dataset_exists,
    load_dataset,
    make_command,
    make_dataset,
    resolve_dataset_id,
)
from hdt_agent.zoo.datasets.pointmaze import REFERENCE_SEED, collect_d4rl_steps, reference_distances
from hdt_agent.zoo.envs import MAZE2D, SUCCESS_RADIUS, d4rl_env_id, maze2d_reward
from minari.data_collector import EpisodeBuffer
from minari.storage.datasets_root_dir import get_dataset_path
from stable_baselines3.common.evaluation import evaluate_policy

from hdt_agent import HDTAgent, TrajectoryDataset

TINY_STEPS = 2000
TINY_HDT = dict(batch_size=8, context_length=5, embed_dim=32, n_layers=1, dropout=0.0,
                warmup_steps=1)
MAZE_DATASETS = [(maze, reward_type) for maze in MAZE2D for reward_type in ("sparse", "dense")]


def maze_dataset_id(maze: str, reward_type: str) -> str:
    return f"hdt/pointmaze/{maze}{'-dense' if reward_type == 'dense' else ''}-v0"


# ------------------------------------------------------------------ the maze makers


@pytest.mark.parametrize("maze,reward_type", MAZE_DATASETS)
def test_maze_maker_writes_a_d4rl_style_dataset(maze, reward_type, capsys):
    dataset_id = maze_dataset_id(maze, reward_type)
    aliases = {v: k for k, v in ALIASES.items()}
    # Through the CLI, by alias where there is one (`datasets make pointmaze-medium`); forced,
    # since other tests of this worker may have made the same id with another seed.
    zoo_main(["datasets", "make", aliases.get(dataset_id, dataset_id), "--steps",
              str(TINY_STEPS), "--seed", "3", "--force"])
    assert dataset_exists(dataset_id)

    dataset = minari.load_dataset(dataset_id)
    assert dataset.total_steps == TINY_STEPS
    returns = [float(ep.rewards.sum()) for ep in dataset.iterate_episodes()]
    capsys.readouterr()
    zoo_main(["datasets", "info", dataset_id])
    assert (f"{dataset.total_episodes} episodes, {TINY_STEPS} steps, mean return "
            f"{np.mean(returns):.3f}, max {max(returns):.3f}") in capsys.readouterr().out
    eval_env = dataset.recover_environment(eval_env=True)
    assert eval_env.spec.id == d4rl_env_id(maze, reward_type)
    assert eval_env.spec.max_episode_steps == MAZE2D[maze][3]  # D4RL's 300 / 600 / 800
    assert eval_env.spec.additional_wrappers == ()
    assert dataset.observation_space == eval_env.observation_space == spaces.Box(
        -np.inf, np.inf, (4,), np.float64)
    assert dataset.action_space == eval_env.action_space

    target = eval_env.unwrapped.target
    np.testing.assert_allclose(target, eval_env.unwrapped.maze.cell_rowcol_to_xy(
        np.array(MAZE2D[maze][2])))
    episodes = list(dataset.iterate_episodes())
    previous_last = None
    for episode in episodes:
        assert not episode.terminations.any()  # the task never ends: only truncations
        assert episode.truncations[-1] and not episode.truncations[:-1].any()
        assert len(episode.rewards) <= MAZE2D[maze][3]
        # Every reward is against the fixed evaluation target, not the expert's own target.
        distance = np.linalg.norm(episode.observations[1:, :2] - target, axis=1)
        np.testing.assert_allclose(episode.rewards, maze2d_reward(distance, reward_type))
        # One continuing run: each episode starts where the previous one stopped.
        if previous_last is not None:
            np.testing.assert_array_equal(episode.observations[0], previous_last)
        previous_last = episode.observations[-1]

    meta = dataset.storage.metadata
    assert meta["ref_min_score"] < meta["ref_max_score"]
    assert meta["num_episodes_average_score"] == 100
    assert minari.get_normalized_score(dataset, np.array(meta["ref_max_score"])) == 1.0
    assert minari.get_normalized_score(dataset, np.array(meta["ref_min_score"])) == 0.0
    command = make_command(dataset_id, TINY_STEPS, 3)
    assert meta["zoo_command"] == command and meta["zoo_seed"] == 3
    assert command in meta["description"]


@pytest.mark.parametrize("maze", list(MAZE2D))
def test_expert_reaches_the_goal_and_random_play_rarely(maze):
    # The rollouts behind ref_max_score / ref_min_score: 100 eval episodes each.
    expert = (reference_distances(maze, "expert") <= SUCCESS_RADIUS).any(axis=1).mean()
    random = (reference_distances(maze, "random") <= SUCCESS_RADIUS).any(axis=1).mean()
    print(f"{maze}: expert reaches the goal in {expert:.0%}, random in {random:.0%}")
    assert expert >= 0.95
    assert random <= 0.3
    assert expert - random >= 0.65


def test_reference_returns_are_the_eval_envs_own_returns():
    # Replay one expert reference episode by hand in the dense eval env: same distances, and
    # the env's rewards sum to what the reference score counts.
    from hdt_agent.zoo.experts.pointmaze import MazeExpert

    env = gym.make(d4rl_env_id("umaze", "dense"))
    expert = MazeExpert(env)
    obs, _ = env.reset(seed=REFERENCE_SEED)
    rewards, done = [], False
    while not done:
        obs, reward, terminated, truncated, _ = env.step(expert(obs))
        rewards.append(reward)
        done = terminated or truncated
    distances = reference_distances("umaze", "expert")[0]
    assert len(rewards) == len(distances) == 300
    np.testing.assert_allclose(rewards, np.exp(-distances))


def test_eval_env_is_rebuilt_from_the_stored_spec_in_a_fresh_process(minari_root):
    dataset_id = "hdt/pointmaze/umaze-v0"
    if not dataset_exists(dataset_id):
        make_dataset(dataset_id, steps=TINY_STEPS)
    # No zoo import here: gym.make imports it from the spec's entry point string.
    code = (
        "import sys, minari\n"
        f"env = minari.load_dataset({dataset_id!r}).recover_environment(eval_env=True)\n"
        "obs, _ = env.reset(seed=0)\n"
        "print(env.spec.id, env.spec.max_episode_steps, obs.shape,\n"
        "      'hdt_agent.zoo' in sys.modules)\n"
    )
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                            env={**os.environ, "MINARI_DATASETS_PATH": str(minari_root)},
                            cwd=Path(minari_root), timeout=120)
    assert result.returncode == 0, result.stderr
    assert result.stdout.split() == ["hdt/PointMazeD4RL_UMaze-v0", "300", "(4,)", "True"]


def test_hdt_trains_and_evaluates_on_a_zoo_maze_dataset():
    dataset_id = "hdt/pointmaze/umaze-dense-v0"
    if not dataset_exists(dataset_id):
        make_dataset(dataset_id, steps=TINY_STEPS)
    train_and_evaluate(dataset_id)


def test_d4rl_planner_arrives_within_solve_thresh_of_cell_centres():
    # D4RL's waypoint controller: an episode ends only within 0.1 of its target cell's centre
    # (or at the time limit); the old planner switched targets anywhere within 0.5.
    env = gym.make(d4rl_env_id("medium"))
    maze = env.unwrapped.maze
    centres = np.array([maze.cell_rowcol_to_xy(np.array(c)) for c in env.unwrapped.free_cells])
    buffers = collect_d4rl_steps(env, 20_000, noise=0.0, seed=0)
    arrived = [b for b in buffers if len(b.rewards) < MAZE2D["medium"][3]][:-1]
    assert len(arrived) >= 0.9 * (len(buffers) - 1)
    ends = np.array([b.observations[-1][:2] for b in arrived])
    nearest = np.linalg.norm(ends[:, None] - centres[None], axis=2).min(axis=1)
    assert nearest.max() < 0.1


def test_eval_env_resets_like_d4rl_including_the_goal_cell():
    # D4RL's reset_model: any free cell, the goal's own included, centre +- 0.1, velocity
    # N(0, 0.1).
    env = gym.make(d4rl_env_id("medium"))
    base = env.unwrapped
    cells, speeds = set(), []
    for seed in range(400):
        obs, _ = env.reset(seed=seed)
        cell = min(base.free_cells, key=lambda c: np.linalg.norm(
            base.maze.cell_rowcol_to_xy(c) - obs[:2]))
        assert np.all(np.abs(obs[:2] - base.maze.cell_rowcol_to_xy(cell)) <= 0.1)
        cells.add(tuple(cell))
        speeds.append(obs[2:])
    assert cells == {tuple(c) for c in base.free_cells}
    assert tuple(base.target_cell) in cells
    assert np.std(speeds) == pytest.approx(0.1, rel=0.2)
    first, _ = env.reset(seed=7)
    again, _ = env.reset(seed=7)
    np.testing.assert_array_equal(first, again)


@pytest.mark.slow
def test_medium_data_matches_d4rl_statistics():
    # Issue 13: D4RL's planner rules on this maze give episodes of about 162 steps averaging
    # about 3 reward; the paper's table has 168 steps and 4 reward for maze2d-medium.
    buffers = collect_d4rl_steps(gym.make(d4rl_env_id("medium")), 200_000, seed=0)
    returns = np.array([sum(b.rewards) for b in buffers])
    lengths = np.array([len(b.rewards) for b in buffers])
    assert 140 <= lengths.mean() <= 190
    assert 2.5 <= returns.mean() <= 4.5


# ------------------------------------------------------------------ make_dataset's safety


def tiny_recipe(fail: bool = False) -> DatasetRecipe:
    """A recipe writing a few random Box episodes, optionally failing after writing them."""

    def make(dataset_id: str, steps: int, seed: int) -> minari.MinariDataset:
        rng = np.random.default_rng(seed)
        buffers = [EpisodeBuffer(id=i, observations=rng.normal(size=(6, 3)),
                                 actions=rng.uniform(-1, 1, (5, 2)).astype(np.float32),
                                 rewards=list(rng.normal(size=5)), terminations=[False] * 5,
                                 truncations=[False] * 4 + [True], infos={})
                   for i in range(steps // 5)]
        dataset = minari.create_dataset_from_buffers(
            dataset_id, buffers, observation_space=spaces.Box(-np.inf, np.inf, (3,)),
            action_space=spaces.Box(-1, 1, (2,)), algorithm_name="random", author="tests",
            author_email="tests@hdt-agent.invalid", code_permalink="tests",
            description="tiny", data_format="hdf5")
        if fail:
            raise RuntimeError("interrupted halfway")
        return dataset

    return DatasetRecipe(description="tiny test data", default_steps=20, make=make)


def test_interrupted_make_leaves_nothing_that_looks_complete(monkeypatch):
    dataset_id = "hdt/test/broken-v0"
    monkeypatch.setitem(DATASETS, dataset_id, tiny_recipe(fail=True))
    with pytest.raises(RuntimeError, match="interrupted"):
        make_dataset(dataset_id)
    assert not dataset_exists(dataset_id)
    assert not get_dataset_path(dataset_id).exists()
    assert dataset_id not in minari.list_local_datasets()
    assert not list(get_dataset_path().glob(".partial-*"))


def test_failed_forced_remake_keeps_the_old_dataset(monkeypatch):
    dataset_id = "hdt/test/keep-v0"
    monkeypatch.setitem(DATASETS, dataset_id, tiny_recipe())
    make_dataset(dataset_id, steps=20)
    monkeypatch.setitem(DATASETS, dataset_id, tiny_recipe(fail=True))
    with pytest.raises(RuntimeError):
        make_dataset(dataset_id, steps=40, force=True)
    assert minari.load_dataset(dataset_id).total_steps == 20


def test_make_without_force_leaves_an_existing_dataset_untouched(monkeypatch, capsys):
    dataset_id = "hdt/test/existing-v0"
    monkeypatch.setitem(DATASETS, dataset_id, tiny_recipe())
    path = make_dataset(dataset_id, steps=20, seed=0)
    before = {p: (p.stat().st_mtime_ns, p.read_bytes()) for p in path.rglob("*") if p.is_file()}

    with pytest.raises(FileExistsError):
        make_dataset(dataset_id, steps=40, seed=1)
    zoo_main(["datasets", "make", dataset_id, "--steps", "40", "--seed", "1"])
    assert "already exists" in capsys.readouterr().out
    after = {p: (p.stat().st_mtime_ns, p.read_bytes()) for p in path.rglob("*") if p.is_file()}
    assert after == before

    make_dataset(dataset_id, steps=40, seed=1, force=True)
    assert minari.load_dataset(dataset_id).total_steps == 40


def test_aliases_resolve_and_are_listed(capsys, monkeypatch):
    assert resolve_dataset_id("pointmaze-medium") == "hdt/pointmaze/medium-v0"
    assert resolve_dataset_id("pointmaze-umaze-goal") == "hdt/pointmaze/umaze-goal-v0"
    assert resolve_dataset_id("pointmaze-large-dense") == "hdt/pointmaze/large-dense-v0"
    assert resolve_dataset_id("hopper-medium") == "hdt/hopper/medium-v0"
    assert resolve_dataset_id("ant-medium") == "hdt/ant/medium-v0"
    assert len(ALIASES) == len(DATASETS)  # one short name per dataset, none shared
    assert resolve_dataset_id("hdt/pointmaze/medium-v0") == "hdt/pointmaze/medium-v0"
    assert all(dataset_id in DATASETS for dataset_id in ALIASES.values())
    monkeypatch.setenv("COLUMNS", "80")  # a plain terminal: every id and alias whole
    zoo_main(["datasets", "list"])
    out = capsys.readouterr().out
    assert all(f"({alias})" in out for alias in ALIASES)
    assert all(dataset_id in out for dataset_id in DATASETS)
    assert max(len(line) for line in out.splitlines()) <= 80
    with pytest.raises(SystemExit, match="unknown zoo dataset"):
        zoo_main(["datasets", "make", "pointmaze-nowhere"])


def test_a_missing_dataset_names_the_zoo_command_that_makes_it(monkeypatch, tmp_path):
    # The library's own message names the zoo's command for an hdt/ id, once.
    dataset_id = "hdt/test/missing-v0"
    monkeypatch.setitem(DATASETS, dataset_id, tiny_recipe())
    with pytest.raises(FileNotFoundError) as error:
        load_dataset(dataset_id)
    message = str(error.value)
    assert f"{dataset_id!r} is not on disk" in message and "MINARI_DATASETS_PATH" in message
    assert message.count(f"`python -m hdt_agent.zoo datasets make {dataset_id}`") == 1
    # A dataset the zoo cannot make, through the command line: the zoo's own datasets instead.
    with pytest.raises(FileNotFoundError, match="'D4RL/pointmaze/medium-v2' is not on disk.*"
                                                "`python -m hdt_agent.zoo datasets make "
                                                "pointmaze-medium`"):
        zoo_main(["train", "--algo", "bc", "--dataset", "D4RL/pointmaze/medium-v2",
                  "--root", str(tmp_path)])


# ------------------------------------------------------------------ official ids on disk

# FrankaKitchen-v1 as Minari's D4RL/kitchen/complete-v2 was recorded (its generation script).
KITCHEN_TASKS = ["microwave", "kettle", "light switch", "slide cabinet"]
KITCHEN_KWARGS = dict(tasks_to_complete=KITCHEN_TASKS, remove_task_when_completed=False,
                      terminate_on_tasks_completed=False)


def _box(n: int) -> spaces.Box:
    return spaces.Box(-np.inf, np.inf, (n,), np.float64)


# The dataset observation space Minari lists for D4RL/kitchen/complete-v2.
KITCHEN_GOALS = spaces.Dict({"kettle": _box(7), "light switch": _box(2), "microwave": _box(1),
                             "slide cabinet": _box(1)})
KITCHEN_OBSERVATION_SPACE = spaces.Dict(
    {"achieved_goal": KITCHEN_GOALS, "desired_goal": KITCHEN_GOALS, "observation": _box(59)})


def _stack(observations: list):
    """Stack a list of (nested Dict) observations into (nested) arrays."""
    if isinstance(observations[0], dict):
        return {key: _stack([o[key] for o in observations]) for key in observations[0]}
    return np.stack(observations)


def write_official_like_dataset(dataset_id: str, env: gym.Env, eval_env: gym.Env,
                                n_episodes: int, steps: int) -> minari.MinariDataset:
    """Random-action episodes of ``env`` stored under ``dataset_id`` with the given env specs."""
    env.action_space.seed(0)
    buffers = []
    for index in range(n_episodes):
        obs, _ = env.reset(seed=index)
        observations, actions = [obs], []
        for _ in range(steps):
            actions.append(env.action_space.sample())
            obs, _, _, _, _ = env.step(actions[-1])
            observations.append(obs)
        buffers.append(EpisodeBuffer(
            id=index, seed=index, observations=_stack(observations), actions=np.stack(actions),
            rewards=list(np.random.default_rng(index).uniform(0, 1, steps)),
            terminations=[False] * steps, truncations=[False] * (steps - 1) + [True], infos={}))
    return minari.create_dataset_from_buffers(
        dataset_id, buffers, env=env.spec, eval_env=eval_env.spec, algorithm_name="synthetic",
        author="tests", author_email="tests@hdt-agent.invalid", code_permalink="tests",
        description=f"synthetic stand-in for {dataset_id}", data_format="hdf5")


def train_and_evaluate(dataset_id: str) -> None:
    agent = HDTAgent.from_minari(dataset_id, seed=0, **TINY_HDT)
    agent.learn(2)
    dataset = minari.load_dataset(dataset_id)
    # Nested Dicts (Kitchen) arrive flattened; one-level Dicts and Boxes as they are.
    assert agent.get_env().observation_space in (
        dataset.observation_space, gym.spaces.flatten_space(dataset.observation_space))
    # One short episode on the recovered eval env (its own time limit shortened).
    agent.set_env(dataset.recover_environment(eval_env=True, max_episode_steps=20))
    _, lengths = evaluate_policy(agent, agent.get_env(), n_eval_episodes=1,
                                 return_episode_rewards=True)
    assert lengths == [20]


def test_official_pointmaze_id_loads_and_evaluates():
    dataset_id = "D4RL/pointmaze/medium-v2"
    env = gym.make("PointMaze_Medium-v3", continuing_task=True, max_episode_steps=1_000_000)
    eval_env = gym.make("PointMaze_Medium-v3", continuing_task=True, reset_target=False,
                        max_episode_steps=600)
    write_official_like_dataset(dataset_id, env, eval_env, n_episodes=3, steps=30)
    dataset = minari.load_dataset(dataset_id)
    assert dataset.observation_space == spaces.Dict(
        {"achieved_goal": _box(2), "desired_goal": _box(2), "observation": _box(4)})
    assert dataset.action_space == spaces.Box(-1, 1, (2,), np.float32)
    train_and_evaluate(dataset_id)


def write_kitchen_dataset() -> str:
    dataset_id = "D4RL/kitchen/complete-v2"
    if dataset_id not in minari.list_local_datasets():
        # Fails on mujoco's int-only enum comparison unless hdt_agent.zoo.envs' patch is in place.
        env = gym.make("FrankaKitchen-v1", max_episode_steps=280, **KITCHEN_KWARGS)
        assert env.observation_space == KITCHEN_OBSERVATION_SPACE
        assert env.action_space == spaces.Box(-1, 1, (9,), np.float64)
        write_official_like_dataset(dataset_id, env, env, n_episodes=2, steps=25)
    return dataset_id


def test_official_kitchen_id_loads_trains_and_evaluates_in_a_plain_loop():
    dataset_id = write_kitchen_dataset()
    dataset = minari.load_dataset(dataset_id)
    assert dataset.observation_space == KITCHEN_OBSERVATION_SPACE
    data = TrajectoryDataset.from_minari(dataset_id)
    assert data.obs_dim == 59 + 2 * (7 + 2 + 1 + 1)
    # Without its Minari source the agent builds no VecEnv: act in a plain loop (the next
    # test gives it the eval env, which it flattens).
    agent = HDTAgent(dataclasses.replace(data, source=None), seed=0, **TINY_HDT)
    agent.learn(2)
    env = dataset.recover_environment(eval_env=True, max_episode_steps=20)
    assert env.spec.max_episode_steps == 20 and env.observation_space == dataset.observation_space
    obs, _ = env.reset(seed=0)
    agent.reset()
    for _ in range(20):
        action, _ = agent.predict(obs)  # a nested Dict observation
        obs, _, terminated, truncated, _ = env.step(action)
        if terminated or truncated:
            break
    assert truncated


def test_the_benchmark_runs_the_official_kitchen_id_through_its_config_entries(tmp_path):
    dataset_id = write_kitchen_dataset()
    zoo_main(["benchmark", "--algos", "hdt", "dt", "bc", "--datasets", dataset_id, "--steps", "2",
              "--eval-freq", "2", "--eval-episodes", "1", "--root", str(tmp_path / "runs"),
              "--results", str(tmp_path / "results")])
    table = (tmp_path / "results" / "RESULTS.md").read_text()
    for algo in ("hdt", "dt", "bc"):
        assert f"| {dataset_id} | {algo} | 1 | 2 |" in table
        config = json.loads((tmp_path / "runs" / algo / "D4RL_kitchen_complete-v2_seed0" /
                             "config.json").read_text())
        assert config["hyperparameters"]["learning_rate"] == 3.0e-4  # the Kitchen entry's
    assert json.loads((tmp_path / "runs" / "hdt" / "D4RL_kitchen_complete-v2_seed0" /
                       "config.json").read_text())["hyperparameters"]["subgoal_method"] == \
        "fixed_horizon"


def test_official_kitchen_id_through_from_minari():
    # SB3's VecEnvs reject nested Dicts: the agent flattens Kitchen's eval env and acts on it.
    train_and_evaluate(write_kitchen_dataset())


def test_official_adroit_pen_id_loads_and_evaluates():
    dataset_id = "D4RL/pen/human-v2"
    env = gym.make("AdroitHandPen-v1", max_episode_steps=100)
    assert env.observation_space == _box(45)
    assert env.action_space == spaces.Box(-1, 1, (24,), np.float32)
    write_official_like_dataset(dataset_id, env, env, n_episodes=2, steps=25)
    train_and_evaluate(dataset_id)


# The paper's Adroit human ids: their envs and time limits, as Minari lists them.
ADROIT = {"D4RL/door/human-v2": ("AdroitHandDoor-v1", 200),
          "D4RL/hammer/human-v2": ("AdroitHandHammer-v1", 200),
          "D4RL/pen/human-v2": ("AdroitHandPen-v1", 100),
          "D4RL/relocate/human-v2": ("AdroitHandRelocate-v1", 200)}


@pytest.mark.parametrize("dataset_id", sorted(ADROIT))
def test_the_benchmark_runs_each_adroit_human_id_through_its_config_entries(dataset_id,
                                                                            tmp_path):
    env_id, steps = ADROIT[dataset_id]
    if dataset_id not in minari.list_local_datasets():
        env = gym.make(env_id, max_episode_steps=steps)
        write_official_like_dataset(dataset_id, env, env, n_episodes=2, steps=10)
    zoo_main(["benchmark", "--algos", "hdt", "dt", "bc", "--datasets", dataset_id, "--steps",
              "2", "--eval-freq", "2", "--eval-episodes", "1", "--root", str(tmp_path / "runs"),
              "--results", str(tmp_path / "results")])
    table = (tmp_path / "results" / "RESULTS.md").read_text()
    for algo in ("hdt", "dt", "bc"):
        assert f"| {dataset_id} | {algo} | 1 | 2 |" in table
        folder = tmp_path / "runs" / algo / f"{dataset_id.replace('/', '_')}_seed0"
        config = json.loads((folder / "config.json").read_text())
        # One entry serves the official id and the zoo's own data of the task.
        ours = f"hdt/{dataset_id.split('/')[1]}/human-v0"
        for key, value in load_hyperparameters(algo, ours).items():
            assert config["hyperparameters"][key] == value, key
        assert load_budget(algo, dataset_id) == load_budget(algo, ours)
        assert json.loads((folder / "result.json").read_text())["steps"] == 2


@pytest.mark.parametrize("joint,width", [("robot:panda0_joint1", 1),  # hinge
                                         ("robot:panda0_finger_joint1", 1),  # slide
                                         ("kettle", 7)])  # free
def test_kitchen_joint_helpers_read_and_write_every_joint_type(joint, width):
    from gymnasium_robotics.utils import mujoco_utils

    env = gym.make("FrankaKitchen-v1", **KITCHEN_KWARGS).unwrapped
    model, data = env.robot_env.model, env.robot_env.data
    qpos = mujoco_utils.get_joint_qpos(model, data, joint)
    assert qpos.shape == (width,)
    mujoco_utils.set_joint_qpos(model, data, joint, qpos + 0.01)
    np.testing.assert_allclose(mujoco_utils.get_joint_qpos(model, data, joint), qpos + 0.01)
    assert mujoco_utils.get_joint_qvel(model, data, joint).shape == (6 if width == 7 else 1,)


def test_progress_bars_write_a_few_plain_lines_into_a_log():
    # stderr is captured here, as in a background run: at most one redraw per 30 s, ASCII.
    from hdt_agent.zoo.progress import progress

    log = io.StringIO()
    with progress(total=80, desc="collecting", file=log) as bar:
        for _ in range(80):  # 0.8 s: tqdm's default would redraw about 8 times
            time.sleep(0.01)
            bar.update()
    assert log.getvalue().count("\r") <= 3 and "80/80" in log.getvalue()
    assert log.getvalue().isascii()
