"""Hyper-parameter search, and benchmark grids shared by many workers, with Optuna (rl-zoo3's way).

``python -m hdt_agent.zoo tune``: an Optuna study over the search space of
``configs/search/<config>.yml``. Every trial is a normal zoo run under
``ROOT/STUDY/trial_N/`` (the layout of :mod:`hdt_agent.zoo.benchmark`: config, evaluations,
checkpoints); its evaluations go to Optuna as they come, so the pruner can stop a poor trial
early. The objective is the mean return of the evaluations in the second half of the run (the
best single evaluation would favour the runs that swing most). ``--write-config`` writes the
best trial into ``configs/tuned/<config>.yml``, which the zoo reads over the hand-written
entry, with its provenance (study, storage, trials, budget, objective).

``python -m hdt_agent.zoo benchmark ... --storage URL --worker``: the grid's runs become trials
queued in one study; every worker claims waiting runs until none is left, and the runs' folders
(``ROOT/ALGO/DATASET_seedN``) hold their checkpoints. A worker that dies leaves its trial
without heartbeats; after the grace period (twice ``--heartbeat``) another worker fails it and
queues it again, and the run resumes from its latest checkpoint, exactly as if it had never
stopped (:func:`hdt_agent.zoo.benchmark.train_run`). The tables are made from the runs that
finished.

Storages: a file path or ``sqlite:///PATH`` (the default, a file beside the logs: no server,
workers on one machine) or any SQLAlchemy URL Optuna takes, e.g.
``postgresql://user:password@host/db`` for workers on several machines. Workers on several
machines share the storage and the logs folder (e.g. on NFS); nothing else.
"""

from __future__ import annotations

import dataclasses
import json
import multiprocessing
import os
import socket
import time
import warnings
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from hdt_agent.zoo.benchmark import ALGOS, RunSpec, finished_result, run_dir, train_run
from hdt_agent.zoo.config import (
    config_dir,
    load_budget,
    merge_hyperparameters,
)

__all__ = ["load_search_space", "suggest", "config_values", "open_storage", "tune",
           "write_tuned", "objective_value", "work_grid", "finished_results"]

KINDS = {"float": {"low", "high", "log", "step"}, "int": {"low", "high", "log", "step"},
         "categorical": {"choices"}}


def _optuna():
    try:
        import optuna
    except ImportError:
        raise ImportError("tuning and shared benchmark queues need Optuna: pip install "
                          "'hdt-agent[tune]'") from None
    warnings.filterwarnings("ignore", category=optuna.exceptions.ExperimentalWarning)
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    return optuna


def load_search_space(config_name: str, dataset_id: str | None = None) -> dict[str, dict[str, Any]]:
    """The search space of ``configs/search/<config_name>.yml``, checked entry by entry.

    Entries at the top level hold for every dataset; those under ``datasets: {ID: {...}}`` are
    added for that dataset only (options that exist only there, e.g. the maze's sub-goal
    fallback horizon). A dotted name (``subgoal_options.fallback``) searches one field of a
    dict option.

    :raises FileNotFoundError: when the algorithm has no search space.
    :raises ValueError: naming an entry that is not a valid float, int or categorical range.
    """
    folder = config_dir() / "search"
    path = folder / f"{config_name}.yml"
    if not path.exists():
        known = sorted(p.stem for p in folder.glob("*.yml"))
        raise FileNotFoundError(f"no search space for {config_name!r} in {folder}; "
                                f"known: {known}")
    table = yaml.safe_load(path.read_text()) or {}
    per_dataset = table.pop("datasets", None) or {}
    if not isinstance(per_dataset, dict):
        raise ValueError(f"{path}: datasets must map dataset ids to entries, got {per_dataset!r}")
    space = {**table, **(per_dataset.get(dataset_id) or {})}
    for name, entry in space.items():
        kind = entry.get("type") if isinstance(entry, dict) else None
        if kind not in KINDS or set(entry) - {"type"} - KINDS[kind]:
            raise ValueError(f"{path}: {name} must be {{type: float|int, low, high[, log, step]}}"
                             f" or {{type: categorical, choices}}, got {entry!r}")
        if kind == "categorical" and not entry.get("choices"):
            raise ValueError(f"{path}: {name} has no choices")
        if kind != "categorical" and not entry.get("low", 0) < entry.get("high", 0):
            raise ValueError(f"{path}: {name} needs low < high, got {entry!r}")
    return space


def suggest(trial: Any, space: dict[str, dict[str, Any]]) -> dict[str, Any]:
    """The hyper-parameters an Optuna ``trial`` draws from ``space``."""
    params = {}
    for name, entry in space.items():
        if entry["type"] == "categorical":
            params[name] = trial.suggest_categorical(name, entry["choices"])
        else:
            method = trial.suggest_float if entry["type"] == "float" else trial.suggest_int
            options = {k: entry[k] for k in ("log", "step") if k in entry}
            params[name] = method(name, entry["low"], entry["high"], **options)
    return params


