"""``zoo wrapper-study``: PPO raw and with HDT's sub-goals, every condition recorded, evaluated on
the unshaped env, resumed and shared between processes, and tabulated."""

import json
import os
import subprocess
import sys
from unittest.mock import patch

import numpy as np
import pytest
from hdt_agent.zoo.__main__ import main as zoo_main
from hdt_agent.zoo.runs import run_dir
from stable_baselines3 import SAC

DATASET = "test/pointmaze/umaze-v0"
TINY_HDT = {"total_steps": 4, "eval_freq": 4, "eval_episodes": 2, "batch_size": 8,
            "context_length": 4, "embed_dim": 16, "n_layers": 1, "warmup_steps": 1}


@pytest.fixture
def tiny_configs(tmp_path, monkeypatch):
    folder = tmp_path / "configs"
    folder.mkdir()
    (folder / "hdt.yml").write_text(json.dumps({DATASET: TINY_HDT}))  # JSON is YAML
    monkeypatch.setenv("HDT_ZOO_CONFIGS", str(folder))


def _argv(tmp_path, *extra):
    # A bonus on every step (threshold 1e6) of a size no integer count of steps makes whole:
    # if it reached an evaluation, the returns would stop being whole numbers.
    return ["wrapper-study", "--dataset", DATASET, "--agents-root", str(tmp_path / "agents"),
            "--timesteps", "64", "--eval-freq", "512", "--eval-episodes", "2", "--n-envs", "2",
            "--bonus-scale", "0.013", "--bonus-threshold", "1e6", "--out",
            str(tmp_path / "study"), *extra]


def test_every_condition_runs_is_evaluated_unshaped_and_is_tabulated(umaze_dataset, tmp_path,
                                                                     tiny_configs):
    zoo_main(_argv(tmp_path, "--seeds", "0"))  # PPO's loggers leave nothing in the temp root
    study = tmp_path / "study"
    names = {"raw": "raw", "hdt": "hdt", "hdt-bonus": "hdt + bonus",
             "untrained-bonus": "untrained + bonus"}
    for folder, condition in names.items():
        record = json.loads((study / folder / "seed0.json").read_text())
        assert record["condition"] == condition and record["seed"] == 0
        (steps, mean_return, success), = record["curve"]  # one rollout of 2 x 256 steps
        assert steps == 512 and 0 <= success <= 1
        assert float(mean_return * 2).is_integer(), "the bonus reached an evaluation"
    assert (run_dir(tmp_path / "agents", "hdt", DATASET, 0) / "final_model.zip").exists()
    table = (study / "RESULTS.md").read_text()
    assert "--seeds 0`" in table and "--timesteps 64" in table
    assert "| early return | early success |" in table and "(21 env steps)" in table
    assert sum(line.startswith(f"| {c} | 1 |") for c in names.values() for line in
               table.splitlines()) == 4
    assert (study / "wrapper.png").stat().st_size > 0

    # A rerun finds every run finished; a changed option runs them again.
    stamps = {p: p.stat().st_mtime_ns for p in study.glob("*/seed0.json")}
    zoo_main(_argv(tmp_path, "--seeds", "0"))
    assert {p: p.stat().st_mtime_ns for p in stamps} == stamps
    zoo_main(_argv(tmp_path, "--seeds", "0", "--no-untrained", "--eval-episodes", "4"))
    assert all(p.stat().st_mtime_ns != stamps[p] for p in stamps if "untrained" not in str(p))
    assert (study / "untrained-bonus" / "seed0.json").stat().st_mtime_ns == \
        stamps[study / "untrained-bonus" / "seed0.json"]


def test_a_live_claim_is_left_to_its_process_and_a_dead_ones_is_taken(umaze_dataset, tmp_path,
                                                                      tiny_configs):
    study = tmp_path / "study"
    (study / "raw").mkdir(parents=True)
    (study / "raw" / "seed0.claim").write_text(str(os.getpid()))  # this process: alive
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"],
                          capture_output=True, text=True).stdout.strip()
    (study / "raw" / "seed1.claim").write_text(dead)
    zoo_main(_argv(tmp_path, "--seeds", "0", "1", "--no-untrained"))
    assert not (study / "raw" / "seed0.json").exists()
    assert (study / "raw" / "seed1.json").exists() and not (study / "raw" / "seed1.claim").exists()
    assert (study / "hdt" / "seed0.json").exists()
    curve = np.asarray(json.loads((study / "raw" / "seed1.json").read_text())["curve"])
    assert curve.shape == (1, 3)


