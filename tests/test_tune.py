"""Tuning with Optuna and benchmark grids shared by worker processes: real studies in real
SQLite files and on a real PostgreSQL server (the ``new_storage`` fixture), real processes, a
worker killed with SIGKILL."""

import dataclasses
import json
import multiprocessing
import os
import signal
import subprocess
import sys
import time
import zipfile
from pathlib import Path

import optuna
import pytest
import yaml
from hdt_agent.zoo.config import load_hyperparameters, merge_hyperparameters
from hdt_agent.zoo.runs import run_dir
from hdt_agent.zoo.studies import open_storage
from hdt_agent.zoo.tune import (
    export_study,
    load_search_space,
    objective_value,
    tune,
    write_tuned,
)
from hdt_agent.zoo.variants import ALGOS

from hdt_agent import HDTAgent, HDTConfig

DATASET = "test/pointmaze/umaze-v0"
TINY = {"batch_size": 8, "context_length": 4, "embed_dim": 16, "n_layers": 1, "warmup_steps": 1}


@pytest.fixture(autouse=True)
def tiny_configs(tmp_path, monkeypatch):
    """A configs folder (HDT_ZOO_CONFIGS, inherited by the workers) of models small enough for
    a run in seconds, with HDT searched over two hyper-parameters and, on DATASET only, one
    field of a dict option."""
    folder = tmp_path / "configs"
    (folder / "search").mkdir(parents=True)
    (folder / "hdt.yml").write_text(yaml.safe_dump({"default": TINY, DATASET: {
        "subgoal_method": "reward_rate_hindsight", "subgoal_options": {"fallback": 25}}}))
    (folder / "bc.yml").write_text(yaml.safe_dump({"default": {"hidden_size": 16,
                                                               "batch_size": 8}}))
    (folder / "search" / "hdt.yml").write_text(yaml.safe_dump({
        "learning_rate": {"type": "float", "low": 1e-4, "high": 1e-2, "log": True},
        "dropout": {"type": "categorical", "choices": [0.0, 0.1]},
        "datasets": {DATASET: {"subgoal_options.fallback": {"type": "categorical",
                                                             "choices": [3, 5]}}}}))
    monkeypatch.setenv("HDT_ZOO_CONFIGS", str(folder))
    return folder


def zoo(*args):
    """``python -m hdt_agent.zoo ARGS`` in a new process (one torch thread)."""
    return subprocess.Popen([sys.executable, "-m", "hdt_agent.zoo", *args],
                            env={**os.environ, "OMP_NUM_THREADS": "1"},
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)


def finish(process, timeout=300):
    out, _ = process.communicate(timeout=timeout)
    assert process.returncode == 0, out
    return out


def test_search_spaces_of_the_zoo_are_valid(monkeypatch):
    assert "subgoal_options.fallback" in load_search_space("hdt", DATASET)
    assert "subgoal_options.fallback" not in load_search_space("hdt", "other/dataset-v0")
    monkeypatch.delenv("HDT_ZOO_CONFIGS")
    for name in ("hdt", "dt", "bc"):
        space = load_search_space(name)
        assert {"learning_rate", "batch_size", "dropout"} <= set(space)
    assert "subgoal_options.fallback" in load_search_space("hdt", "hdt/pointmaze/medium-v0")


