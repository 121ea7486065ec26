"""Hyper-parameter search with Optuna (rl-zoo3's way).

``python -m hdt_agent.zoo tune``: an Optuna study over the search space of
``configs/search/<config>.yml``. Every trial is a normal zoo run under
``ROOT/STUDY/trial_N/`` (the layout of :mod:`hdt_agent.zoo.runs`: config, evaluations,
checkpoints); its evaluations go to Optuna as they come, so the pruner can stop a poor trial
early. The objective is by default the mean return of the evaluations in the second half of
the run (the best single evaluation would favour the runs that swing most); ``--objective``
picks the final evaluation, the mean of all, or the best instead. ``--write-config`` writes the
best trial into ``configs/tuned/<config>.yml``, which the zoo reads over the hand-written
entry, with its provenance (study, storage, trials, budget, objective). Studies live in an
Optuna storage (:mod:`hdt_agent.zoo.studies`), so workers on several machines can share one.

**Held out.** So that what chose a config does not also grade it
(``zoo/results/tuning/README.md``): ``--seeds`` runs every trial once per seed (the objective is
their mean; the first seed's evaluations feed the pruner), and ``--eval-seed`` resets every
trial's evaluation episodes from another seed than the run's, so the benchmark's episodes
(reset from the run's seed) are never the ones a trial was scored on. Tune on one dataset and
report the benchmark on another (``--dataset`` is the one trained and scored on).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import multiprocessing
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from hdt_agent.zoo.arguments import ALGO_HELP, add_command, algo_name, command_line, positive_int
from hdt_agent.zoo.config import (
    config_dir,
    merge_hyperparameters,
)
from hdt_agent.zoo.datasets.commands import ensure_dataset
from hdt_agent.zoo.identity import RunSpec
from hdt_agent.zoo.runs import run_dir, train_run
from hdt_agent.zoo.studies import create_or_check_study, open_storage, optuna_module
from hdt_agent.zoo.variants import ALGOS

__all__ = ["OBJECTIVES", "load_search_space", "suggest", "config_values", "tune",
           "write_tuned", "objective_value", "export_study", "add_commands"]

KINDS = {"float": {"low", "high", "log", "step"}, "int": {"low", "high", "log", "step"},
         "categorical": {"choices"}}
# What a trial's score is, from its evaluations' mean returns.
OBJECTIVES = {"late": "mean return of the evaluations in the second half",
              "final": "return of the final evaluation",
              "mean": "mean return of every evaluation",
              "best": "return of the best evaluation"}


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


def objective_value(result: dict[str, Any], objective: str = "late") -> float:
    """A run's score for tuning (:data:`OBJECTIVES`): by default the mean return of its
    evaluations in the second half.

    :param result: the run's ``result.json``.
    :param objective: a key of :data:`OBJECTIVES`.
    """
    if objective not in OBJECTIVES:
        raise ValueError(f"objective must be one of {sorted(OBJECTIVES)}, got {objective!r}")
    means = [mean for _, mean in result["curve"]]
    if objective == "late":
        late = [mean for step, mean in result["curve"] if step > result["steps"] / 2]
        return float(np.mean(late or means[-1:]))
    return float({"final": means[-1], "mean": np.mean(means), "best": max(means)}[objective])


def _tune_worker(settings: dict[str, Any], worker: int) -> None:
    optuna = optuna_module()
    storage = open_storage(settings["storage"], settings["heartbeat"])
    algo, dataset, space = settings["algo"], settings["dataset"], settings["space"]
    pruner = settings["pruner"]
    if isinstance(pruner, str):
        # Only in the second half of a run, where the objective is measured: earlier
        # evaluations swing too much to prune on (zoo/results/tuning/README.md).
        steps = settings["budget"] or ALGOS[algo].run_budget(dataset)["total_steps"]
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
        # A retried trial inherits its user attributes, so it resumes the dead trial's folder.
        root = trial.user_attrs.get("root") or str(
            Path(settings["root"]) / settings["study_name"] / f"trial_{trial.number}")
        trial.set_user_attr("root", root)
        seeds = settings["seeds"]
        trial.set_user_attr("run", str(run_dir(root, algo, dataset, seeds[0])))

        def report(record: dict[str, Any]) -> None:
            trial.report(float(np.mean(record["returns"])), record["step"])
            if trial.should_prune():
                raise optuna.TrialPruned(f"pruned at step {record['step']}")

        scores = []
        for index, seed in enumerate(seeds):
            spec = RunSpec(algo, dataset, seed, total_steps=settings["budget"],
                           eval_freq=settings["eval_freq"],
                           eval_episodes=settings["eval_episodes"], hyperparameters=params,
                           eval_seed=settings["eval_seed"])
            # The first seed's evaluations feed the pruner (a step is reported once).
            result = train_run(spec, root=root, progress_bar=False,
                               on_evaluation=report if index == 0 else None)
            scores.append(objective_value(result, settings["objective"]))
        if len(seeds) > 1:
            trial.set_user_attr("scores", scores)
        return float(np.mean(scores))

    def enough(study: Any, _: Any) -> None:
        if len(study.get_trials(deepcopy=False, states=counted)) >= settings["trials"]:
            study.stop()

    if len(study.get_trials(deepcopy=False, states=counted)) < settings["trials"]:
        study.optimize(objective, callbacks=[enough])


def tune(algo: str, dataset: str, trials: int, budget: int | None = None,
         storage: str | None = None, study_name: str | None = None, n_jobs: int = 1,
         sampler: str = "tpe", pruner: Any = "median", seed: int = 0,
         root: str | Path = "logs/tune", heartbeat: int = 60, eval_freq: int | None = None,
         eval_episodes: int | None = None, seeds: list[int] | None = None,
         objective: str = "late", eval_seed: int | None = None) -> Any:
    """Run (or continue) an Optuna study of ``algo`` on ``dataset`` until it has ``trials``
    finished (complete or pruned) trials. A new study's first trial is the config's own
    entry (:func:`config_values`), so its result is the baseline the others must beat.

    :param algo: a key of :data:`hdt_agent.zoo.variants.ALGOS`; its config file names the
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
    :param seeds: run every trial once per seed (``None``: ``[seed]``); its score is the mean.
    :param objective: a key of :data:`OBJECTIVES`.
    :param eval_seed: reset every trial's evaluation episodes from this seed on (``None``: the
        run's seed, as the benchmark's): held-out episodes.
    :param root: trials' run folders go to ``ROOT/STUDY/trial_N``.
    :param heartbeat: seconds between heartbeats (see :func:`~hdt_agent.zoo.studies.open_storage`).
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
    if objective not in OBJECTIVES:
        raise ValueError(f"objective must be one of {sorted(OBJECTIVES)}, got {objective!r}")
    seeds = list(seeds) if seeds else [seed]
    space = load_search_space(ALGOS[algo].config_name, dataset)
    study_name = study_name or f"{algo}_{dataset.replace('/', '_')}"
    storage = storage or str(Path(root) / f"{study_name}.db")
    attrs = {"algo": algo, "dataset": dataset, "budget": budget, "seed": seed,
             "search_space": json.loads(json.dumps(space)),
             # The held-out options only when used, so older studies continue as they were.
             **({} if seeds == [seed] else {"seeds": seeds}),
             **({} if objective == "late" else {"objective": objective}),
             **({} if eval_seed is None else {"eval_seed": eval_seed})}
    study = create_or_check_study(open_storage(storage, heartbeat), study_name, attrs,
                                  "algorithm, dataset, budget, search space or held-out options",
                                  optional=("seeds", "objective", "eval_seed"))
    if not study.trials:
        variant = ALGOS[algo]
        defaults = dataclasses.asdict(variant.agent_class.config_class())
        table = merge_hyperparameters(defaults, variant.hyperparameters(dataset))
        study.enqueue_trial(config_values(space, table), user_attrs={"source": "config"},
                            skip_if_exists=True)
    settings = {"algo": algo, "dataset": dataset, "space": space, "trials": trials,
                "budget": budget, "storage": storage, "study_name": study_name, "seed": seed,
                "sampler": sampler, "pruner": pruner, "root": str(root), "heartbeat": heartbeat,
                "eval_freq": eval_freq, "eval_episodes": eval_episodes, "seeds": seeds,
                "objective": objective, "eval_seed": eval_seed}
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
    optuna = optuna_module()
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
                  "objective_is": OBJECTIVES[study.user_attrs.get("objective", "late")]}
    for key in ("seeds", "eval_seed"):
        if key in study.user_attrs:
            provenance[key] = study.user_attrs[key]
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


