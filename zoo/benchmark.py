"""The benchmark's commands: ``train``, ``eval``, ``relabel`` one run; ``benchmark`` a grid of
them and its table; ``summarize`` finished runs or records; ``algos`` lists what can run.

The work is done by one module per idea: what a run is (:mod:`~hdt_agent.zoo.identity`), how
it is evaluated (:mod:`~hdt_agent.zoo.evaluation`), one run (:mod:`~hdt_agent.zoo.runs`),
many (:mod:`~hdt_agent.zoo.grid`), what a run keeps (:mod:`~hdt_agent.zoo.records`) and its
tables (:mod:`~hdt_agent.zoo.report`).
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from hdt_agent.zoo.arguments import (
    ALGO_HELP,
    OVERWRITE_HELP,
    add_command,
    algo_name,
    command_line,
    positive_int,
)
from hdt_agent.zoo.datasets import resolve_dataset_id
from hdt_agent.zoo.datasets.commands import ensure_dataset
from hdt_agent.zoo.grid import finished_results, run_timings, train_runs, usable_cores, work_grid
from hdt_agent.zoo.identity import RunIdentityError, RunSpec
from hdt_agent.zoo.records import (
    collect_results,
    commands_that_trained,
    export_records,
    record_command,
    recorded_commands,
)
from hdt_agent.zoo.report import summarize
from hdt_agent.zoo.runs import evaluate_run, relabel_run, run_dir, train_run
from hdt_agent.zoo.studies import StorageError
from hdt_agent.zoo.variants import ALGOS

__all__ = ["add_commands"]


def _train(args: argparse.Namespace) -> None:
    dataset_id = ensure_dataset(args.dataset, args.dataset_steps, 0)
    result = train_run(RunSpec(args.algo, dataset_id, args.seed, total_steps=args.steps),
                       root=args.root, verbose=args.verbose, overwrite=args.overwrite)
    folder = run_dir(args.root, args.algo, dataset_id, args.seed)
    print(f"{args.algo} on {dataset_id}, seed {args.seed}: best return "
          f"{result['best_return']:.2f} (step {result['best_step']}), final "
          f"{result['final_return']:.2f}; in {folder}")


def _eval(args: argparse.Namespace) -> None:
    mean, std = evaluate_run(args.run, n_episodes=args.episodes, seed=args.seed)
    print(f"{args.run}: return {mean:.2f} ± {std:.2f} over {args.episodes} episodes")


def _relabel(args: argparse.Namespace) -> None:
    target = relabel_run(args.run, args.algo, args.root)
    print(f"{args.run} is a run of {args.algo} too: copied to {target}")


def _benchmark(args: argparse.Namespace) -> None:
    start = time.perf_counter()
    if args.worker and not args.storage:
        raise SystemExit("--worker works a grid shared through --storage URL")
    datasets = [ensure_dataset(name, args.dataset_steps, 0) for name in args.datasets]
    command = command_line(args)
    record_command(args.root, command)
    runs = [RunSpec(algo, dataset_id, seed, total_steps=args.steps, eval_freq=args.eval_freq,
                    eval_episodes=args.eval_episodes)
            for dataset_id in datasets for algo in args.algos for seed in args.seeds]
    if args.storage:
        results = (work_grid(runs, args.storage, args.study_name, args.root, args.heartbeat,
                             overwrite=args.overwrite)
                   if args.worker else finished_results(runs, args.root))
        print(f"{len(results)} of {len(runs)} runs finished")
        if not results:
            return
    else:
        results = train_runs(runs, args.root, jobs=args.jobs or usable_cores(),
                             overwrite=args.overwrite)
    _write_summary(results, args.results, command)
    spent = run_timings(runs, args.root)
    if spent:
        print("wall seconds, summed over the runs: " + ", ".join(
            f"{phase} {seconds:.0f}" for phase, seconds in spent.items()))
    print(f"benchmark wall time {time.perf_counter() - start:.0f} s")


def _write_summary(results: list[dict[str, Any]], out_dir: str, command: str,
                   made_by: Sequence[str] = ()) -> None:
    path = summarize(results, out_dir, command, made_by)
    table = [line for line in path.read_text().splitlines() if line.startswith("|")]
    print("\n".join(table))
    print(f"results and learning curves: {path.parent}")


def _summarize(args: argparse.Namespace) -> None:
    datasets = [resolve_dataset_id(name) for name in args.datasets] if args.datasets else None
    roots = args.roots
    if args.records:
        copied = export_records(roots, args.records, args.algos, datasets)
        print(f"{copied} run records copied to {args.records}")
        roots = [args.records]
    missing = [root for root in roots if not Path(root).is_dir()]
    if missing:
        raise SystemExit(f"no such folder: {', '.join(missing)}")
    results = collect_results(roots, args.algos, datasets)
    if not results:
        raise SystemExit(f"no finished runs under {', '.join(roots)}")
    _write_summary(results, args.results, command_line(args),
                   commands_that_trained(recorded_commands(roots), results))


def _algos(args: argparse.Namespace) -> None:
    width = max(map(len, ALGOS))
    for name, variant in ALGOS.items():
        print(f"{name:{width}s}  {variant.config_name:3s}  {variant.why}")


def add_commands(commands: Any) -> None:
    """Add ``algos``, ``train``, ``relabel``, ``eval``, ``benchmark`` and ``summarize`` to the
    zoo's command line."""
    add_command(commands, "algos", _algos, "the algorithms and variants (configs/variants.yml)")

    train = add_command(commands, "train", _train, "train and evaluate one run (resumable)",
                        errors=(RunIdentityError,))
    train.add_argument("--algo", required=True, type=algo_name, help=ALGO_HELP)
    train.add_argument("--dataset", required=True, help="Minari dataset id or zoo alias")
    train.add_argument("--seed", type=int, default=0)
    train.add_argument("--steps", type=positive_int, default=None,
                       help="gradient steps (default: config)")
    train.add_argument("--dataset-steps", type=positive_int, default=None,
                       help="size of a zoo dataset made on the way (default: the recipe's)")
    train.add_argument("--root", default="logs")
    train.add_argument("--verbose", type=int, default=0)
    train.add_argument("--overwrite", action="store_true", help=OVERWRITE_HELP)

    relabel = add_command(
        commands, "relabel", _relabel,
        "copy a finished run to a variant that gives it the same identity",
        errors=(RunIdentityError,))
    relabel.add_argument("run", help="a finished run folder")
    relabel.add_argument("--as", dest="algo", required=True, type=algo_name,
                         help="the variant; its config must give the run's hyper-parameters")
    relabel.add_argument("--root", default="logs", help="the copy goes to ROOT/ALGO/...")

    evaluate = add_command(commands, "eval", _eval, "evaluate a run's final model",
                           errors=(RunIdentityError,))
    evaluate.add_argument("run", help="a run folder, e.g. logs/hdt/hdt_pointmaze_medium-v0_seed0")
    evaluate.add_argument("--episodes", type=positive_int, default=10)
    evaluate.add_argument("--seed", type=int, default=0)

    bench = add_command(
        commands, "benchmark", _benchmark,
        "train every algo x dataset x seed, then write RESULTS.md and plots",
        errors=(RunIdentityError, StorageError, ImportError))  # ImportError: no Optuna
    bench.add_argument("--algos", nargs="+", default=["hdt", "dt", "bc"], type=algo_name,
                       metavar="ALGO", help=ALGO_HELP)
    bench.add_argument("--datasets", nargs="+", default=["pointmaze-medium"])
    bench.add_argument("--seeds", nargs="+", type=int, default=[0])
    bench.add_argument("--steps", type=positive_int, default=None,
                       help="gradient steps (default: config)")
    bench.add_argument("--dataset-steps", type=positive_int, default=None)
    bench.add_argument("--eval-freq", type=positive_int, default=None, help="default: config")
    bench.add_argument("--eval-episodes", type=positive_int, default=None, help="default: config")
    bench.add_argument("--root", default="logs")
    bench.add_argument("--results", default="logs/results")
    bench.add_argument("--storage", default=None,
                       help="Optuna storage (file path or URL) holding a grid shared by workers")
    bench.add_argument("--worker", action="store_true",
                       help="with --storage: claim and run the grid's runs, then tabulate")
    bench.add_argument("--study-name", default="benchmark")
    bench.add_argument("--overwrite", action="store_true", help=OVERWRITE_HELP)
    bench.add_argument("--jobs", type=positive_int, default=None,
                       help="runs trained at once, each in its own process with cores/jobs "
                            "torch threads (default: one per core)")
    bench.add_argument("--heartbeat", type=positive_int, default=60,
                       help="seconds between a run's heartbeats; a dead worker's run is claimable "
                            "again after twice this")

    summary = add_command(
        commands, "summarize", _summarize,
        "tabulate the finished runs under run roots or records folders",
        errors=(RunIdentityError,))
    summary.add_argument("roots", nargs="+", help="benchmark --root folders or records folders")
    summary.add_argument("--results", default="logs/results", help="where RESULTS.md goes")
    summary.add_argument("--records", default=None,
                         help="first copy the runs' records (config, result, evaluations; no "
                              "models) here and tabulate from them: a folder to commit")
    summary.add_argument("--algos", nargs="+", default=None, help="only these algorithms")
    summary.add_argument("--datasets", nargs="+", default=None, help="only these datasets")
