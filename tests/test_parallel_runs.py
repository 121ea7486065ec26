"""Benchmark runs trained several at a time, each in its own process, give the results of the
same runs trained one after another with the same thread count."""

import dataclasses
import json

import pytest
import torch
from hdt_agent.zoo.benchmark import RunIdentityError, RunSpec, run_dir, train_runs, usable_cores

DATASET = "test/pointmaze/umaze-v0"


def test_parallel_jobs_give_the_results_of_one_run_at_a_time(umaze_dataset, tmp_path, capfd):
    specs = [RunSpec(algo, DATASET, seed=seed, total_steps=4, eval_freq=2, eval_episodes=2,
                     n_envs=2) for algo, seed in (("bc", 0), ("dt", 1), ("hdt", 2))]
    threads = torch.get_num_threads()
    torch.set_num_threads(max(1, min(threads, usable_cores() // 2)))  # each of 2 jobs
    try:
        alone = train_runs(specs, tmp_path / "alone", jobs=1)
    finally:
        torch.set_num_threads(threads)
    together = train_runs(specs, tmp_path / "together", jobs=2)
    assert [r["algo"] for r in together] == ["bc", "dt", "hdt"]
    assert together == alone
    for spec in specs:
        folder = run_dir(tmp_path / "together", spec.algo, spec.dataset, spec.seed)
        assert (folder / "final_model.zip").exists()
        assert json.loads((folder / "result.json").read_text()) == together[specs.index(spec)]
    out = capfd.readouterr().out
    assert "3 runs, 2 at a time" in out
    assert "dt on test/pointmaze/umaze-v0, seed 1: step 2, return" in out


def test_jobs_must_be_a_positive_integer(tmp_path):
    with pytest.raises(ValueError, match="jobs must be an integer >= 1"):
        train_runs([RunSpec("bc", DATASET, 0)], tmp_path, jobs=0)


def test_a_run_that_fails_in_a_job_raises_its_error(umaze_dataset, tmp_path):
    done = RunSpec("bc", DATASET, seed=0, total_steps=2, eval_freq=2, eval_episodes=2, n_envs=2)
    train_runs([done], tmp_path, jobs=1)
    changed = dataclasses.replace(done, eval_episodes=1)  # another identity in the same folder
    other = dataclasses.replace(done, seed=1)
    with pytest.raises(RunIdentityError, match="eval_episodes"):
        train_runs([changed, other], tmp_path, jobs=2)