def _tune_command(args: argparse.Namespace) -> None:
    dataset_id = ensure_dataset(args.dataset, None, 0)
    study = tune(args.algo, dataset_id, args.trials, budget=args.budget, storage=args.storage,
                 study_name=args.study_name, n_jobs=args.n_jobs, sampler=args.sampler,
                 pruner=args.pruner, seed=args.seed, root=args.root,
                 heartbeat=args.heartbeat, eval_freq=args.eval_freq,
                 eval_episodes=args.eval_episodes, seeds=args.seeds, objective=args.objective,
                 eval_seed=args.eval_seed)
    counts: dict[str, int] = {}
    for trial in study.get_trials(deepcopy=False):
        counts[trial.state.name.lower()] = counts.get(trial.state.name.lower(), 0) + 1
    print(f"study {study.study_name}: " + ", ".join(f"{n} {k}" for k, n in sorted(counts.items())))
    if counts.get("complete"):
        best = study.best_trial
        print(f"best trial {best.number}: objective {best.value:.2f} with {best.params}")
    if args.export:
        print(f"trials written to {export_study(study, args.export)}")
    if args.write_config:
        path = write_tuned(study, ALGOS[args.algo].config_name, dataset_id, command_line(args),
                           trial=args.trial)
        print(f"written to {path}")