def config_values(space: dict[str, dict[str, Any]], table: dict[str, Any]) -> dict[str, Any]:
    """The values of the config ``table`` for the names of ``space`` that it holds within the
    searched range (dotted names read a field of a dict option): the study's first trial, so
    the tuned config has to beat the hand-picked one at the same budget."""
    values = {}
    for name, entry in space.items():
        option, dot, field = name.partition(".")
        value = (table.get(option) or {}).get(field) if dot else table.get(name)
        if entry["type"] == "categorical":
            inside = value in entry["choices"]
        else:
            inside = (isinstance(value, (int, float)) and not isinstance(value, bool)
                      and entry["low"] <= value <= entry["high"])
        if inside:
            values[name] = value
    return values


def open_storage(url: str | Path, heartbeat: int = 60) -> Any:
    """An Optuna RDB storage with heartbeats, whose stale trials are queued again.

    :param url: a file path (SQLite), ``sqlite:///PATH``, or another SQLAlchemy URL.
    :param heartbeat: seconds between a running trial's heartbeats; after twice that without
        one, the trial counts as dead.
    :raises ValueError: when the storage cannot be opened, with the reason.
    """
    optuna = _optuna()
    import sqlalchemy  # Optuna's own dependency for RDB storages

    url = str(url)
    if "://" not in url:
        Path(url).parent.mkdir(parents=True, exist_ok=True)
        url = f"sqlite:///{Path(url).resolve()}"
    # Several processes write one SQLite file: wait for its lock rather than fail at once.
    engine = {"connect_args": {"timeout": 60}} if url.startswith("sqlite") else {}
    error: Exception | None = None
    for attempt in range(5):
        try:
            return optuna.storages.RDBStorage(
                url, engine_kwargs=engine, heartbeat_interval=heartbeat,
                grace_period=2 * heartbeat,
                heartbeat_stale_trial_callback=optuna.storages.RetryHeartbeatStaleTrialCallback(
                    max_retry=3))
        except Exception as caught:  # SQLAlchemy raises many kinds: bad URL, driver, server
            error = caught
            # Workers opening a new storage together race to create its tables (a table or
            # version row that already exists): the losers find them made on a second look.
            if not isinstance(caught, sqlalchemy.exc.DBAPIError):
                break
            time.sleep(0.2 * (attempt + 1))
    raise ValueError(f"cannot open the Optuna storage {url!r}: "
                     f"{type(error).__name__}: {error}") from None


def _study(storage: Any, name: str, attrs: dict[str, Any], what: str, **create: Any) -> Any:
    """Create study ``name`` with ``attrs``, or load it and check it was made with the same."""
    optuna = _optuna()
    study = optuna.create_study(study_name=name, storage=storage, load_if_exists=True,
                                direction="maximize", **create)
    held = {k: study.user_attrs.get(k) for k in attrs}
    if all(v is None for v in held.values()):
        for key, value in attrs.items():
            study.set_user_attr(key, value)
    elif held != attrs:
        differ = [k for k in attrs if held[k] != attrs[k]]
        raise ValueError(f"study {name!r} in this storage was made with another {what} "
                         f"({', '.join(differ)}: {[held[k] for k in differ]} there, "
                         f"{[attrs[k] for k in differ]} here); use another --study-name")
    return study


def objective_value(result: dict[str, Any]) -> float:
    """A run's score for tuning: the mean return of its evaluations in the second half."""
    curve = result["curve"]
    late = [mean for step, mean in curve if step > result["steps"] / 2] or [curve[-1][1]]
    return float(np.mean(late))


