"""Many runs: a grid of them trained in processes of this machine, or shared by workers.

:func:`train_runs` trains a grid here, ``jobs`` runs at a time, each in its own process.
:func:`work_grid` shares one through an Optuna storage (``zoo benchmark --storage URL
--worker``): the grid's runs become trials queued in one study, and every worker claims waiting
runs until none is left. A worker that dies leaves its trial without heartbeats; after the grace
period (twice ``--heartbeat``) another worker fails it and queues it again, and the run resumes
from its latest checkpoint exactly as if it had never stopped
(:func:`~hdt_agent.zoo.runs.train_run`).
Either way a run's result depends on its seed, its machine and its thread count alone, not on
which process or order ran it.
"""

from __future__ import annotations

import functools
import json
import multiprocessing
import os
import socket
import threading
import time
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path
from typing import Any

import numpy as np
import torch
from hdt_agent.zoo.identity import RunSpec
from hdt_agent.zoo.progress import progress
from hdt_agent.zoo.runs import finished_result, run_dir, train_run
from hdt_agent.zoo.studies import create_or_check_study, open_storage, optuna_module

__all__ = ["usable_cores", "train_runs", "run_timings", "finished_results", "work_grid"]


def usable_cores() -> int:
    """The CPU cores this process may run on (its affinity), at least 1."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # no affinity on macOS and Windows
        return max(1, os.cpu_count() or 1)


def _start_job(threads: int, parent: int) -> None:
    """A job process's start: ``threads`` torch threads, since the jobs share the cores, and
    a watch that ends the job when ``parent`` (the process that started it) is killed."""
    torch.set_num_threads(threads)
    threading.Thread(target=_exit_with_parent, args=(parent,), daemon=True).start()


def _exit_with_parent(parent: int) -> None:
    # A killed parent (SIGTERM, SIGKILL) cannot stop its pool: without this its jobs would
    # train on, orphaned, and write into run folders a rerun then shares.
    while os.getppid() == parent:
        time.sleep(1.0)
    os._exit(1)


def _run_label(spec: RunSpec) -> str:
    return f"{spec.algo} on {spec.dataset}, seed {spec.seed}"


def _print_evaluation(label: str, record: dict[str, Any]) -> None:
    print(f"{label}: step {record['step']}, return {np.mean(record['returns']):.2f}",
          flush=True)


def _train_job(spec: RunSpec, root: str, overwrite: bool) -> dict[str, Any]:
    return train_run(spec, root=root, progress_bar=False, overwrite=overwrite,
                     on_evaluation=functools.partial(_print_evaluation, _run_label(spec)))


def train_runs(specs: Sequence[RunSpec], root: str | Path = "logs", jobs: int = 1,
               overwrite: bool = False) -> list[dict[str, Any]]:
    """:func:`train_run` on every run of ``specs``, ``jobs`` at a time.

    With ``jobs > 1`` each run trains in a process of its own with ``cores // jobs`` torch
    threads (at least one, at most this process's own, e.g. ``OMP_NUM_THREADS``) and prints its
    evaluations instead of a progress bar; the first run that fails stops the runs not yet
    started. Small models use one thread each better than two (``benchmarks/README.md``), and
    a run's result depends on its seed, its machine and its thread count alone, not on which
    process or order ran it.

    :param specs: the runs.
    :param root: the logs folder.
    :param jobs: how many runs train at once.
    :param overwrite: as for :func:`train_run`.
    :return: the results, in the order of ``specs``.
    :raises RunIdentityError: as :func:`train_run`, for the first such run.
    """
    if not (isinstance(jobs, int) and jobs >= 1):
        raise ValueError(f"jobs must be an integer >= 1, got {jobs!r}")
    jobs = min(jobs, len(specs))
    if jobs <= 1:
        results = []
        for spec in (bar := progress(specs, desc="runs", unit="run")):
            bar.write(_run_label(spec))
            results.append(train_run(spec, root=root, overwrite=overwrite))
        return results
    # cores / jobs each, and never more than this process may use (OMP_NUM_THREADS).
    threads = max(1, min(torch.get_num_threads(), usable_cores() // jobs))
    print(f"{len(specs)} runs, {jobs} at a time, {threads} torch thread(s) each", flush=True)
    # spawn: torch and fork do not mix.
    with ProcessPoolExecutor(jobs, mp_context=multiprocessing.get_context("spawn"),
                             initializer=_start_job, initargs=(threads, os.getpid())) as pool:
        futures = {pool.submit(_train_job, spec, str(root), overwrite): spec for spec in specs}
        for future in as_completed(futures):
            if future.exception() is not None:
                pool.shutdown(cancel_futures=True)
            result = future.result()
            print(f"finished {_run_label(futures[future])}: best "
                  f"{result['best_return']:.2f}, final {result['final_return']:.2f}", flush=True)
        return [future.result() for future in futures]


def run_timings(specs: Sequence[RunSpec], root: str | Path) -> dict[str, float]:
    """The wall seconds of each phase (``timings.json``), summed over the runs that have them."""
    total: dict[str, float] = {}
    for spec in specs:
        path = run_dir(root, spec.algo, spec.dataset, spec.seed) / "timings.json"
        if path.exists():
            for phase, seconds in json.loads(path.read_text()).items():
                total[phase] = total.get(phase, 0.0) + seconds
    return total


def _grid(runs: Sequence[RunSpec]) -> list[list[Any]]:
    return [[r.algo, r.dataset, r.seed, r.total_steps, r.eval_freq, r.eval_episodes]
            for r in runs]


def finished_results(runs: Sequence[RunSpec], root: str | Path) -> list[dict[str, Any]]:
    """The results of the runs of ``runs`` that have finished under ``root`` with the identity
    each asks for (a finished run of another budget or config is not one of them)."""
    return [result for spec in runs if (result := finished_result(spec, root)) is not None]


def work_grid(runs: Sequence[RunSpec], storage: str, study_name: str = "benchmark",
              root: str | Path = "logs", heartbeat: int = 60, progress_bar: bool = False,
              wait: float | None = None, overwrite: bool = False) -> list[dict[str, Any]]:
    """Work a benchmark grid shared through ``storage`` until every run is done.

    The first worker queues the grid's runs; every worker claims waiting runs one at a time;
    while runs are claimed but none waits, it waits (a dead worker's run comes back after the
    grace period). Workers must be started with the same grid.

    :param runs: the grid.
    :param storage: Optuna storage (see :func:`open_storage`).
    :param study_name: the study holding the queue.
    :param root: the logs folder, shared by all workers.
    :param heartbeat: seconds between heartbeats.
    :param progress_bar: show a progress bar per run.
    :param wait: seconds between looks at the queue while runs are claimed (default:
        ``heartbeat``).
    :param overwrite: discard a run of another identity in a run's folder (see
        :func:`~hdt_agent.zoo.runs.train_run`) instead of stopping.
    :return: the results of the grid's finished runs.
    :raises ~hdt_agent.zoo.studies.StorageError: when the storage cannot be opened or its
        queue holds another grid.
    :raises RunIdentityError: (a ``ValueError``) when a run's folder holds a run of another
        identity and ``overwrite`` is off: the worker never counts it as done.
    """
    optuna = optuna_module()
    state = optuna.trial.TrialState
    study = create_or_check_study(open_storage(storage, heartbeat), study_name,
                                  {"grid": _grid(runs)},
                                  "grid (--algos, --datasets, --seeds, --steps)")
    for index in range(len(runs)):
        # Workers starting together may both queue a run; the claim below drops the copy.
        study.enqueue_trial({"run": index}, user_attrs={"queued": True}, skip_if_exists=True)

    def objective(trial: Any) -> float:
        index = trial.suggest_categorical("run", list(range(len(runs))))
        # A queued trial's run is in its fixed params from the moment it is claimed (its
        # params only once its objective has asked for them).
        claims = [t for t in study.get_trials(deepcopy=False, states=(state.RUNNING,
                                                                      state.COMPLETE))
                  if (t.system_attrs.get("fixed_params") or t.params).get("run") == index
                  and t.number != trial.number]
        taken = [t for t in claims if t.state == state.COMPLETE or t.number < trial.number]
        if not trial.user_attrs.get("queued") or taken:  # not from the queue, or a copy
            trial.set_user_attr("skipped", True)
            raise optuna.TrialPruned("nothing to claim")
        spec = runs[index]
        trial.set_user_attr("run", str(run_dir(root, spec.algo, spec.dataset, spec.seed)))
        trial.set_user_attr("worker", f"{socket.gethostname()}:{os.getpid()}")
        return train_run(spec, root=root, progress_bar=progress_bar,
                         overwrite=overwrite)["best_return"]

    while True:
        optuna.storages.fail_stale_trials(study)
        trials = study.get_trials(deepcopy=False)
        if any(t.state == state.WAITING for t in trials):
            study.optimize(objective, n_trials=1)
        elif any(t.state == state.RUNNING for t in trials):
            time.sleep(heartbeat if wait is None else wait)
        else:
            break
    return finished_results(runs, root)