def test_the_goal_conditions_train_sac_with_her_and_are_scored_on_the_real_task(
        umaze_dataset, tmp_path, tiny_configs):
    argv = _argv(tmp_path, "--seeds", "0", "--goal-conditions", "--no-bonus")
    # SAC learns from the end of both envs' first 300-step episode on (HER samples finished
    # episodes only): 2 envs x 320 steps take 20 updates (one a step of both), then one
    # evaluation.
    argv[argv.index("--timesteps") + 1] = "640"
    argv[argv.index("--eval-freq") + 1] = "640"
    updates = []
    original = SAC.train
    with patch.object(SAC, "train", autospec=True,
                      side_effect=lambda model, **kw: updates.append(kw) or original(model, **kw)):
        zoo_main(argv)
    assert len(updates) == 3 * 20  # the three SAC conditions each learnt
    study = tmp_path / "study"
    for folder, condition in {"SAC-HER-real-goal": "SAC + HER: real goal",
                              "SAC-HER-hdt": "SAC + HER: hdt",
                              "SAC-HER-untrained": "SAC + HER: untrained"}.items():
        record = json.loads((study / folder / "seed0.json").read_text())
        assert record["condition"] == condition
        (steps, mean_return, success), = record["curve"]
        # The goal reward (0 or -1 every step) never reaches an evaluation: the task's own
        # sparse reward does.
        assert steps == 640 and mean_return >= 0 and 0 <= success <= 1
    table = (study / "RESULTS.md").read_text()
    assert "--goal-conditions" in table and "| SAC + HER: hdt | 1 |" in table
    # The waypoint probe: HDT's own low level after its waypoints, every one "reached" within
    # the test's threshold of 1e6.
    zoo_main([*argv, "--waypoints", "2"])
    waypoints = json.loads((study / "waypoints.json").read_text())
    every = waypoints["all_steps"]
    assert waypoints["episodes"] >= 2 and every["within_threshold"] == 1.0
    assert 0 < every["distance_median"] <= every["distance_90%"]
    assert waypoints["on_the_way"] is None or waypoints["on_the_way"]["steps"] <= every["steps"]


def test_the_real_goal_of_a_box_maze_is_its_target_in_the_dims_given():
    import gymnasium as gym
    from hdt_agent.wrappers import SubGoalVecEnvWrapper
    from hdt_agent.zoo.envs import d4rl_env_id
    from hdt_agent.zoo.wrapper_study import _target
    from stable_baselines3.common.vec_env import DummyVecEnv

    venv = DummyVecEnv([lambda: gym.make(d4rl_env_id("umaze"))] * 2)
    target = np.asarray(venv.get_attr("target")[0])
    wrapped = SubGoalVecEnvWrapper(venv, _target(venv, [0, 1]), mode="goal",
                                   distance_indices=[0, 1])
    wrapped.seed(0)
    obs = wrapped.reset()
    np.testing.assert_allclose(obs["desired_goal"], np.tile(target, (2, 1)), atol=1e-6)
    np.testing.assert_allclose(obs["achieved_goal"], obs["observation"][:, :2])
    for _ in range(20):
        obs, rewards, _, infos = wrapped.step(np.ones((2, 2), np.float32))
        reached = np.linalg.norm(obs["achieved_goal"] - target, axis=1) <= 0.5
        np.testing.assert_array_equal(rewards, np.where(reached, 0.0, -1.0))
        # maze2d's own sparse reward, 1 within 0.5 of the target, kept in the info
        assert [i["env_reward"] for i in infos] == np.where(reached, 1.0, 0.0).tolist()
    with pytest.raises(ValueError, match="give --distance-dims"):
        _target(venv, None)


def test_the_conditions_a_study_runs():
    from hdt_agent.zoo.wrapper_study import build_parser, conditions

    def names(*argv):
        return conditions(build_parser().parse_args(list(argv)))

    assert names() == ["raw", "hdt", "hdt + bonus", "untrained + bonus"]
    # Issue 45's five: both raw learners, the sub-goal in PPO's observation, as SAC's goal,
    # and an untrained high level's as SAC's goal.
    assert names("--goal-conditions", "--no-bonus") == [
        "raw", "hdt", "SAC + HER: real goal", "SAC + HER: hdt", "SAC + HER: untrained"]
    assert names("--goal-conditions", "--only", "SAC + HER: hdt", "raw") == [
        "raw", "SAC + HER: hdt"]
    with pytest.raises(ValueError, match="does not have: \\['SAC \\+ HER: hdt'\\]"):
        names("--only", "SAC + HER: hdt")
    assert names("--goal-conditions", "--no-untrained", "--high-levels", "a", "b") == [
        "raw", "a", "a + bonus", "b", "b + bonus", "SAC + HER: real goal", "SAC + HER: a",
        "SAC + HER: b"]


def test_the_early_column_reads_the_evaluation_nearest_a_third_of_the_budget():
    from hdt_agent.zoo.wrapper_study import _at

    curve = np.array([[25_000, 1.0, 0.1], [50_000, 2.0, 0.2], [75_000, 3.0, 0.3],
                      [100_000, 4.0, 0.4]])
    np.testing.assert_array_equal(_at(curve, 100_000 // 3), curve[0])
    np.testing.assert_array_equal(_at(curve, 300_000 // 3), curve[3])
    np.testing.assert_array_equal(_at(curve, 60_000), curve[1])
