"""The benchmark runner: runs finish, resume from checkpoints, and are skipped when done."""

import json

import pytest
from hdt_agent.zoo.benchmark import ALGOS, RunSpec, evaluate_run, run_dir, summarize, train_run

DATASET = "test/pointmaze/umaze-v0"
TINY = dict(eval_episodes=2, n_envs=2)


@pytest.fixture(autouse=True)
def tiny_configs(monkeypatch):
    # The test dataset has no config entry: make every algorithm tiny through its overrides.
    small = {"batch_size": 8, "context_length": 4, "embed_dim": 16, "n_layers": 1,
             "warmup_steps": 1}
    for name, (cls, config, overrides) in list(ALGOS.items()):
        extra = {"hidden_size": 16, "batch_size": 8} if name == "bc" else small
        monkeypatch.setitem(ALGOS, name, (cls, config, {**overrides, **extra}))


def test_run_writes_everything_and_is_skipped_when_finished(umaze_dataset, tmp_path):
    spec = RunSpec("hdt", DATASET, seed=1, total_steps=6, eval_freq=3, **TINY)
    result = train_run(spec, root=tmp_path, progress_bar=False)
    folder = run_dir(tmp_path, "hdt", DATASET, 1)
    assert {p.name for p in folder.iterdir()} >= {
        "config.json", "progress.csv", "evaluations.jsonl", "checkpoints", "final_model.zip",
        "result.json", "timings.json"}
    seconds = json.loads((folder / "timings.json").read_text())
    assert set(seconds) == {"load", "setup", "train", "evaluate", "write"}
    assert min(seconds.values()) >= 0 and seconds["evaluate"] > 0
    assert [step for step, _ in result["curve"]] == [3, 6]
    assert result["steps"] == 6
    stamp = (folder / "final_model.zip").stat().st_mtime_ns
    again = train_run(spec, root=tmp_path, progress_bar=False)
    assert again == result
    assert (folder / "final_model.zip").stat().st_mtime_ns == stamp
    mean, _ = evaluate_run(folder, n_episodes=2, n_envs=2)
    assert mean == pytest.approx(result["final_return"])


def test_an_averaged_run_also_plays_its_trained_weights(umaze_dataset, tmp_path):
    """hdt-ema trains exactly as hdt: its trained weights' returns are hdt's own."""
    runs = {algo: train_run(RunSpec(algo, DATASET, seed=0, total_steps=4, eval_freq=2, **TINY),
                            root=tmp_path, progress_bar=False) for algo in ("hdt", "hdt-ema")}
    records = [json.loads(line) for line in
               (run_dir(tmp_path, "hdt-ema", DATASET, 0) / "evaluations.jsonl").open()]
    plain = [json.loads(line) for line in
             (run_dir(tmp_path, "hdt", DATASET, 0) / "evaluations.jsonl").open()]
    assert [r["returns_trained"] for r in records] == [r["returns"] for r in plain]
    assert runs["hdt-ema"]["final_return_trained"] == runs["hdt"]["final_return"]
    assert "returns_trained" not in plain[0] and "best_return_trained" not in runs["hdt"]
    table = summarize(list(runs.values()), tmp_path / "results", "cmd").read_text()
    (row,) = [line for line in table.splitlines() if "| hdt-ema (trained weights) |" in line]
    assert f"{runs['hdt']['best_return']:.2f} ± 0.00" in row


def test_interrupted_run_resumes_from_its_latest_checkpoint(umaze_dataset, tmp_path):
    first = RunSpec("dt", DATASET, seed=0, total_steps=4, eval_freq=2, **TINY)
    train_run(first, root=tmp_path, progress_bar=False)
    folder = run_dir(tmp_path, "dt", DATASET, 0)
    # An interruption after step 4 of a longer run: no result, no final model, and an
    # evaluation past the last checkpoint that must be dropped.
    (folder / "result.json").unlink()
    (folder / "final_model.zip").unlink()
    with (folder / "evaluations.jsonl").open("a") as file:
        file.write(json.dumps({"step": 5, "returns": [9.0], "lengths": [1]}) + "\n")
    longer = RunSpec("dt", DATASET, seed=0, total_steps=8, eval_freq=2, **TINY)
    result = train_run(longer, root=tmp_path, progress_bar=False)
    assert result["steps"] == 8
    assert [step for step, _ in result["curve"]] == [2, 4, 6, 8]


def test_summary_table_and_curves(umaze_dataset, tmp_path):
    results = [train_run(RunSpec(algo, DATASET, seed=s, total_steps=2, eval_freq=2, **TINY),
                         root=tmp_path, progress_bar=False)
               for algo in ("hdt", "bc") for s in (0, 1)]
    path = summarize(results, tmp_path / "results", "pytest")
    text = path.read_text()
    assert "| test/pointmaze/umaze-v0 | bc | 2 | 2 |" in text
    assert "| test/pointmaze/umaze-v0 | hdt | 2 | 2 |" in text
    assert (tmp_path / "results" / "curve_test_pointmaze_umaze-v0.png").stat().st_size > 1000