def _tune_worker(settings: dict[str, Any], worker: int) -> None:
    optuna = _optuna()
    storage = open_storage(settings["storage"], settings["heartbeat"])
    algo, dataset, space = settings["algo"], settings["dataset"], settings["space"]
    pruner = settings["pruner"]
    if isinstance(pruner, str):
        # Only in the second half of a run, where the objective is measured: earlier
        # evaluations swing too much (a DT trial pruned at 6.1 after 1k steps had a twin, the
        # same parameters and seed, that went on to 57.3 after 3k steps).
        steps = settings["budget"] or load_budget(ALGOS[algo].config_name, dataset)["total_steps"]
        pruner = (optuna.pruners.MedianPruner(n_startup_trials=3, n_warmup_steps=steps // 2)
                  if pruner == "median" else optuna.pruners.NopPruner())
    study = optuna.load_study(study_name=settings["study_name"], storage=storage,
                              pruner=pruner)
    # Seeded by the trials already in the storage too, so that a worker joining a running
    # study (another machine, another `tune` command) does not replay the same suggestions.
    sampler_seed = int(np.random.SeedSequence(
        [settings["seed"], worker, len(study.trials)]).generate_state(1)[0])
    study.sampler = (optuna.samplers.TPESampler(seed=sampler_seed, n_startup_trials=5)
                     if settings["sampler"] == "tpe"
                     else optuna.samplers.RandomSampler(seed=sampler_seed))
    counted = (optuna.trial.TrialState.COMPLETE, optuna.trial.TrialState.PRUNED)

    def objective(trial: Any) -> float:
        params = suggest(trial, space)
        spec = RunSpec(algo, dataset, settings["seed"], total_steps=settings["budget"],
                       eval_freq=settings["eval_freq"], eval_episodes=settings["eval_episodes"],
                       hyperparameters=params)
        # A retried trial inherits its user attributes, so it resumes the dead trial's folder.
        root = trial.user_attrs.get("root") or str(
            Path(settings["root"]) / settings["study_name"] / f"trial_{trial.number}")
        trial.set_user_attr("root", root)
        trial.set_user_attr("run", str(run_dir(root, algo, dataset, settings["seed"])))

        def report(record: dict[str, Any]) -> None:
            trial.report(float(np.mean(record["returns"])), record["step"])
            if trial.should_prune():
                raise optuna.TrialPruned(f"pruned at step {record['step']}")

        result = train_run(spec, root=root, progress_bar=False, on_evaluation=report)
        return objective_value(result)

    def enough(study: Any, _: Any) -> None:
        if len(study.get_trials(deepcopy=False, states=counted)) >= settings["trials"]:
            study.stop()

    if len(study.get_trials(deepcopy=False, states=counted)) < settings["trials"]:
        study.optimize(objective, callbacks=[enough])


def tune(algo: str, dataset: str, trials: int, budget: int | None = None,
         storage: str | None = None, study_name: str | None = None, n_jobs: int = 1,
         sampler: str = "tpe", pruner: Any = "median", seed: int = 0,
         root: str | Path = "logs/tune", heartbeat: int = 60, eval_freq: int | None = None,
         eval_episodes: int | None = None) -> Any:
    """Run (or continue) an Optuna study of ``algo`` on ``dataset`` until it has ``trials``
    finished (complete or pruned) trials. A new study's first trial is the config's own
    entry (:func:`config_values`), so its result is the baseline the others must beat.

    :param algo: a key of :data:`hdt_agent.zoo.benchmark.ALGOS`; its config file names the
        search space.
    :param dataset: a local Minari dataset id.
    :param trials: finished trials the study should hold (a rerun continues it).
    :param budget: gradient steps per trial (``None``: the config's ``total_steps``).
    :param storage: Optuna storage (default: ``ROOT/STUDY.db``, SQLite).
    :param study_name: default ``ALGO_DATASET``.
    :param n_jobs: worker processes on this machine, sharing the storage.
    :param sampler: ``"tpe"`` or ``"random"``.
    :param pruner: ``"median"`` (on the intermediate evaluations), ``"none"``, or an Optuna
        pruner.
    :param seed: the runs' seed, and the samplers' (each worker's sampler is seeded by
        ``seed``, its index and the number of trials in the study when it starts).
    :param root: trials' run folders go to ``ROOT/STUDY/trial_N``.
    :param heartbeat: seconds between heartbeats (see :func:`open_storage`).
    :param eval_freq: evaluate every this many steps (``None``: the config's).
    :param eval_episodes: episodes per evaluation (``None``: the config's).
    :return: the study.
    """
    if algo not in ALGOS:
        raise KeyError(f"unknown algorithm {algo!r}; choose from {sorted(ALGOS)}")
    if sampler not in ("tpe", "random") or (isinstance(pruner, str)
                                            and pruner not in ("median", "none")):
        raise ValueError(f"sampler must be 'tpe' or 'random' and pruner 'median' or 'none', "
                         f"got {sampler!r}, {pruner!r}")
    if not (isinstance(trials, int) and trials >= 1 and isinstance(n_jobs, int) and n_jobs >= 1):
        raise ValueError(f"trials and n_jobs must be integers >= 1, got {trials!r}, {n_jobs!r}")
    space = load_search_space(ALGOS[algo].config_name, dataset)
    study_name = study_name or f"{algo}_{dataset.replace('/', '_')}"
    storage = storage or str(Path(root) / f"{study_name}.db")
    attrs = {"algo": algo, "dataset": dataset, "budget": budget, "seed": seed,
             "search_space": json.loads(json.dumps(space))}
    study = _study(open_storage(storage, heartbeat), study_name, attrs,
                   "algorithm, dataset, budget or search space")
    if not study.trials:
        variant = ALGOS[algo]
        defaults = dataclasses.asdict(variant.agent_class.config_class())
        table = merge_hyperparameters(defaults, variant.hyperparameters(dataset))
        study.enqueue_trial(config_values(space, table), user_attrs={"source": "config"},
                            skip_if_exists=True)
    settings = {"algo": algo, "dataset": dataset, "space": space, "trials": trials,
                "budget": budget, "storage": storage, "study_name": study_name, "seed": seed,
                "sampler": sampler, "pruner": pruner, "root": str(root), "heartbeat": heartbeat,
                "eval_freq": eval_freq, "eval_episodes": eval_episodes}
    if n_jobs == 1:
        _tune_worker(settings, 0)
    else:
        context = multiprocessing.get_context("spawn")  # torch and fork do not mix
        workers = [context.Process(target=_tune_worker, args=(settings, i))
                   for i in range(n_jobs)]
        for process in workers:
            process.start()
        for process in workers:
            process.join()
        failed = [p.exitcode for p in workers if p.exitcode]
        if failed:
            raise RuntimeError(f"{len(failed)} of {n_jobs} tuning workers failed (exit codes "
                               f"{failed}); their trials stay in {storage}")
    return study


def write_tuned(study: Any, config_name: str, dataset: str, command: str,
                path: Path | None = None, trial: int | None = None) -> Path:
    """Write the best complete trial of ``study`` (or trial number ``trial``, e.g. one within
    noise of the best at a fraction of its cost) as the tuned entry of ``dataset`` in
    ``configs/tuned/<config_name>.yml``, with its provenance; other entries are kept.

    :return: the file written.
    :raises ValueError: when the study has no complete trial, or ``trial`` is not one.
    """
    optuna = _optuna()
    done = study.get_trials(deepcopy=False, states=(optuna.trial.TrialState.COMPLETE,))
    if not done:
        raise ValueError(f"study {study.study_name!r} has no complete trial to write")
    best = max(done, key=lambda t: t.value)
    chosen = best if trial is None else next((t for t in done if t.number == trial), None)
    if chosen is None:
        raise ValueError(f"trial {trial} of study {study.study_name!r} is not complete; "
                         f"complete trials: {sorted(t.number for t in done)}")
    pruned = study.get_trials(deepcopy=False, states=(optuna.trial.TrialState.PRUNED,))
    path = path or config_dir() / "tuned" / f"{config_name}.yml"
    entries = yaml.safe_load(path.read_text()) if path.exists() else {}
    provenance = {"study": study.study_name, "command": command,
                  "trials": {"complete": len(done), "pruned": len(pruned)},
                  "budget": study.user_attrs.get("budget"), "best_trial": best.number,
                  "objective": round(best.value, 3),
                  "objective_is": "mean return of the evaluations in the second half"}
    if chosen is not best:
        provenance.update(written_trial=chosen.number,
                          written_objective=round(chosen.value, 3))
    entries[dataset] = {"provenance": provenance, "hyperparameters": chosen.params}
    path.parent.mkdir(parents=True, exist_ok=True)
    header = ("# Written by `python -m hdt_agent.zoo tune --write-config`: the best trial of a "
              "study per dataset\n# (or its provenance's `written_trial`), read over the "
              f"hand-written entry of ../{config_name}.yml.\n")
    path.write_text(header + yaml.safe_dump(entries, sort_keys=True))
    return path


def export_study(study: Any, path: str | Path) -> Path:
    """Write every trial of ``study`` as JSON, for a results folder: the study's name and
    attributes (algorithm, dataset, budget, search space), and per trial its number, state,
    objective (a pruned trial's last evaluation), values, evaluations by step and whether it
    was the config's own entry.

    :return: the file written.
    """
    trials = []
    for trial in study.get_trials(deepcopy=False):
        evaluations = {str(step): value
                       for step, value in sorted(trial.intermediate_values.items())}
        objective = trial.value if trial.value is not None else (
            list(evaluations.values())[-1] if evaluations else None)
        trials.append({"number": trial.number, "state": trial.state.name,
                       "objective": objective, "params": trial.params,
                       "evaluations": evaluations, "source": trial.user_attrs.get("source")})
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps({"study": study.study_name, "user_attrs": study.user_attrs,
                                "trials": trials}, indent=1) + "\n")
    return path


# ---------------------------------------------------------------- shared benchmark queues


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
        :func:`~hdt_agent.zoo.benchmark.train_run`) instead of stopping.
    :return: the results of the grid's finished runs.
    :raises ValueError: when the storage's queue holds another grid.
    :raises RunIdentityError: (a ``ValueError``) when a run's folder holds a run of another
        identity and ``overwrite`` is off: the worker never counts it as done.
    """
    optuna = _optuna()
    state = optuna.trial.TrialState
    study = _study(open_storage(storage, heartbeat), study_name, {"grid": _grid(runs)},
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