def test_a_study_finishes_continues_and_its_best_config_loads(umaze_dataset, tmp_path):
    kwargs = dict(budget=4, storage=str(tmp_path / "study.db"), root=tmp_path, eval_freq=2,
                  eval_episodes=1, sampler="random", pruner="none")
    study = tune("hdt", DATASET, 3, **kwargs)
    done = study.get_trials(states=(optuna.trial.TrialState.COMPLETE,))
    assert len(done) == 3
    for trial in done:  # each trial is a normal zoo run; its value is the run's objective
        result = json.loads((tmp_path / trial.user_attrs["run"].split(str(tmp_path) + "/")[1]
                             / "result.json").read_text())
        assert trial.value == pytest.approx(objective_value(result))
        assert set(trial.intermediate_values) == {2, 4}
        used = json.loads((Path(trial.user_attrs["run"]) / "config.json").read_text())
        assert used["hyperparameters"]["subgoal_options"] == {
            "fallback": trial.params["subgoal_options.fallback"]}
    first = study.trials[0]  # the config's own values, where the space holds them
    assert first.user_attrs["source"] == "config"
    assert first.params["learning_rate"] == HDTConfig().learning_rate
    assert first.params["dropout"] == HDTConfig().dropout
    assert first.params["subgoal_options.fallback"] in (3, 5)  # 25 lies outside: drawn
    assert len(tune("hdt", DATASET, 3, **kwargs).trials) == 3  # already there: nothing to do
    assert len(tune("hdt", DATASET, 4, **kwargs).trials) == 4  # continues the same study

    path = write_tuned(study, "hdt", DATASET, "python -m hdt_agent.zoo tune ...")
    assert path == tmp_path / "configs" / "tuned" / "hdt.yml"
    best = study.best_trial
    loaded = load_hyperparameters("hdt", DATASET)
    assert loaded["learning_rate"] == best.params["learning_rate"]
    assert loaded["subgoal_options"] == {"fallback": best.params["subgoal_options.fallback"]}
    assert path.read_text().count(f"best_trial: {best.number}") == 1
    agent = HDTAgent(umaze_dataset, **loaded)
    assert agent.config.learning_rate == best.params["learning_rate"]

    other = next(t for t in done if t.number != best.number)  # a cheaper one, say
    write_tuned(study, "hdt", DATASET, "python -m hdt_agent.zoo tune ...", trial=other.number)
    assert load_hyperparameters("hdt", DATASET)["learning_rate"] == other.params["learning_rate"]
    provenance = yaml.safe_load(path.read_text())[DATASET]["provenance"]
    assert (provenance["best_trial"], provenance["written_trial"]) == (best.number, other.number)
    with pytest.raises(ValueError, match="not complete"):
        write_tuned(study, "hdt", DATASET, "...", trial=99)

    exported = json.loads(export_study(study, tmp_path / "study.json").read_text())
    assert exported["user_attrs"]["budget"] == 4
    assert [t["number"] for t in exported["trials"]] == [t.number for t in study.trials]
    for record, trial in zip(exported["trials"], study.trials, strict=True):
        assert record["objective"] == trial.value and record["params"] == trial.params
        assert record["evaluations"] == {str(k): v for k, v in trial.intermediate_values.items()}
    assert exported["trials"][0]["source"] == "config"


def test_a_command_joining_a_study_does_not_replay_its_draws(umaze_dataset, tmp_path,
                                                            tiny_configs, new_storage):
    """A second ``tune`` on the same storage (another machine, say) seeds its sampler by the
    trials already there; with the first command's seed it would draw the same values."""
    (tiny_configs / "search" / "hdt.yml").write_text(yaml.safe_dump(
        {"learning_rate": {"type": "float", "low": 1e-4, "high": 1e-2, "log": True}}))
    kwargs = dict(budget=2, storage=new_storage(), root=tmp_path, eval_freq=2,
                  eval_episodes=1, sampler="random", pruner="none")
    first = tune("hdt", DATASET, 2, **kwargs).trials  # the config's values, then one draw
    joined = tune("hdt", DATASET, 3, **kwargs).trials
    assert [t.params for t in joined[:2]] == [t.params for t in first]
    assert joined[2].params["learning_rate"] != first[1].params["learning_rate"]


def test_a_pruned_trial_is_recorded_as_pruned_and_stops_its_run(umaze_dataset, tmp_path):
    study = tune("hdt", DATASET, 1, budget=6, storage=str(tmp_path / "s.db"), root=tmp_path,
                 eval_freq=2, eval_episodes=1, pruner=optuna.pruners.ThresholdPruner(lower=1e9))
    (trial,) = study.trials
    assert trial.state == optuna.trial.TrialState.PRUNED
    assert list(trial.intermediate_values) == [2]
    folder = tmp_path / trial.user_attrs["run"].split(str(tmp_path) + "/")[1]
    assert [json.loads(line)["step"] for line in (folder / "evaluations.jsonl").open()] == [2]
    assert not (folder / "result.json").exists()
    (record,) = json.loads(export_study(study, tmp_path / "s.json").read_text())["trials"]
    assert (record["state"], record["objective"]) == ("PRUNED", trial.intermediate_values[2])