def test_paper_shaped_tables_put_ours_beside_the_papers(tmp_path):
    def result(algo, dataset, best, seed):
        return {"algo": algo, "dataset": dataset, "seed": seed, "steps": 10, "best_return": best,
                "best_step": 10, "final_return": best, "curve": [[10, best]]}

    hopper = "hdt/hopper/medium-v0"
    results = [result("hdt", hopper, 100.0, 0), result("hdt", hopper, 300.0, 1),
               result("dt", hopper, 50.0, 0), result("dt-noreturn", hopper, 7.0, 0),
               result("bc", "other/set-v0", 1.0, 0)]
    text = summarize(results, tmp_path, "pytest").read_text()
    assert ("| hdt/hopper/medium-v0 | Hopper medium | 200.0 ± 100.0 (2) [3071] | "
            "50.0 ± 0.0 (1) [2557] | - [1969] |") in text
    assert ("| hdt/hopper/medium-v0 | Hopper medium | 50.0 ± 0.0 (1) [2557] | - [2303] | "
            "- [2036] | 7.0 ± 0.0 (1) [300] |") in text
    assert "Table 2" not in text  # only one of its algorithms ran
    assert "other/set-v0 | -" not in text  # a dataset with one algorithm gets no comparison


def test_unknown_algorithm():
    with pytest.raises(KeyError, match="unknown algorithm 'gpt'"):
        train_run(RunSpec("gpt", DATASET))


def test_diagnose_reports_reliance_timesteps_and_oracle_returns(tmp_path, capsys):
    from hdt_agent.zoo.cli import main as zoo_main
    from hdt_agent.zoo.datasets import dataset_exists, make_dataset
    from hdt_agent.zoo.diagnose import diagnose_run

    dataset_id = "hdt/pointmaze/umaze-v0"  # D4RL-style: the maze oracles apply
    if not dataset_exists(dataset_id):
        make_dataset(dataset_id, steps=2000)
    train_run(RunSpec("hdt", dataset_id, seed=0, total_steps=4, eval_freq=4, eval_episodes=1,
                      n_envs=1), root=tmp_path, progress_bar=False)
    folder = run_dir(tmp_path, "hdt", dataset_id, 0)
    report = diagnose_run(folder, episodes=2, n_windows=32, n_envs=2)
    assert set(report["reliance"]) == {"high_level", "low_level"}
    assert {"copycat", "shuffled:subgoal", "shuffled:state"} <= set(report["reliance"]["low_level"])
    assert report["timesteps"]["episode_length"] == 300
    assert set(report["returns"]) == {"agent", "oracle:goal", "oracle:next-cell"}
    assert json.loads((folder / "diagnose.json").read_text()) == report
    for picture in ("rollout", "rollout_oracle-goal", "rollout_oracle-next-cell"):
        assert (folder / f"{picture}.png").stat().st_size > 10_000
    zoo_main(["diagnose", str(folder), "--episodes", "1", "--windows", "16"])
    printed = capsys.readouterr().out
    assert "low_level: loss" in printed and "oracle:goal" in printed and "copycat" in printed


def test_maze_oracles_point_at_the_goal_and_along_the_shortest_path():
    import gymnasium as gym
    import numpy as np
    from hdt_agent.zoo.datasets.pointmaze import MazeExpert
    from hdt_agent.zoo.diagnose import maze_oracles
    from hdt_agent.zoo.envs import d4rl_env_id

    env = gym.make(d4rl_env_id("medium"))
    base = env.unwrapped
    oracles = maze_oracles(env)
    np.testing.assert_allclose(oracles["goal"](np.zeros(4)), np.r_[base.target, 0, 0])
    expert = MazeExpert(base)
    goal_cell = expert._cell(base.target)
    for cell in base.free_cells:
        centre = base.maze.cell_rowcol_to_xy(cell)
        point = oracles["next-cell"](np.r_[centre, 0.0, 0.0])
        assert point[2:].tolist() == [0.0, 0.0]
        if tuple(cell) == goal_cell:
            np.testing.assert_allclose(point[:2], base.target)
        else:  # a neighbouring cell's centre
            assert np.abs(point[:2] - centre).sum() == pytest.approx(1.0)


def test_diagnose_needs_a_trained_run(tmp_path):
    from hdt_agent.zoo.diagnose import diagnose_run

    with pytest.raises(FileNotFoundError, match="no final_model.zip: train it first"):
        diagnose_run(tmp_path)