def add_commands(commands: Any) -> None:
    """Add ``tune`` to the zoo's command line."""
    parser = add_command(commands, "tune", _tune_command,
                         "Optuna search over an algorithm's hyper-parameters",
                         errors=(ValueError, FileNotFoundError, ImportError))
    parser.add_argument("--algo", required=True, type=algo_name, help=ALGO_HELP)
    parser.add_argument("--dataset", required=True, help="Minari dataset id or zoo alias")
    parser.add_argument("--trials", type=positive_int, required=True,
                        help="finished trials the study should hold")
    parser.add_argument("--budget", type=positive_int, default=None,
                        help="gradient steps per trial")
    parser.add_argument("--storage", default=None, help="default: ROOT/STUDY.db (SQLite)")
    parser.add_argument("--study-name", default=None, help="default: ALGO_DATASET")
    parser.add_argument("--n-jobs", type=positive_int, default=1, help="worker processes")
    parser.add_argument("--sampler", choices=["tpe", "random"], default="tpe")
    parser.add_argument("--pruner", choices=["median", "none"], default="median")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--seeds", type=int, nargs="+", default=None,
                        help="run every trial once per seed and score their mean "
                             "(default: --seed alone)")
    parser.add_argument("--objective", choices=sorted(OBJECTIVES), default="late",
                        help="a trial's score: the mean of the second half's evaluations "
                             "(late), the final one, the mean of all, or the best")
    parser.add_argument("--eval-seed", type=int, default=None,
                        help="reset the trials' evaluation episodes from this seed on, not the "
                             "run's: episodes the benchmark never plays")
    parser.add_argument("--root", default="logs/tune")
    parser.add_argument("--heartbeat", type=positive_int, default=60)
    parser.add_argument("--eval-freq", type=positive_int, default=None)
    parser.add_argument("--eval-episodes", type=positive_int, default=None)
    parser.add_argument("--write-config", action="store_true",
                        help="write the best trial to zoo/configs/tuned/ALGO.yml")
    parser.add_argument("--trial", type=int, default=None,
                        help="with --write-config: write this complete trial instead of the best")
    parser.add_argument("--export", default=None, metavar="FILE",
                        help="write every trial (values, evaluations, state) to FILE as JSON")
