"""The benchmark runner: runs finish, resume from checkpoints, and are skipped when done."""

import dataclasses
import json
import os
import re
import shutil
import subprocess
import sys

import pytest
from hdt_agent.zoo.__main__ import main as zoo_main
from hdt_agent.zoo.agents import BCConfig, DTConfig
from hdt_agent.zoo.evaluation import read_evaluations
from hdt_agent.zoo.identity import RunIdentityError, RunSpec, unnamed_defaults
from hdt_agent.zoo.peers import PeerAgent
from hdt_agent.zoo.records import collect_results
from hdt_agent.zoo.report import summarize, swing
from hdt_agent.zoo.runs import evaluate_run, finished_result, relabel_run, run_dir, train_run
from hdt_agent.zoo.variants import ALGOS

from hdt_agent import HDTAgent, HDTConfig

DATASET = "test/pointmaze/umaze-v0"
TINY = dict(eval_episodes=2, n_envs=2)


@pytest.fixture(autouse=True)
def tiny_configs(monkeypatch):
    # The test dataset has no config entry: make every algorithm tiny through its overrides.
    small = {"batch_size": 8, "context_length": 4, "embed_dim": 16, "n_layers": 1,
             "warmup_steps": 1}
    for name, variant in list(ALGOS.items()):
        extra = ({"hidden_size": 16, "batch_size": 8} if name == "bc"
                 else {"hidden_sizes": [16], "batch_size": 8}
                 if issubclass(variant.agent_class, PeerAgent) else small)
        monkeypatch.setitem(ALGOS, name, dataclasses.replace(
            variant, overrides={**variant.overrides, **extra}))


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
    assert runs["hdt-ema"]["curve_trained"] == runs["hdt"]["curve"]
    assert "returns_trained" not in plain[0] and "best_return_trained" not in runs["hdt"]
    table = summarize(list(runs.values()), tmp_path / "results", "cmd").read_text()
    (row,) = [line for line in table.splitlines() if "| hdt-ema (trained weights) |" in line]
    assert f"{runs['hdt']['best_return']:.2f} ± 0.00" in row


class Interrupt(Exception):
    pass


def test_interrupted_run_resumes_from_its_latest_checkpoint(umaze_dataset, tmp_path):
    spec = RunSpec("dt", DATASET, seed=0, total_steps=8, eval_freq=2, **TINY)

    def stop_at_4(record):
        if record["step"] == 4:  # evaluated and logged, its checkpoint not yet written
            raise Interrupt

    with pytest.raises(Interrupt):
        train_run(spec, root=tmp_path, progress_bar=False, on_evaluation=stop_at_4)
    folder = run_dir(tmp_path, "dt", DATASET, 0)
    assert not (folder / "result.json").exists()
    assert [r["step"] for r in read_evaluations(folder / "evaluations.jsonl")] == [2, 4]
    result = train_run(spec, root=tmp_path, progress_bar=False)
    assert result["steps"] == 8
    # Resumed from the step-2 checkpoint: the evaluation past it was dropped and made again.
    assert [step for step, _ in result["curve"]] == [2, 4, 6, 8]
    # Its wall time covers steps 3-8 only, so the tables show none for it.
    assert json.loads((folder / "timings.json").read_text())["resumed_at"] == 2
    assert "train_seconds" not in result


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
    data = {"episodes": 4, "mean_length": 356.4, "mean_return": 1119.31}
    results = [{**result("hdt", hopper, 100.0, 0), "data": data}, result("hdt", hopper, 300.0, 1),
               result("dt", hopper, 50.0, 0), result("dt-noreturn", hopper, 7.0, 0),
               result("bc", "other/set-v0", 1.0, 0)]
    text = summarize(results, tmp_path, "pytest").read_text()
    assert ("| hdt/hopper/medium-v0 | Hopper medium | 356 / 1119.3 [457 / 1422] | "
            "200.0 ± 100.0 (2) [3071] | 50.0 ± 0.0 (1) [2557] | - [1969] |") in text
    assert ("| hdt/hopper/medium-v0 | Hopper medium | 50.0 ± 0.0 (1) [2557] | - [2303] | "
            "- [2036] | 7.0 ± 0.0 (1) [300] |") in text
    assert "Table 2" not in text  # only one of its algorithms ran
    assert "other/set-v0 | -" not in text  # a dataset with one algorithm gets no comparison