def test_clear_errors_for_a_changed_study_and_a_storage_that_cannot_open(umaze_dataset,
                                                                        tmp_path):
    kwargs = dict(storage=str(tmp_path / "s.db"), root=tmp_path, eval_freq=2, eval_episodes=1)
    tune("hdt", DATASET, 1, budget=2, **kwargs)
    with pytest.raises(ValueError, match="another algorithm, dataset, budget, search space or "
                                         "held-out options"):
        tune("hdt", DATASET, 1, budget=4, **kwargs)
    with pytest.raises(ValueError, match="cannot open the Optuna storage"):
        open_storage("postgresql://nobody@127.0.0.1:1/none")
    (tmp_path / "a_file").write_text("")
    with pytest.raises((ValueError, OSError)):
        open_storage(tmp_path / "a_file" / "s.db")


def _open_at(path, barrier):
    barrier.wait()
    open_storage(path)


def test_workers_opening_a_new_storage_at_once_all_succeed(tmp_path):
    """They race to create the tables; the losers must not fail (seen with two workers)."""
    context = multiprocessing.get_context("spawn")
    barrier = context.Barrier(6)
    workers = [context.Process(target=_open_at, args=(tmp_path / "new.db", barrier))
               for _ in range(6)]
    for process in workers:
        process.start()
    for process in workers:
        process.join(120)
    assert [p.exitcode for p in workers] == [0] * 6


GRID = ["--algos", "hdt", "bc", "--datasets", DATASET, "--seeds", "0", "1", "--steps", "4",
        "--eval-freq", "2", "--eval-episodes", "1"]


def grid_trials(storage):
    study = optuna.load_study(study_name="benchmark", storage=open_storage(storage))
    return [t for t in study.get_trials() if not t.user_attrs.get("skipped")]


def test_two_workers_share_a_grid_and_run_each_run_once(umaze_dataset, tmp_path, new_storage):
    storage, root = new_storage(), tmp_path / "logs"
    # A long heartbeat: nobody is killed here, and on a loaded machine a 2-second one (a stale
    # trial after 4 s without a beat) could have a live worker's run queued again.
    common = [*GRID, "--storage", str(storage), "--root", str(root), "--results",
              str(tmp_path / "results"), "--heartbeat", "60"]
    workers = [zoo("benchmark", *common, "--worker") for _ in range(2)]
    outputs = [finish(w) for w in workers]
    trials = grid_trials(storage)
    assert sorted(t.params["run"] for t in trials) == [0, 1, 2, 3]
    assert all(t.state == optuna.trial.TrialState.COMPLETE for t in trials)
    for algo in ("hdt", "bc"):
        for seed in (0, 1):
            assert (run_dir(root, algo, DATASET, seed) / "result.json").exists()
    assert all("4 of 4 runs finished" in out for out in outputs)
    assert "| bc |" in (tmp_path / "results" / "RESULTS.md").read_text()
    # Another grid in the same storage is refused, naming what differs.
    other = zoo("benchmark", *common[:-6], "--seeds", "5", "--storage", str(storage), "--root",
                str(root), "--worker")
    out, _ = other.communicate(timeout=120)
    assert other.returncode != 0 and "another grid" in out


def test_a_killed_worker_loses_no_run_and_its_run_resumes_exactly(umaze_dataset, tmp_path,
                                                                  new_storage):
    grid = ["--algos", "hdt", "--datasets", DATASET, "--seeds", "0", "1", "--steps", "40",
            "--eval-freq", "10", "--eval-episodes", "1"]
    storage, root = new_storage(), tmp_path / "logs"
    shared = [*grid, "--storage", str(storage), "--root", str(root), "--heartbeat", "1",
              "--results", str(tmp_path / "results")]
    first = zoo("benchmark", *shared, "--worker")
    checkpoint = run_dir(root, "hdt", DATASET, 0) / "checkpoints" / "model_10_steps.zip"
    deadline = time.time() + 240
    while not checkpoint.exists() and first.poll() is None and time.time() < deadline:
        time.sleep(0.05)
    assert first.poll() is None, "the first worker finished before it could be killed"
    first.send_signal(signal.SIGKILL)
    first.wait()
    assert not (run_dir(root, "hdt", DATASET, 0) / "result.json").exists()
    finish(zoo("benchmark", *shared, "--worker"))

    trials = grid_trials(storage)
    states = {}
    for t in trials:
        states.setdefault(t.params["run"], []).append(t.state)
    assert states[0] == [optuna.trial.TrialState.FAIL, optuna.trial.TrialState.COMPLETE]
    assert states[1] == [optuna.trial.TrialState.COMPLETE]
    # The resumed run equals one that never stopped.
    alone = tmp_path / "alone"
    finish(zoo("benchmark", *grid, "--root", str(alone), "--results", str(alone / "results")))
    for seed in (0, 1):
        resumed = json.loads((run_dir(root, "hdt", DATASET, seed) / "result.json").read_text())
        reference = json.loads((run_dir(alone, "hdt", DATASET, seed) / "result.json").read_text())
        assert resumed == reference
        weights = [zipfile.ZipFile(run_dir(r, "hdt", DATASET, seed) / "final_model.zip").read(
            "model.safetensors") for r in (root, alone)]
        assert weights[0] == weights[1]


