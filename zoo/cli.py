"""The zoo's command line (``python -m hdt_agent.zoo``, or the ``hdt-zoo`` script).

``datasets list|make|info``   local Minari datasets
``algos``                     the algorithms and variants, one line each
``benchmark``                 HDT vs DT vs BC: train, evaluate, tabulate, plot
                              (``--storage URL --worker``: a grid shared by workers)
``tune``                      Optuna search of an algorithm's hyper-parameters
``train|eval``                one run of the benchmark, or its evaluation
``relabel RUN --as ALGO``     copy a run to a variant that gives it the same identity
``diagnose RUN``              which inputs a run's policy uses; oracle sub-goals
``quickstart``                HDT on goal-observed PointMaze UMaze in a minute
``wrapper-study``             PPO on a task, raw and with HDT's sub-goals
``bc-check``                  our BC against imitation's BC on the same data
``dt-check``                  our DT against d3rlpy's DT on the same data
"""

from __future__ import annotations

import argparse
import difflib
import sys
import time
from collections.abc import Sequence
from pathlib import Path

__all__ = ["main"]

QUICKSTART_DATASET = "hdt/pointmaze/umaze-goal-v0"


def _datasets_list(args: argparse.Namespace) -> None:
    from hdt_agent.zoo.datasets import ALIASES, DATASETS, dataset_exists
    from rich.console import Console
    from rich.table import Table

    aliases = {dataset_id: alias for alias, dataset_id in ALIASES.items()}
    # The id and its alias share a cell and the description takes what is left: on an
    # 80-column terminal a column each squeezed the description to four letters a line.
    table = Table()
    table.add_column("dataset id (alias)", no_wrap=True)
    table.add_column("steps", justify="right", no_wrap=True)
    table.add_column("on disk", no_wrap=True)
    table.add_column("what it is", ratio=1)
    for name, recipe in DATASETS.items():
        alias = aliases.get(name)
        table.add_row(f"{name}\n({alias})" if alias else name, f"{recipe.default_steps:,}",
                      "yes" if dataset_exists(name) else "-", recipe.description)
    Console().print(table)


def _datasets_make(args: argparse.Namespace) -> None:
    import time

    from hdt_agent.zoo.datasets import make_dataset, resolve_dataset_id

    dataset_id = resolve_dataset_id(args.name)
    start = time.perf_counter()
    try:
        path = make_dataset(dataset_id, steps=args.steps, seed=args.seed, force=args.force)
    except FileExistsError as error:
        print(error)
        return
    except KeyError as error:
        raise SystemExit(error.args[0]) from None
    print(f"made {dataset_id} at {path} in {time.perf_counter() - start:.0f} s")


def _datasets_info(args: argparse.Namespace) -> None:
    from hdt_agent.zoo.datasets import load_dataset, resolve_dataset_id

    from hdt_agent.data import TrajectoryDataset
    from hdt_agent.diagnostics import reward_ahead

    dataset_id = resolve_dataset_id(args.name)
    dataset = load_dataset(dataset_id)
    data = TrajectoryDataset.from_minari(dataset)  # cached after once
    returns = data.episode_returns()
    meta = dataset.storage.metadata
    print(f"{dataset_id}: {dataset.total_episodes} episodes, {dataset.total_steps} steps, "
          f"mean return {returns.mean():.3f}, max {returns.max():.3f}")
    ahead = reward_ahead(data)
    print(f"  steps rewarded {ahead['rewarded']:.1%}; with reward ahead in their episode "
          f"{ahead['in_episode']:.1%}; within 100 / 300 / 1000 steps of the stored stream "
          f"{ahead['within_100']:.1%} / {ahead['within_300']:.1%} / {ahead['within_1000']:.1%}")
    for key in ("ref_min_score", "ref_max_score", "algorithm_name", "zoo_command",
                "description"):
        if key in meta:
            print(f"  {key}: {meta[key]}")