def test_unknown_algorithm(umaze_dataset):
    with pytest.raises(KeyError, match="unknown algorithm 'gpt'"):
        train_run(RunSpec("gpt", DATASET))


# hdt-high-rtg's high level reads returns, its low level none: the oracles still drive it.
@pytest.mark.parametrize("algo", ["hdt", "hdt-high-rtg"])
def test_diagnose_reports_reliance_timesteps_and_oracle_returns(tmp_path, capsys, algo):
    from hdt_agent.zoo.cli import main as zoo_main
    from hdt_agent.zoo.datasets import dataset_exists, make_dataset
    from hdt_agent.zoo.diagnose import diagnose_run

    dataset_id = "hdt/pointmaze/umaze-v0"  # D4RL-style: the maze oracles apply
    if not dataset_exists(dataset_id):
        make_dataset(dataset_id, steps=2000)
    train_run(RunSpec(algo, dataset_id, seed=0, total_steps=4, eval_freq=4, eval_episodes=1,
                      n_envs=1), root=tmp_path, progress_bar=False)
    folder = run_dir(tmp_path, algo, dataset_id, 0)
    report = diagnose_run(folder, episodes=2, n_windows=32, n_envs=2)
    assert set(report["reliance"]) == {"high_level", "low_level"}
    assert ("shuffled:rtg" in report["reliance"]["high_level"]) == (algo == "hdt-high-rtg")
    assert {"copycat", "shuffled:subgoal", "shuffled:state"} <= set(report["reliance"]["low_level"])
    assert report["timesteps"]["episode_length"] == 300
    assert set(report["returns"]) == {"agent", "oracle:goal", "oracle:next-cell"}
    assert json.loads((folder / "diagnose.json").read_text()) == report
    for picture in ("rollout", "rollout_oracle-goal", "rollout_oracle-next-cell"):
        assert (folder / f"{picture}.png").stat().st_size > 10_000
    zoo_main(["diagnose", str(folder), "--episodes", "1", "--windows", "16"])
    printed = capsys.readouterr().out
    assert "low_level: loss" in printed and "oracle:goal" in printed and "copycat" in printed


@pytest.mark.parametrize("algo", ["hdt", "hdt-ema"])
def test_level_swaps_pair_checkpoints_as_the_run_evaluated_them(umaze_dataset, tmp_path,
                                                                 capsys, algo):
    import torch
    from hdt_agent.zoo.cli import main as zoo_main
    from hdt_agent.zoo.diagnose import level_swaps

    from hdt_agent.diagnostics import transplant

    train_run(RunSpec(algo, DATASET, seed=0, total_steps=4, eval_freq=2, **TINY),
              root=tmp_path, progress_bar=False)
    folder = run_dir(tmp_path, algo, DATASET, 0)
    report = level_swaps(folder, [2, 4])
    # The unmixed pairs are the run's own evaluations at those steps, episode for episode.
    recorded = {r["step"]: sum(r["returns"]) / len(r["returns"])
                for r in read_evaluations(folder / "evaluations.jsonl")}
    assert report["returns"]["high 2, low 2"] == pytest.approx(recorded[2])
    assert report["returns"]["high 4, low 4"] == pytest.approx(recorded[4])
    assert len(report["returns"]) == 4
    assert json.loads((folder / "swap.json").read_text()) == report
    # A mixed pair holds the donor's high level (trained and averaged) and its own low level.
    early, late = (HDTAgent.load(folder / "checkpoints" / f"model_{s}_steps.zip")
                   for s in (2, 4))
    transplant(late, early, "high_level")
    agents = [(late.networks, early.networks)]
    if algo == "hdt-ema":
        agents.append((late.average.networks, early.average.networks))
    for mixed, donor in agents:
        for name, tensor in mixed["high_level"].state_dict().items():
            assert torch.equal(tensor, donor["high_level"].state_dict()[name])
    final = HDTAgent.load(folder / "checkpoints" / "model_4_steps.zip")
    assert all(torch.equal(t, final.networks["low_level"].state_dict()[n])
               for n, t in late.networks["low_level"].state_dict().items())
    assert not all(torch.equal(t, early.networks["low_level"].state_dict()[n])
                   for n, t in late.networks["low_level"].state_dict().items())
    zoo_main(["diagnose", str(folder), "--swap", "2", "4"])
    assert "high level (rows)" in capsys.readouterr().out
    with pytest.raises(SystemExit, match="no checkpoint at step 3"):
        zoo_main(["diagnose", str(folder), "--swap", "2", "3"])