def test_dotted_keys_update_one_field_of_a_dict_option():
    base = {"subgoal_options": {"fallback": 25, "seed": 1}, "learning_rate": 1e-3}
    merged = merge_hyperparameters(base, {"subgoal_options.fallback": 50}, {"learning_rate": 1})
    assert merged == {"subgoal_options": {"fallback": 50, "seed": 1}, "learning_rate": 1}
    assert base["subgoal_options"]["fallback"] == 25  # the base is not changed
    assert merge_hyperparameters({}, {"a.b": 2}) == {"a": {"b": 2}}
    with pytest.raises(ValueError, match="not a dict of options"):
        merge_hyperparameters({"learning_rate": 1e-3}, {"learning_rate.x": 1})


def test_the_zoos_maze_entry_is_the_studys_best_trial_and_hand_picked_its_first(monkeypatch):
    """The maze entry of zoo/configs/hdt.yml holds the values of the Medium study's best trial,
    and ``hdt-hand-picked`` puts back exactly the entry that study started from (its trial 0,
    position sub-goals and all), as committed in zoo/results/tuning/study.json."""
    monkeypatch.delenv("HDT_ZOO_CONFIGS")
    trials = json.loads((Path(__file__).parents[1] / "zoo" / "results" / "tuning"
                         / "study.json").read_text())["trials"]
    best = max((t for t in trials if t["state"] == "COMPLETE"), key=lambda t: t["objective"])
    assert trials[0]["source"] == "config" and best["number"] == 3

    medium, large = "hdt/pointmaze/medium-v0", "hdt/pointmaze/large-v0"

    def config(algo, dataset=medium):
        return HDTConfig(**ALGOS[algo].hyperparameters(dataset))

    def before(dataset=medium):  # the mazes' entry the study ran on, as the variants pin it
        return merge_hyperparameters(load_hyperparameters("hdt", dataset),
                                     ALGOS["hdt-positions"].datasets[dataset])

    def as_trial(trial):
        return HDTConfig(**merge_hyperparameters(
            before(), {"subgoal_dims": [0, 1], "rest_dims": None}, trial["params"]))

    assert config("hdt-hand-picked") == as_trial(trials[0])
    assert config("hdt-positions") == as_trial(best) != config("hdt")
    assert config("hdt").rest_dims == [2, 3] and config("hdt").subgoal_dims is None
    # The entry of before: Large and UMaze label 25 steps ahead where no reward lies ahead,
    # Medium the final state; today Medium and Large share the goal-conditioned entry.
    assert before()["subgoal_options"] == {"fallback": "final"}
    assert HDTConfig(**before(large)) == config("hdt-h25") != HDTConfig(**before())
    assert config("hdt", large) == config("hdt") and config("hdt").goal_dims == [0, 1]