def _quickstart(args: argparse.Namespace) -> None:
    import minari
    import numpy as np
    from hdt_agent.zoo.datasets import dataset_exists, make_dataset
    from stable_baselines3.common.evaluation import evaluate_policy

    from hdt_agent import HDTAgent

    if not dataset_exists(QUICKSTART_DATASET):
        print(f"making {QUICKSTART_DATASET} ({args.dataset_steps:,} steps) ...")
        make_dataset(QUICKSTART_DATASET, steps=args.dataset_steps, seed=args.seed)
    agent = HDTAgent.from_minari(QUICKSTART_DATASET, seed=args.seed)  # no options: defaults
    print(f"training HDT (its defaults) for {args.steps:,} gradient steps on "
          f"{QUICKSTART_DATASET}")
    agent.learn(args.steps, progress_bar=True)
    path = agent.save(Path(args.out) / "hdt_umaze_goal.zip")

    env = agent.get_env()
    results = {}
    env.seed(args.seed)
    results["HDT"] = evaluate_policy(agent, env, n_eval_episodes=args.episodes)

    def random_policy(obs, state=None, episode_start=None, deterministic=True):
        n = len(next(iter(obs.values())))
        return np.stack([env.action_space.sample() for _ in range(n)]), None

    env.seed(args.seed)
    env.action_space.seed(args.seed)
    results["random"] = evaluate_policy(_Policy(random_policy), env, n_eval_episodes=args.episodes)
    dataset = minari.load_dataset(QUICKSTART_DATASET)
    print(f"\n{args.episodes} evaluation episodes each (sparse reward: return = success rate)")
    for name, (mean, std) in results.items():
        score = float(minari.get_normalized_score(dataset, np.array(mean)))
        print(f"  {name:7s} return {mean:.2f} ± {std:.2f}   normalized score {score:.2f}")
    print(f"saved HDT to {path}")


def _ensure_dataset(name: str, steps: int | None, seed: int) -> str:
    from hdt_agent.zoo.datasets import DATASETS, dataset_exists, make_dataset, resolve_dataset_id

    dataset_id = resolve_dataset_id(name)
    if dataset_id in DATASETS and not dataset_exists(dataset_id):
        print(f"making {dataset_id} ...")
        make_dataset(dataset_id, steps=steps, seed=seed)
    return dataset_id


def _train(args: argparse.Namespace) -> None:
    from hdt_agent.zoo.benchmark import RunIdentityError, RunSpec, run_dir, train_run

    dataset_id = _ensure_dataset(args.dataset, args.dataset_steps, 0)
    try:
        result = train_run(RunSpec(args.algo, dataset_id, args.seed, total_steps=args.steps),
                           root=args.root, verbose=args.verbose, overwrite=args.overwrite)
    except RunIdentityError as error:
        raise SystemExit(str(error)) from None
    folder = run_dir(args.root, args.algo, dataset_id, args.seed)
    print(f"{args.algo} on {dataset_id}, seed {args.seed}: best return "
          f"{result['best_return']:.2f} (step {result['best_step']}), final "
          f"{result['final_return']:.2f}; in {folder}")


def _eval(args: argparse.Namespace) -> None:
    from hdt_agent.zoo.benchmark import RunIdentityError, evaluate_run

    try:
        mean, std = evaluate_run(args.run, n_episodes=args.episodes, seed=args.seed)
    except RunIdentityError as error:
        raise SystemExit(str(error)) from None
    print(f"{args.run}: return {mean:.2f} ± {std:.2f} over {args.episodes} episodes")


def _diagnose(args: argparse.Namespace) -> None:
    from hdt_agent.zoo.diagnose import diagnose_run, format_report

    try:
        report = diagnose_run(args.run, episodes=args.episodes, seed=args.seed,
                              n_windows=args.windows)
    except FileNotFoundError as error:
        raise SystemExit(str(error)) from None
    print(format_report(report))
    print(f"written to {Path(args.run) / 'diagnose.json'}")


def _relabel(args: argparse.Namespace) -> None:
    from hdt_agent.zoo.benchmark import RunIdentityError, relabel_run

    try:
        target = relabel_run(args.run, args.algo, args.root)
    except RunIdentityError as error:
        raise SystemExit(str(error)) from None
    print(f"{args.run} is a run of {args.algo} too: copied to {target}")