def test_maze_oracles_point_at_the_goal_and_along_the_shortest_path():
    import gymnasium as gym
    import numpy as np
    from hdt_agent.zoo.diagnose import maze_oracles
    from hdt_agent.zoo.envs import d4rl_env_id
    from hdt_agent.zoo.experts.pointmaze import MazeExpert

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


def test_quickstart_makes_its_data_trains_and_plays_beside_random(tmp_path, monkeypatch,
                                                                   capsys):
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path / "minari"))  # made here
    zoo_main(["quickstart", "--steps", "20", "--dataset-steps", "2000", "--episodes", "2",
              "--out", str(tmp_path / "out")])
    out = capsys.readouterr().out
    assert "making hdt/pointmaze/umaze-goal-v0 (2,000 steps)" in out
    assert re.search(r"^  HDT     return \d\.\d\d ± \d\.\d\d   normalized score", out, re.M)
    assert re.search(r"^  random  return \d\.\d\d ± \d\.\d\d   normalized score", out, re.M)
    saved = HDTAgent.load(tmp_path / "out" / "hdt_umaze_goal.zip")
    assert saved.num_timesteps == 20


# ------------------------------------------------------------------ run identity (issue 30)


def test_a_changed_budget_never_returns_the_finished_run(umaze_dataset, tmp_path, capsys):
    train = ["train", "--algo", "bc", "--dataset", DATASET, "--seed", "0", "--root",
             str(tmp_path)]
    zoo_main([*train, "--steps", "4"])
    assert "(step 4)" in capsys.readouterr().out
    with pytest.raises(SystemExit, match=r"holds a run of another identity \(total_steps: 4 "
                                         r"there, 2 asked\).*--overwrite"):
        zoo_main([*train, "--steps", "2"])
    zoo_main([*train, "--steps", "2", "--overwrite"])
    assert "(step 2)" in capsys.readouterr().out
    config = json.loads((run_dir(tmp_path, "bc", DATASET, 0) / "config.json").read_text())
    assert config["total_steps"] == 2 and config["dataset_files"]


def test_a_config_edited_before_resuming_does_not_resume_the_old_checkpoint(
        umaze_dataset, tmp_path, monkeypatch):
    spec = RunSpec("dt", DATASET, seed=0, total_steps=6, eval_freq=2, **TINY)

    def stop_at_4(record):
        if record["step"] == 4:
            raise Interrupt

    with pytest.raises(Interrupt):
        train_run(spec, root=tmp_path, progress_bar=False, on_evaluation=stop_at_4)
    dt = ALGOS["dt"]
    monkeypatch.setitem(ALGOS, "dt", dataclasses.replace(
        dt, overrides={**dt.overrides, "learning_rate": 0.5}))
    with pytest.raises(RunIdentityError, match=r"learning_rate: 0\.0001 there, 0\.5 asked"):
        train_run(spec, root=tmp_path, progress_bar=False)
    result = train_run(spec, root=tmp_path, progress_bar=False, overwrite=True)
    folder = run_dir(tmp_path, "dt", DATASET, 0)
    # Trained afresh under the new config: no checkpoint of the old run survived.
    assert result["steps"] == 6
    assert json.loads((folder / "config.json").read_text())["hyperparameters"][
        "learning_rate"] == 0.5
    assert sorted(p.name for p in (folder / "checkpoints").iterdir()) == [
        "model_2_steps.zip", "model_4_steps.zip", "model_6_steps.zip"]