def test_the_zoos_hopper_entry_is_its_studys_best_trial_and_the_old_entry_its_first(
        monkeypatch):
    """Hopper's HDT entry holds the values of the best trial of the Hopper study committed in
    zoo/results/tuning/hopper/hdt-study.json, with the better-episode high level and the weight
    average of issue 48 on top (`hdt-top25-ema`, confirmed on held-out data); the entry the
    study ran on (its trial 0) is what the variants measured against it pin."""
    monkeypatch.delenv("HDT_ZOO_CONFIGS")
    trials = json.loads((Path(__file__).parents[1] / "zoo" / "results" / "tuning" / "hopper"
                         / "hdt-study.json").read_text())["trials"]
    best = max((t for t in trials if t["state"] == "COMPLETE"), key=lambda t: t["objective"])
    assert trials[0]["source"] == "config" and best["number"] == 3
    hopper = "hdt/hopper/medium-v0"
    pinned = merge_hyperparameters(load_hyperparameters("hdt", hopper),
                                   ALGOS["hdt-h5"].datasets[hopper])

    def as_trial(trial):
        return HDTConfig(**merge_hyperparameters(pinned, trial["params"]))

    assert HDTConfig(**ALGOS["hdt-hopper-1223"].hyperparameters(hopper)) == as_trial(best)
    assert HDTConfig(**ALGOS["hdt-trial3"].hyperparameters(hopper)) == as_trial(best)
    steady = {"high_level_top_share": 0.25, "ema_decay": 0.999}
    entry = HDTConfig(**ALGOS["hdt"].hyperparameters(hopper))
    assert entry == dataclasses.replace(as_trial(best), **steady)
    assert entry == HDTConfig(**ALGOS["hdt-top25-ema"].hyperparameters(hopper))
    assert HDTConfig(**pinned) == as_trial(trials[0]) != as_trial(best)
    assert HDTConfig(**ALGOS["hdt-h5"].hyperparameters(hopper)) == as_trial(
        {"params": {"subgoal_options.horizon": 5}})


def test_objective_value_reads_late_final_mean_and_best_off_the_curve():
    result = {"steps": 8, "curve": [[2, 1.0], [4, 5.0], [6, 2.0], [8, 3.0]]}
    assert objective_value(result) == objective_value(result, "late") == 2.5  # steps 6 and 8
    assert objective_value(result, "final") == 3.0
    assert objective_value(result, "mean") == 2.75
    assert objective_value(result, "best") == 5.0
    with pytest.raises(ValueError, match="objective must be one of"):
        objective_value(result, "median")


def test_a_held_out_study_scores_several_seeds_on_episodes_the_benchmark_never_plays(
        umaze_dataset, tmp_path):
    from hdt_agent.zoo.runs import evaluate_run

    kwargs = dict(budget=4, storage=str(tmp_path / "study.db"), root=tmp_path, eval_freq=2,
                  eval_episodes=3, pruner="none", sampler="random", seeds=[0, 1],
                  objective="final", eval_seed=500)
    study = tune("hdt", DATASET, 2, **kwargs)
    for trial in study.trials:
        finals = []
        for seed in (0, 1):
            folder = run_dir(trial.user_attrs["root"], "hdt", DATASET, seed)
            config = json.loads((folder / "config.json").read_text())
            assert config["eval_seed"] == 500 and config["spec"]["eval_seed"] == 500
            final = json.loads((folder / "result.json").read_text())["final_return"]
            # The final model on the episodes reset from 500 on is the recorded final return.
            assert evaluate_run(folder, n_episodes=3, seed=500, n_envs=3)[0] == \
                pytest.approx(final, abs=1e-6)
            finals.append(final)
        assert trial.value == pytest.approx(sum(finals) / 2)
        assert trial.user_attrs["scores"] == pytest.approx(finals)
    path = write_tuned(study, "hdt", DATASET, "tune ...", path=tmp_path / "tuned.yml")
    provenance = yaml.safe_load(path.read_text())[DATASET]["provenance"]
    assert provenance["objective_is"] == "return of the final evaluation"
    assert provenance["seeds"] == [0, 1] and provenance["eval_seed"] == 500
    # The study continues only with the options it was made with.
    with pytest.raises(Exception, match=r"held-out options \(eval_seed: \[500\] there, "
                                        r"\[None\] here\)"):
        tune("hdt", DATASET, 2, **{**kwargs, "eval_seed": None})
    # A benchmark run (no eval_seed) records what it always did.
    plain = tune("hdt", DATASET, 1, **{**kwargs, "storage": str(tmp_path / "plain.db"),
                                       "study_name": "plain", "seeds": None,
                                       "objective": "late", "eval_seed": None})
    folder = run_dir(plain.trials[0].user_attrs["root"], "hdt", DATASET, 0)
    config = json.loads((folder / "config.json").read_text())
    assert "eval_seed" not in config and "eval_seed" not in config["spec"]
    assert set(plain.user_attrs) == {"algo", "dataset", "budget", "seed", "search_space"}