def _benchmark(args: argparse.Namespace) -> None:
    from hdt_agent.zoo.benchmark import (
        RunIdentityError,
        RunSpec,
        record_command,
        run_timings,
        train_runs,
        usable_cores,
    )

    start = time.perf_counter()
    if args.worker and not args.storage:
        raise SystemExit("--worker works a grid shared through --storage URL")
    datasets = [_ensure_dataset(name, args.dataset_steps, 0) for name in args.datasets]
    command = " ".join(["python -m hdt_agent.zoo", *args.argv])
    record_command(args.root, command)
    runs = [RunSpec(algo, dataset_id, seed, total_steps=args.steps, eval_freq=args.eval_freq,
                    eval_episodes=args.eval_episodes)
            for dataset_id in datasets for algo in args.algos for seed in args.seeds]
    if args.storage:
        from hdt_agent.zoo.tune import finished_results, work_grid

        try:
            results = (work_grid(runs, args.storage, args.study_name, args.root, args.heartbeat,
                                 overwrite=args.overwrite)
                       if args.worker else finished_results(runs, args.root))
        except (ValueError, ImportError) as error:
            raise SystemExit(str(error)) from None
        print(f"{len(results)} of {len(runs)} runs finished")
        if not results:
            return
    else:
        try:
            results = train_runs(runs, args.root, jobs=args.jobs or usable_cores(),
                                 overwrite=args.overwrite)
        except RunIdentityError as error:
            raise SystemExit(str(error)) from None
    _write_summary(results, args.results, command)
    spent = run_timings(runs, args.root)
    if spent:
        print("wall seconds, summed over the runs: " + ", ".join(
            f"{phase} {seconds:.0f}" for phase, seconds in spent.items()))
    print(f"benchmark wall time {time.perf_counter() - start:.0f} s")


def _write_summary(results: list, out_dir: str, command: str, made_by: Sequence[str] = ()) -> None:
    from hdt_agent.zoo.benchmark import RunIdentityError, summarize

    try:
        path = summarize(results, out_dir, command, made_by)
    except RunIdentityError as error:
        raise SystemExit(str(error)) from None
    table = [line for line in path.read_text().splitlines() if line.startswith("|")]
    print("\n".join(table))
    print(f"results and learning curves: {path.parent}")


def _summarize(args: argparse.Namespace) -> None:
    from hdt_agent.zoo.benchmark import (
        RunIdentityError,
        collect_results,
        export_records,
        recorded_commands,
    )
    from hdt_agent.zoo.datasets import resolve_dataset_id

    datasets = [resolve_dataset_id(name) for name in args.datasets] if args.datasets else None
    roots = args.roots
    if args.records:
        try:
            copied = export_records(roots, args.records, args.algos, datasets)
        except RunIdentityError as error:
            raise SystemExit(str(error)) from None
        print(f"{copied} run records copied to {args.records}")
        roots = [args.records]
    missing = [root for root in roots if not Path(root).is_dir()]
    if missing:
        raise SystemExit(f"no such folder: {', '.join(missing)}")
    results = collect_results(roots, args.algos, datasets)
    if not results:
        raise SystemExit(f"no finished runs under {', '.join(roots)}")
    command = " ".join(["python -m hdt_agent.zoo", *args.argv])
    _write_summary(results, args.results, command, recorded_commands(roots))


def _tune(args: argparse.Namespace) -> None:
    from hdt_agent.zoo.benchmark import ALGOS
    from hdt_agent.zoo.tune import export_study, tune, write_tuned

    dataset_id = _ensure_dataset(args.dataset, None, 0)
    try:
        study = tune(args.algo, dataset_id, args.trials, budget=args.budget, storage=args.storage,
                     study_name=args.study_name, n_jobs=args.n_jobs, sampler=args.sampler,
                     pruner=args.pruner, seed=args.seed, root=args.root,
                     heartbeat=args.heartbeat, eval_freq=args.eval_freq,
                     eval_episodes=args.eval_episodes)
    except (ValueError, FileNotFoundError, ImportError) as error:
        raise SystemExit(str(error)) from None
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
        try:
            path = write_tuned(study, ALGOS[args.algo].config_name, dataset_id,
                               " ".join(["python -m hdt_agent.zoo", *args.argv]),
                               trial=args.trial)
        except ValueError as error:
            raise SystemExit(str(error)) from None
        print(f"written to {path}")