def test_a_folder_from_before_identities_is_judged_by_its_config(umaze_dataset, tmp_path):
    spec = RunSpec("bc", DATASET, seed=0, total_steps=2, eval_freq=2, **TINY)
    result = train_run(spec, root=tmp_path, progress_bar=False)
    path = run_dir(tmp_path, "bc", DATASET, 0) / "config.json"
    old = json.loads(path.read_text())
    del old["dataset_files"]  # as written before this change
    path.write_text(json.dumps(old))
    assert train_run(spec, root=tmp_path, progress_bar=False) == result
    with pytest.raises(RunIdentityError, match="eval_episodes: 2 there, 3 asked"):
        train_run(RunSpec("bc", DATASET, seed=0, total_steps=2, eval_freq=2, eval_episodes=3,
                          n_envs=2), root=tmp_path, progress_bar=False)


def test_a_changed_library_default_is_another_run(umaze_dataset, tmp_path, monkeypatch):
    """A run's identity names every config field, the ones no config file sets too, so a
    release that changes a default never hands back (or resumes) a run made under the old."""
    spec = RunSpec("hdt", DATASET, seed=0, total_steps=2, eval_freq=2, **TINY)
    result = train_run(spec, root=tmp_path, progress_bar=False)
    recorded = json.loads((run_dir(tmp_path, "hdt", DATASET, 0) / "config.json").read_text())
    assert {f.name for f in dataclasses.fields(HDTConfig)} <= set(recorded["hyperparameters"])

    @dataclasses.dataclass
    class NewDefaults(HDTConfig):  # a default no config file names
        past_subgoals: str = "remove"

    class NewHDT(HDTAgent):
        config_class = NewDefaults

    hdt = ALGOS["hdt"]
    monkeypatch.setitem(ALGOS, "hdt", dataclasses.replace(hdt, agent_class=NewHDT))
    assert finished_result(spec, tmp_path) is None
    with pytest.raises(RunIdentityError, match="past_subgoals: 'keep' there, 'remove' asked"):
        train_run(spec, root=tmp_path, progress_bar=False)
    monkeypatch.setitem(ALGOS, "hdt", hdt)
    assert finished_result(spec, tmp_path) == result


def test_a_record_that_names_only_its_config_files_ran_at_the_days_defaults(umaze_dataset,
                                                                           tmp_path):
    """Records made before identities named every field keep their identity: the fields they
    leave out are read at the defaults of their day (configs/unnamed_defaults.yml)."""
    spec = RunSpec("hdt", DATASET, seed=0, total_steps=2, eval_freq=2, **TINY)
    result = train_run(spec, root=tmp_path, progress_bar=False)
    path = run_dir(tmp_path, "hdt", DATASET, 0) / "config.json"
    config = json.loads(path.read_text())
    named = ALGOS["hdt"].hyperparameters(DATASET)  # what the config files and overrides give
    config["hyperparameters"] = {k: v for k, v in config["hyperparameters"].items()
                                 if k in named}
    assert len(config["hyperparameters"]) < len(dataclasses.fields(HDTConfig))
    path.write_text(json.dumps(config))
    assert finished_result(spec, tmp_path) == result
    assert collect_results([tmp_path])[0]["identity"] == result["identity"]
    # A field it leaves out that ran at another value than today's is a difference.
    config["hyperparameters"].pop("embed_dim")  # ran at 16 (the test's override), read as 128
    path.write_text(json.dumps(config))
    with pytest.raises(RunIdentityError, match="embed_dim: 128 there, 16 asked"):
        train_run(spec, root=tmp_path, progress_bar=False)


def test_the_unnamed_defaults_are_the_papers_and_cover_every_field():
    history = unnamed_defaults()
    assert history["hdt"] == dataclasses.asdict(HDTConfig.paper())
    for name, config_class in (("dt", DTConfig), ("bc", BCConfig)):
        assert set(history[name]) == {f.name for f in dataclasses.fields(config_class)}
        config_class(**history[name])  # valid values


