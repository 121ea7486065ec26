"""Benchmark runs trained several at a time, each in its own process, give the results of the
same runs trained one after another with the same thread count."""

import dataclasses
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch
from hdt_agent.zoo.grid import train_runs, usable_cores
from hdt_agent.zoo.identity import RunIdentityError, RunSpec
from hdt_agent.zoo.runs import run_dir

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
    # Everything but the wall seconds is a function of the seed.
    assert all(r.pop("train_seconds") > 0 for r in [*together, *alone])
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


JOB_SCRIPT = """
import os, sys, time
from concurrent.futures import ProcessPoolExecutor
import multiprocessing
from hdt_agent.zoo.grid import _start_job

def work(path):
    with open(path, "w") as file:
        file.write(str(os.getpid()))
    time.sleep(120)

if __name__ == "__main__":
    with ProcessPoolExecutor(1, mp_context=multiprocessing.get_context("spawn"),
                             initializer=_start_job, initargs=(1, os.getpid())) as pool:
        pool.submit(work, sys.argv[1]).result()
"""


def test_a_job_ends_when_the_process_that_started_it_is_killed(tmp_path):
    script, pid_file = tmp_path / "parent.py", tmp_path / "job.pid"
    script.write_text(JOB_SCRIPT)
    parent = subprocess.Popen([sys.executable, str(script), str(pid_file)])
    deadline = time.monotonic() + 60
    while not pid_file.exists() or not pid_file.read_text():
        assert time.monotonic() < deadline and parent.poll() is None
        time.sleep(0.1)
    job = int(pid_file.read_text())
    parent.kill()  # SIGKILL: no handler of the parent's runs
    parent.wait()
    deadline = time.monotonic() + 10
    while _alive(job):
        assert time.monotonic() < deadline, "the job outlived its parent by 10 s"
        time.sleep(0.1)


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    # A zombie has ended; only its parent (here init) has not reaped it yet.
    state = Path(f"/proc/{pid}/stat")
    return not (state.exists() and state.read_text().split()[2] == "Z")