def _bc_check(args: argparse.Namespace) -> None:
    from hdt_agent.zoo.imitation_check import compare_bc

    dataset_id = _ensure_dataset(args.dataset, None, 0)
    results = compare_bc(dataset_id, steps=args.steps, seed=args.seed, episodes=args.episodes)
    print(f"BC on {dataset_id}, seed {args.seed}, {args.episodes} evaluation episodes each:")
    for name, (mean, std) in results.items():
        print(f"  {name:10s} return {mean:.2f} ± {std:.2f}")


def _dt_check(args: argparse.Namespace) -> None:
    import json

    import numpy as np
    from hdt_agent.zoo.dt_check import compare_dt

    dataset_id = _ensure_dataset(args.dataset, None, 0)
    runs = []
    print(f"DT on {dataset_id}, {args.episodes} evaluation episodes per seed and learner:")
    for seed in args.seeds:
        result = compare_dt(dataset_id, steps=args.steps, seed=seed, episodes=args.episodes)
        runs.append({"seed": seed, **result})
        print(f"  seed {seed}: " + ", ".join(
            f"{name} {np.mean(result[name]):.1f} ± {np.std(result[name]):.1f}"
            for name in ("ours", "d3rlpy")))
    means = {name: [float(np.mean(run[name])) for run in runs] for name in ("ours", "d3rlpy")}
    print("  mean of seeds: " + ", ".join(
        f"{name} {np.mean(values):.1f} ± {np.std(values):.1f}" for name, values in means.items()))
    if args.output:
        Path(args.output).parent.mkdir(parents=True, exist_ok=True)
        Path(args.output).write_text(json.dumps(
            {"command": " ".join(["python -m hdt_agent.zoo", *args.argv]), "dataset": dataset_id,
             "runs": runs, "mean_of_seeds": means}, indent=2))


ALGO_HELP = "an algorithm of zoo/configs/variants.yml (hdt-zoo algos lists them)"


def algo_name(text: str) -> str:
    """An argparse type: the name of an algorithm in ``configs/variants.yml``."""
    from hdt_agent.zoo.benchmark import ALGOS

    if text in ALGOS:
        return text
    close = difflib.get_close_matches(text, ALGOS, n=3)
    raise argparse.ArgumentTypeError(
        f"unknown algorithm {text!r}" + (f" (did you mean {', '.join(close)}?)" if close else "")
        + "; `hdt-zoo algos` lists them")


def _algos(args: argparse.Namespace) -> None:
    from hdt_agent.zoo.benchmark import ALGOS

    width = max(map(len, ALGOS))
    for name, variant in ALGOS.items():
        print(f"{name:{width}s}  {variant.config_name:3s}  {variant.why}")