def test_a_grid_worker_does_not_count_a_run_of_another_identity_as_done(umaze_dataset,
                                                                        tmp_path):
    from hdt_agent.zoo.grid import finished_results, work_grid

    train_run(RunSpec("bc", DATASET, seed=0, total_steps=2, eval_freq=2, **TINY),
              root=tmp_path, progress_bar=False)
    grid = [RunSpec("bc", DATASET, seed=0, total_steps=4, eval_freq=2, **TINY)]
    assert finished_results(grid, tmp_path) == []
    with pytest.raises(RunIdentityError, match="total_steps: 2 there, 4 asked"):
        work_grid(grid, str(tmp_path / "grid.db"), root=tmp_path, heartbeat=1, wait=0.1)
    assert finished_results(grid, tmp_path) == []


def test_a_summary_row_never_mixes_identities(umaze_dataset, tmp_path):
    runs = [train_run(RunSpec("bc", DATASET, seed=seed, total_steps=steps, eval_freq=2, **TINY),
                      root=tmp_path, progress_bar=False) for seed, steps in ((0, 2), (1, 4))]
    with pytest.raises(RunIdentityError, match="bc on test/pointmaze/umaze-v0 had different"):
        summarize(runs, tmp_path / "results", "pytest")
    same = train_run(RunSpec("bc", DATASET, seed=1, total_steps=2, eval_freq=2, **TINY),
                     root=tmp_path / "other", progress_bar=False)
    text = summarize([runs[0], same], tmp_path / "results", "pytest").read_text()
    assert f"| {runs[0]['identity']} |" in text and runs[0]["identity"] == same["identity"]


def test_relabelling_a_run_is_checked_against_the_variants_config(umaze_dataset, tmp_path,
                                                                  monkeypatch):
    spec = RunSpec("bc", DATASET, seed=0, total_steps=2, eval_freq=2, **TINY)
    result = train_run(spec, root=tmp_path, progress_bar=False)
    folder = run_dir(tmp_path, "bc", DATASET, 0)
    bc = ALGOS["bc"]
    monkeypatch.setitem(ALGOS, "bc-ema", dataclasses.replace(
        bc, overrides={**bc.overrides, "ema_decay": 0.999}))
    with pytest.raises(RunIdentityError, match="not a run of 'bc-ema': .*ema_decay"):
        relabel_run(folder, "bc-ema", tmp_path)
    monkeypatch.setitem(ALGOS, "bc-copy", ALGOS["bc"])  # a variant defined after the run
    target = relabel_run(folder, "bc-copy", tmp_path)
    assert target == run_dir(tmp_path, "bc-copy", DATASET, 0)
    again = train_run(RunSpec("bc-copy", DATASET, seed=0, total_steps=2, eval_freq=2, **TINY),
                      root=tmp_path, progress_bar=False)
    assert again["algo"] == "bc-copy" and again["curve"] == result["curve"]
    assert (target / "final_model.zip").read_bytes() == (folder / "final_model.zip").read_bytes()
    with pytest.raises(RunIdentityError, match="already holds a run"):
        relabel_run(folder, "bc-copy", tmp_path)


@pytest.mark.parametrize("argv, message", [
    (["train", "--algo", "bc", "--dataset", DATASET, "--steps", "-5"], "must be at least 1"),
    (["benchmark", "--eval-freq", "0"], "must be at least 1"),
    (["benchmark", "--eval-episodes", "x"], "'x' is not an integer"),
    (["tune", "--algo", "bc", "--dataset", DATASET, "--trials", "0"], "must be at least 1"),
])
def test_bad_numbers_are_one_line_usage_errors(argv, message, capsys):
    with pytest.raises(SystemExit) as stop:
        zoo_main(argv)
    assert stop.value.code == 2
    assert message in capsys.readouterr().err


def test_a_missing_run_folder_is_a_one_line_error(tmp_path):
    for command in ("eval", "diagnose"):
        with pytest.raises(SystemExit, match="holds no"):
            zoo_main([command, str(tmp_path / "nonexistent")])
    with pytest.raises(SystemExit, match="holds no finished run"):
        zoo_main(["relabel", str(tmp_path), "--as", "bc"])
    with pytest.raises(ValueError, match="total_steps must be at least 1"):
        train_run(RunSpec("bc", DATASET, total_steps=-5), root=tmp_path)


def test_run_records_remake_the_table_without_the_runs(umaze_dataset, tmp_path, capsys):
    # Two seeds trained by the benchmark command; their records (no models) alone remake its
    # table, and list the command that trained them.
    root, records = tmp_path / "runs", tmp_path / "records"
    argv = ["benchmark", "--algos", "bc", "--datasets", DATASET, "--seeds", "0", "1",
            "--steps", "2", "--eval-freq", "2", "--eval-episodes", "2", "--root", str(root),
            "--results", str(tmp_path / "first")]
    zoo_main(argv)
    trained = [line for line in (tmp_path / "first" / "RESULTS.md").read_text().splitlines()
               if line.startswith(f"| {DATASET} | bc |")]
    zoo_main(["summarize", str(root), "--records", str(records), "--results",
              str(tmp_path / "copied")])
    assert "2 run records copied" in capsys.readouterr().out
    assert {p.name for p in run_dir(records, "bc", DATASET, 0).iterdir()} == {
        "config.json", "result.json", "evaluations.jsonl", "timings.json"}
    recorded = json.loads((run_dir(records, "bc", DATASET, 0) / "result.json").read_text())
    assert recorded["data"]["episodes"] == 40 and recorded["reference_scores"] is None
    shutil.rmtree(root)
    zoo_main(["summarize", str(records), "--results", str(tmp_path / "again")])
    text = (tmp_path / "again" / "RESULTS.md").read_text()
    assert [line for line in text.splitlines() if line.startswith(f"| {DATASET} | bc |")] == trained
    assert f"- `python -m hdt_agent.zoo {' '.join(argv)}`" in text
    assert "Produced by `python -m hdt_agent.zoo summarize" in text
    # Filters, and a records folder is never overwritten by another identity's run.
    with pytest.raises(SystemExit, match="no finished runs"):
        zoo_main(["summarize", str(records), "--algos", "dt", "--results", str(tmp_path / "x")])
    train_run(RunSpec("bc", DATASET, seed=0, total_steps=4, eval_freq=2, **TINY),
              root=tmp_path / "longer", progress_bar=False)
    with pytest.raises(SystemExit, match="another identity.*total_steps: 2 there, 4"):
        zoo_main(["summarize", str(tmp_path / "longer"), "--records", str(records),
                  "--results", str(tmp_path / "x")])


def test_normalised_scores_come_from_the_recorded_references(tmp_path):
    runs = [{"algo": "bc", "dataset": "nowhere/set-v0", "seed": seed, "steps": 10,
             "best_return": best, "best_step": 10, "final_return": best / 2,
             "curve": [[5, best], [10, best / 2]], "reference_scores": [-100.0, 300.0]}
            for seed, best in ((0, 100.0), (1, 300.0))]
    text = summarize(runs, tmp_path, "pytest").read_text()
    # (100 + 100) / 400 = 0.5 and (300 + 100) / 400 = 1.0; finals (50, 150): 0.375, 0.625.
    # Swing: the curves fall by 50 and 150, so the row's is 100.
    assert "| 200.00 ± 100.00 | 100.00 ± 50.00 | 100.0 | 0.75 ± 0.25 | 0.50 ± 0.12 |" in text
    del runs[0]["reference_scores"]  # and where one has none, and no dataset: no score
    assert "| - | - |" in summarize(runs, tmp_path, "pytest").read_text()