def positive_int(text: str) -> int:
    """An argparse type: an integer of at least 1, else argparse's one-line usage error."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be at least 1, not {value}")
    return value


class _Policy:
    """Adapts a function to the ``predict`` interface ``evaluate_policy`` calls."""

    def __init__(self, function) -> None:
        self.predict = function


def main(argv: list[str] | None = None) -> None:
    """Entry point of ``python -m hdt_agent.zoo`` and the ``hdt-zoo`` console script."""
    parser = argparse.ArgumentParser(prog="python -m hdt_agent.zoo", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    commands = parser.add_subparsers(dest="command", required=True)

    datasets = commands.add_parser("datasets", help="make and inspect local Minari datasets")
    actions = datasets.add_subparsers(dest="action", required=True)
    actions.add_parser("list", help="the zoo's datasets and which are on disk").set_defaults(
        func=_datasets_list)
    make = actions.add_parser("make", help="make a dataset locally (offline)")
    make.add_argument("name", help="a dataset id or alias (see `datasets list`)")
    make.add_argument("--steps", type=positive_int, default=None,
                      help="transitions (default: recipe's)")
    make.add_argument("--seed", type=int, default=0)
    make.add_argument("--force", action="store_true", help="replace an existing dataset")
    make.set_defaults(func=_datasets_make)
    info = actions.add_parser("info", help="episodes, steps, returns and reference scores")
    info.add_argument("name", help="a dataset id or alias")
    info.set_defaults(func=_datasets_info)

    commands.add_parser("algos", help="the algorithms and variants (configs/variants.yml)"
                        ).set_defaults(func=_algos)

    quick = commands.add_parser(
        "quickstart", help="make a PointMaze dataset, train HDT, evaluate it against random")
    quick.add_argument("--steps", type=positive_int, default=2000, help="gradient steps")
    quick.add_argument("--dataset-steps", type=positive_int, default=20_000)
    quick.add_argument("--episodes", type=positive_int, default=20, help="evaluation episodes")
    quick.add_argument("--seed", type=int, default=0)
    quick.add_argument("--out", default="logs/quickstart")
    quick.set_defaults(func=_quickstart)

    overwrite_help = ("discard a run of another identity (budget, config, evaluation, dataset "
                      "files) found in a run's folder; without it such a folder is refused")
    train = commands.add_parser("train", help="train and evaluate one run (resumable)")
    train.add_argument("--algo", required=True, type=algo_name, help=ALGO_HELP)
    train.add_argument("--dataset", required=True, help="Minari dataset id or zoo alias")
    train.add_argument("--seed", type=int, default=0)
    train.add_argument("--steps", type=positive_int, default=None,
                       help="gradient steps (default: config)")
    train.add_argument("--dataset-steps", type=positive_int, default=None,
                       help="size of a zoo dataset made on the way (default: the recipe's)")
    train.add_argument("--root", default="logs")
    train.add_argument("--verbose", type=int, default=0)
    train.add_argument("--overwrite", action="store_true", help=overwrite_help)
    train.set_defaults(func=_train)

    relabel = commands.add_parser(
        "relabel", help="copy a finished run to a variant that gives it the same identity")
    relabel.add_argument("run", help="a finished run folder")
    relabel.add_argument("--as", dest="algo", required=True, type=algo_name,
                         help="the variant; its config must give the run's hyper-parameters")
    relabel.add_argument("--root", default="logs", help="the copy goes to ROOT/ALGO/...")
    relabel.set_defaults(func=_relabel)

    evaluate = commands.add_parser("eval", help="evaluate a run's final model")
    evaluate.add_argument("run", help="a run folder, e.g. logs/hdt/hdt_pointmaze_medium-v0_seed0")
    evaluate.add_argument("--episodes", type=positive_int, default=10)
    evaluate.add_argument("--seed", type=int, default=0)
    evaluate.set_defaults(func=_eval)

    diagnose = commands.add_parser(
        "diagnose", help="which inputs a run's networks use, copycat baseline, oracle sub-goals")
    diagnose.add_argument("run", help="a run folder, e.g. logs/hdt/hdt_pointmaze_medium-v0_seed0")
    diagnose.add_argument("--episodes", type=positive_int, default=10, help="per policy evaluated")
    diagnose.add_argument("--windows", type=positive_int, default=1024,
                          help="windows for the losses")
    diagnose.add_argument("--seed", type=int, default=0)
    diagnose.set_defaults(func=_diagnose)

    bench = commands.add_parser(
        "benchmark", help="train every algo x dataset x seed, then write RESULTS.md and plots")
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
    bench.add_argument("--overwrite", action="store_true", help=overwrite_help)
    bench.add_argument("--jobs", type=positive_int, default=None,
                       help="runs trained at once, each in its own process with cores/jobs "
                            "torch threads (default: one per core)")
    bench.add_argument("--heartbeat", type=positive_int, default=60,
                       help="seconds between a run's heartbeats; a dead worker's run is claimable "
                            "again after twice this")
    bench.set_defaults(func=_benchmark)

    summary = commands.add_parser(
        "summarize", help="tabulate the finished runs under run roots or records folders")
    summary.add_argument("roots", nargs="+", help="benchmark --root folders or records folders")
    summary.add_argument("--results", default="logs/results", help="where RESULTS.md goes")
    summary.add_argument("--records", default=None,
                         help="first copy the runs' records (config, result, evaluations; no "
                              "models) here and tabulate from them: a folder to commit")
    summary.add_argument("--algos", nargs="+", default=None, help="only these algorithms")
    summary.add_argument("--datasets", nargs="+", default=None, help="only these datasets")
    summary.set_defaults(func=_summarize)

    tune = commands.add_parser("tune", help="Optuna search over an algorithm's hyper-parameters")
    tune.add_argument("--algo", required=True, type=algo_name, help=ALGO_HELP)
    tune.add_argument("--dataset", required=True, help="Minari dataset id or zoo alias")
    tune.add_argument("--trials", type=positive_int, required=True,
                      help="finished trials the study should hold")
    tune.add_argument("--budget", type=positive_int, default=None, help="gradient steps per trial")
    tune.add_argument("--storage", default=None, help="default: ROOT/STUDY.db (SQLite)")
    tune.add_argument("--study-name", default=None, help="default: ALGO_DATASET")
    tune.add_argument("--n-jobs", type=positive_int, default=1, help="worker processes")
    tune.add_argument("--sampler", choices=["tpe", "random"], default="tpe")
    tune.add_argument("--pruner", choices=["median", "none"], default="median")
    tune.add_argument("--seed", type=int, default=0)
    tune.add_argument("--root", default="logs/tune")
    tune.add_argument("--heartbeat", type=positive_int, default=60)
    tune.add_argument("--eval-freq", type=positive_int, default=None)
    tune.add_argument("--eval-episodes", type=positive_int, default=None)
    tune.add_argument("--write-config", action="store_true",
                      help="write the best trial to zoo/configs/tuned/ALGO.yml")
    tune.add_argument("--trial", type=int, default=None,
                      help="with --write-config: write this complete trial instead of the best")
    tune.add_argument("--export", default=None, metavar="FILE",
                      help="write every trial (values, evaluations, state) to FILE as JSON")
    tune.set_defaults(func=_tune)

    check = commands.add_parser("bc-check", help="our BC against imitation's BC, same data")
    check.add_argument("--dataset", default="pointmaze-umaze", help="Minari id or zoo alias")
    check.add_argument("--steps", type=positive_int, default=None,
                       help="gradient steps (default: config)")
    check.add_argument("--seed", type=int, default=0)
    check.add_argument("--episodes", type=positive_int, default=20)
    check.set_defaults(func=_bc_check)

    dt_check = commands.add_parser("dt-check", help="our DT against d3rlpy's DT, same data")
    dt_check.add_argument("--dataset", default="hdt/hopper/medium-v0",
                          help="Minari id or zoo alias")
    dt_check.add_argument("--steps", type=positive_int, default=None,
                          help="gradient steps (default: config)")
    dt_check.add_argument("--seeds", type=int, nargs="+", default=[0])
    dt_check.add_argument("--episodes", type=positive_int, default=5)
    dt_check.add_argument("--output", default=None, help="write the returns as JSON here")
    dt_check.set_defaults(func=_dt_check)

    # Parsed by the study's own parser (an argparse REMAINDER would take no leading option).
    commands.add_parser("wrapper-study", add_help=False,
                        help="PPO on a task, raw and with HDT's sub-goals "
                             "(wrapper-study -h for its options)")

    argv = list(sys.argv[1:] if argv is None else argv)
    if argv[:1] == ["wrapper-study"]:
        from hdt_agent.zoo.wrapper_study import main as study

        study(argv[1:])
        return
    args = parser.parse_args(argv)
    args.argv = argv
    args.func(args)


if __name__ == "__main__":
    main(sys.argv[1:])