def test_swing_is_the_mean_change_between_evaluations(tmp_path):
    # From step 2 on (half of 4): 30, 20, 20, so changes of 10 and 0; the climb from 10 to 30
    # at the start does not count.
    assert swing([[1, 10.0], [2, 30.0], [3, 20.0], [4, 20.0]]) == pytest.approx(5.0)
    assert swing([[2, 10.0], [4, 30.0]]) == pytest.approx(20.0)
    assert swing([[1, 10.0], [4, 30.0]]) == 0.0  # one evaluation in the second half
    # A weight-averaged run's trained-weights row swings as its own curve does, and a run
    # recorded before curve_trained shows none.
    run = {"algo": "dt", "dataset": "nowhere/set-v0", "seed": 0, "steps": 2, "best_return": 5.0,
           "best_step": 2, "final_return": 5.0, "curve": [[1, 4.0], [2, 5.0]],
           "best_return_trained": 9.0, "final_return_trained": 1.0,
           "curve_trained": [[1, 9.0], [2, 1.0]]}
    text = summarize([run], tmp_path, "pytest").read_text()
    assert "| nowhere/set-v0 | dt | 1 | 2 | 5.00 ± 0.00 | 5.00 ± 0.00 | 1.0 |" in text
    trained = "| nowhere/set-v0 | dt (trained weights) | 1 | 2 | 9.00 ± 0.00 | 1.00 ± 0.00 |"
    assert f"{trained} 8.0 |" in text
    del run["curve_trained"]
    assert f"{trained} - |" in summarize([run], tmp_path, "pytest").read_text()


def test_runs_leave_nothing_in_the_temp_folder(umaze_dataset, tmp_path):
    # A benchmark of two algorithms with evaluations (a maze env per episode), an agent's own
    # learn without a logger and a tune trial, in a fresh process whose temp folder is empty:
    # gymnasium-robotics' maze XML files and SB3's empty SB3-<time> folders used to stay
    # (issue 27).
    temp = tmp_path / "temp"
    temp.mkdir()
    code = f"""
import dataclasses
import minari
from hdt_agent import HDTAgent
from hdt_agent.zoo.__main__ import main
from hdt_agent.zoo.variants import ALGOS
small = dict(batch_size=8, context_length=4, embed_dim=16, n_layers=1, warmup_steps=1)
for name, extra in (("hdt", small), ("bc", dict(hidden_size=16, batch_size=8))):
    ALGOS[name] = dataclasses.replace(ALGOS[name],
                                      overrides={{**ALGOS[name].overrides, **extra}})
main(["benchmark", "--algos", "hdt", "bc", "--datasets", "{DATASET}", "--steps", "2",
      "--eval-freq", "2", "--eval-episodes", "2", "--root", r"{tmp_path / 'runs'}",
      "--results", r"{tmp_path / 'results'}"])
HDTAgent(minari.load_dataset("{DATASET}"), **small).learn(2)
from hdt_agent.zoo.tune import tune
tune("bc", "{DATASET}", 1, budget=2, storage=r"{tmp_path / 'study.db'}",
     root=r"{tmp_path / 'tune'}", eval_freq=2, eval_episodes=1)
"""
    subprocess.run([sys.executable, "-c", code], check=True, capture_output=True,
                   env={**os.environ, "TMPDIR": str(temp), "OMP_NUM_THREADS": "1"})
    assert (tmp_path / "results" / "RESULTS.md").exists()
    # torch's own compile cache (torchinductor_USER) is torch's to keep, as pip's is pip's.
    assert [p.name for p in temp.iterdir() if not p.name.startswith("torchinductor_")] == []


def test_a_table_lists_only_the_commands_that_trained_its_runs():
    from hdt_agent.zoo.records import commands_that_trained

    commands = [
        "python -m hdt_agent.zoo benchmark --algos hdt dt --datasets pointmaze-umaze --seeds 0",
        "python -m hdt_agent.zoo benchmark --algos iql cql --datasets pointmaze-umaze --jobs 2",
        "python -m hdt_agent.zoo benchmark --algos hdt --datasets hopper-medium --seeds 0 1",
        "python -m hdt_agent.zoo train --algo bc --dataset hdt/pointmaze/umaze-v0",
    ]
    results = [{"algo": "hdt", "dataset": "hdt/pointmaze/umaze-v0"},
               {"algo": "bc", "dataset": "hdt/pointmaze/umaze-v0"}]
    # The peers' command trained none of these runs; Hopper's trained another dataset's; a
    # command that names no --algos (train's --algo) is kept, as it cannot be told apart.
    assert commands_that_trained(commands, results) == [commands[0], commands[3]]
