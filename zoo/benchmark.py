"""Train, evaluate and compare HDT, DT and BC: resumable runs and the paper-style tables.

Each (algorithm, dataset, seed) run lives in ``logs/ALGO/DATASET_seedN/``::

    config.json         the hyper-parameters and budget of the run
    progress.csv        SB3 logger output (training losses, learning rate, evaluations)
    evaluations.jsonl   one line per evaluation: step, episode returns and lengths
    checkpoints/        agent files every ``checkpoint_freq`` steps (resume from the latest)
    final_model.zip     the trained agent
    result.json         best and final evaluation; its presence marks the run finished
    timings.json        wall seconds loading, setting up, training, evaluating and writing

and ``logs/commands.txt`` lists the benchmark commands run there. A run's record (``config.json``,
``result.json``, ``evaluations.jsonl``) is what its table needs: :func:`export_records` copies
records to a folder that can be committed, and ``zoo summarize`` tabulates them on any machine.

A run is identified by what determines its result (:func:`run_identity`: the algorithm, the
dataset and its files, the seed, the merged hyper-parameters, the budget and the evaluation
settings), recorded in ``config.json``. A rerun with the same identity skips a finished run and
continues an interrupted one from its latest checkpoint; a folder that holds a run of another
identity is refused (:class:`RunIdentityError`, naming what differs) unless ``overwrite``
discards it, so a changed budget or config never returns, or resumes into, a stale run.
Evaluations use SB3's ``evaluate_policy`` on a seeded VecEnv of the dataset's eval env with one
env per episode (episode ``i`` resets with ``seed + i``, as if played alone), the agent acting
with a cached context that restarts from its last three quarters (a config entry's
``eval_context_keep`` sets it; the context length itself is the original DT's sliding window).
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import json
import multiprocessing
import os
import re
import shutil
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path
from typing import Any

import numpy as np
import torch
import yaml
from hdt_agent.zoo.config import load_budget, merge_hyperparameters
from hdt_agent.zoo.datasets import load_dataset
from hdt_agent.zoo.progress import progress
from hdt_agent.zoo.variants import Variant, load_variants
from stable_baselines3.common.callbacks import BaseCallback, CheckpointCallback
from stable_baselines3.common.evaluation import evaluate_policy
from stable_baselines3.common.logger import configure
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env import DummyVecEnv, VecEnv

from hdt_agent import OfflineAgent
from hdt_agent.config import check_context_keep
from hdt_agent.data import TrajectoryDataset
from hdt_agent.data.cache import dataset_fingerprint
from hdt_agent.rollout import flatten_nested

__all__ = ["ALGOS", "RunSpec", "RunIdentityError", "EvaluationLog", "train_run", "evaluate_run",
           "summarize", "collect_results", "export_records", "record_command",
           "recorded_commands", "dataset_facts", "run_dir", "run_identity",
           "recorded_identity", "unnamed_defaults", "identity_differences",
           "identity_key", "finished_result", "relabel_run", "run_timings", "evaluate_agent",
           "evaluation_env", "train_runs", "usable_cores"]

# What a run's record keeps (export_records): its identity, result and every evaluation.
RECORD_FILES = ("config.json", "result.json", "evaluations.jsonl")
UNNAMED_DEFAULTS_FILE = Path(__file__).parent / "configs" / "unnamed_defaults.yml"
COMMANDS_FILE = "commands.txt"
# Every algorithm and variant, from configs/variants.yml (``hdt-zoo algos`` lists them).
ALGOS: dict[str, Variant] = load_variants()


# The paper's numbers for the tasks our datasets mirror: its Tables 1-3 and its data.
PAPER_FILE = Path(__file__).parent / "configs" / "paper.yml"


@functools.cache
def paper_numbers() -> dict[str, Any]:
    """``configs/paper.yml``: ``tasks`` (our dataset id -> the paper's task), ``data`` (task
    -> its data's average episode length and return) and ``tables`` (each with ``title``,
    ``columns``: algorithm -> header, and ``paper``: task -> algorithm -> the paper's value)."""
    return yaml.safe_load(PAPER_FILE.read_text())


def _paper_tables(groups: dict[tuple[str, str], list[dict[str, Any]]]) -> list[str]:
    """The paper's tables, in its shape, for the datasets where two or more of a table's
    algorithms ran: best return, mean ± std over seeds (n), the paper's in brackets; the first
    table also gives our data's average episode length and return beside the paper's."""
    lines = []
    numbers = paper_numbers()
    for number, table in enumerate(numbers["tables"]):
        title, columns, paper = table["title"], table["columns"], table["paper"]
        rows = []
        for dataset_id in sorted({d for d, _ in groups}):
            if sum((dataset_id, algo) in groups for algo in columns) < 2:
                continue
            task = numbers["tasks"].get(dataset_id, "-")
            cells = []
            if number == 0:
                data = next((r["data"] for (d, _), runs in groups.items() if d == dataset_id
                             for r in runs if "data" in r), None)
                theirs = numbers["data"].get(task)
                cells.append((f"{data['mean_length']:.0f} / {data['mean_return']:.1f}"
                              if data else "-") +
                             (f" [{theirs[0]} / {theirs[1]}]" if theirs else ""))
            for algo in columns:
                runs = groups.get((dataset_id, algo))
                best = np.array([r["best_return"] for r in runs]) if runs else None
                ours = f"{best.mean():.1f} ± {best.std():.1f} ({len(runs)})" if runs else "-"
                theirs = paper.get(task, {}).get(algo)
                cells.append(ours + (f" [{theirs:g}]" if theirs is not None else ""))
            rows.append(f"| {dataset_id} | {task} | " + " | ".join(cells) + " |")
        if rows:
            headers = (["data: length / return"] if number == 0 else []) + list(columns.values())
            lines += ["", f"### {title}", "",
                      "| dataset | paper's task | " + " | ".join(headers) + " |",
                      "|---|---|" + "---|" * len(headers), *rows]
    return lines


@dataclasses.dataclass(frozen=True)
class RunSpec:
    """One training run and its evaluation protocol.

    :param algo: a key of :data:`ALGOS`.
    :param dataset: a local Minari dataset id.
    :param seed: seeds the agent, the sampler and the evaluation envs.
    :param total_steps: gradient steps (``None``: the config's ``total_steps``).
    :param eval_freq: evaluate every this many gradient steps (``None``: the config's).
    :param eval_episodes: episodes per evaluation (``None``: the config's).
    :param n_envs: parallel evaluation envs (``None``: one per episode, so episode ``i`` of
        every evaluation starts from reset seed ``seed + i``).
    :param hyperparameters: overrides on top of the config entry and the algorithm's own (a
        tuning trial's choices; a dotted key such as ``"subgoal_options.fallback"`` sets one
        field of a dict option, see :func:`~hdt_agent.zoo.config.merge_hyperparameters`).
    :raises ValueError: for a budget, evaluation frequency or number of episodes or envs
        below 1.
    """

    algo: str
    dataset: str
    seed: int = 0
    total_steps: int | None = None
    eval_freq: int | None = None
    eval_episodes: int | None = None
    n_envs: int | None = None
    hyperparameters: dict[str, Any] | None = None

    def __post_init__(self) -> None:
        # Checked here, before any dataset is read: a bad number fails at once.
        for name in ("total_steps", "eval_freq", "eval_episodes", "n_envs"):
            value = getattr(self, name)
            if value is not None and value < 1:
                raise ValueError(f"RunSpec.{name} must be at least 1, not {value}")


def run_dir(root: str | Path, algo: str, dataset: str, seed: int) -> Path:
    """``root/ALGO/DATASET_seedN`` with the dataset id's slashes made safe."""
    return Path(root) / algo / f"{dataset.replace('/', '_')}_seed{seed}"


class RunIdentityError(ValueError):
    """A run folder holds a run of another identity than the one asked for, or none at all."""


def _json(value: Any) -> Any:
    """``value`` as it reads back from JSON (tuples as lists), so identities compare equal."""
    return json.loads(json.dumps(value))


def run_identity(spec: RunSpec, dataset: Any = None) -> dict[str, Any]:
    """What determines ``spec``'s result: algorithm, dataset id and files, seed, the merged
    hyper-parameters, budget and evaluation settings, as ``config.json`` records them.

    :param spec: the run asked for.
    :param dataset: its ``MinariDataset``, when already loaded (else loaded here).
    :raises KeyError: for an algorithm not in :data:`ALGOS`.
    """
    if spec.algo not in ALGOS:
        raise KeyError(f"unknown algorithm {spec.algo!r}; choose from {sorted(ALGOS)}")
    variant = ALGOS[spec.algo]
    # Every field of the agent's config, its library default where nothing sets it: a changed
    # default then changes the identity, so no rerun takes an old run for its own.
    table = merge_hyperparameters(dataclasses.asdict(variant.agent_class.config_class()),
                                  variant.hyperparameters(spec.dataset),
                                  spec.hyperparameters or {})
    budget = load_budget(variant.config_name, spec.dataset)
    total = spec.total_steps or budget.get("total_steps", 10_000)
    episodes = spec.eval_episodes or budget.get("eval_episodes", 10)
    context_length = table["context_length"]
    # Cached acting, the context restarting from its last 3K/4 steps: 2-4x faster evaluations
    # at the sliding window's return (paired differences within noise on 6 maze runs; from
    # the last K/2 two of the six fell 13-28, zoo/results/evaluation/); K is the sliding window.
    context_keep = budget.get("eval_context_keep", max(1, 3 * context_length // 4))
    return _json({
        "algo": spec.algo, "dataset": spec.dataset,
        "dataset_files": dataset_fingerprint(dataset or load_dataset(spec.dataset)),
        "seed": spec.seed, "hyperparameters": table, "total_steps": total,
        "eval_freq": spec.eval_freq or budget.get("eval_freq", max(1, total // 10)),
        "eval_episodes": episodes, "eval_envs": spec.n_envs or episodes,
        "eval_context_keep": context_keep})


@functools.cache
def unnamed_defaults() -> dict[str, dict[str, Any]]:
    """Per config name (``"hdt"``, ``"dt"``, ``"bc"``), the values a record's unnamed
    hyper-parameters ran at: ``configs/unnamed_defaults.yml``, the library defaults of the days
    when an identity named only what the config files gave."""
    return yaml.safe_load(UNNAMED_DEFAULTS_FILE.read_text())


def recorded_identity(folder: str | Path) -> dict[str, Any] | None:
    """The identity a run folder's ``config.json`` records (``None`` without one). A folder
    written before identities were recorded gives what its ``config.json`` says, without the
    dataset's files, which it never recorded, and its ``eval_context_keep`` as ``None`` (the
    sliding window) if it is older than that. Hyper-parameters a record does not name (it
    predates identities naming every field) are the ones it ran at (:func:`unnamed_defaults`),
    for an algorithm :data:`ALGOS` still knows."""
    path = Path(folder) / "config.json"
    if not path.exists():
        return None
    config = json.loads(path.read_text())
    spec = config["spec"]
    identity = {"algo": spec["algo"], "dataset": spec["dataset"],
                "dataset_files": config.get("dataset_files"), "seed": spec["seed"],
                **{key: config.get(key) for key in ("hyperparameters", "total_steps",
                                                    "eval_freq", "eval_episodes", "eval_envs",
                                                    "eval_context_keep")}}
    if spec["algo"] in ALGOS and isinstance(identity["hyperparameters"], dict):
        unnamed = unnamed_defaults()[ALGOS[spec["algo"]].config_name]
        identity["hyperparameters"] = {**unnamed, **identity["hyperparameters"]}
    return identity


def identity_differences(recorded: dict[str, Any], asked: dict[str, Any],
                         ignore: Sequence[str] = ()) -> list[str]:
    """What differs between a recorded and an asked identity, one ``key: there != asked`` per
    field (hyper-parameters one by one). A ``dataset_files`` a folder never recorded is not
    compared; every other field is.

    :param recorded: from :func:`recorded_identity`.
    :param asked: from :func:`run_identity`.
    :param ignore: fields left out of the comparison.
    """
    differences = []
    for key in asked:
        if key in ignore or (key == "dataset_files" and recorded.get(key) is None):
            continue
        there, here = recorded.get(key), asked[key]
        if key == "hyperparameters" and isinstance(there, dict):
            differences += [f"{name}: {there.get(name, '(unset)')!r} there, "
                            f"{here.get(name, '(unset)')!r} asked"
                            for name in sorted(set(there) | set(here))
                            if there.get(name, "(unset)") != here.get(name, "(unset)")]
        elif there != here:
            differences.append(f"{key}: {there!r} there, {here!r} asked")
    return differences


def identity_key(identity: dict[str, Any]) -> str:
    """A short hash of an identity without its seed: the runs of one table row share it."""
    rest = {k: v for k, v in identity.items() if k != "seed"}
    return hashlib.sha256(json.dumps(rest, sort_keys=True).encode()).hexdigest()[:10]


def evaluation_env(dataset: Any, n_envs: int, agent: OfflineAgent) -> VecEnv:
    """``n_envs`` copies of ``dataset``'s (a ``MinariDataset``) eval env, each in a
    ``Monitor``, as one ``DummyVecEnv`` wrapped as ``agent`` acts on it."""
    def make() -> Monitor:
        return Monitor(flatten_nested(dataset.recover_environment(eval_env=True)))

    env = DummyVecEnv([make] * n_envs)
    return agent.wrap_env(env)


def evaluate_agent(agent: OfflineAgent, env: VecEnv, n_episodes: int, seed: int,
                   context_keep: int | None = None) -> tuple[list[float], list[int]]:
    """Play ``n_episodes`` episodes with SB3's ``evaluate_policy``: their returns and lengths.

    ``env`` is seeded first (its env ``i`` with ``seed + i``), so with as many envs as
    episodes episode ``i`` starts from reset seed ``seed + i`` and the result equals playing
    the episodes one by one, each on one env seeded so; with fewer envs, an env's later
    episodes start where its random generator has got to.

    :param agent: the agent, acting deterministically.
    :param env: from :func:`evaluation_env`.
    :param n_episodes: episodes in all.
    :param seed: the env's seed.
    :param context_keep: acts with this ``context_keep`` (cached acting, see
        :class:`~hdt_agent.rollout.RolloutContext`) instead of the agent's own.
    """
    own = agent.context_keep
    if context_keep is not None:
        agent.context_keep = check_context_keep(context_keep, agent.config.context_length)
    env.seed(seed)
    agent.reset()
    try:
        returns, lengths = evaluate_policy(agent, env, n_eval_episodes=n_episodes,
                                           return_episode_rewards=True)
    finally:
        agent.context_keep = own
        agent.reset()
    return [float(r) for r in returns], [int(n) for n in lengths]


class EvaluationLog(BaseCallback):
    """Evaluates every ``eval_freq`` gradient steps and appends the episodes to a JSONL file.

    The env is re-seeded before every evaluation, so every evaluation of every run of a seed
    plays the same start states. The file survives interruptions (unlike SB3's
    ``EvalCallback``'s ``evaluations.npz``, which a resumed run would overwrite). An agent
    that acts with averaged weights (``ema_decay``) plays the same episodes with its trained
    weights too (``returns_trained``), so one run shows what the average changes.

    :param env: the evaluation VecEnv.
    :param path: the JSONL file.
    :param eval_freq: gradient steps between evaluations.
    :param n_episodes: episodes per evaluation.
    :param seed: evaluation seed.
    :param on_record: called with each record made during training (e.g. to report it to an
        Optuna trial, which may stop the run by raising ``optuna.TrialPruned``).
    :param context_keep: the agent acts with this ``context_keep`` in evaluations (``None``:
        its own), see :func:`evaluate_agent`.
    """

    def __init__(self, env: VecEnv, path: Path, eval_freq: int, n_episodes: int,
                 seed: int, on_record: Callable[[dict[str, Any]], None] | None = None,
                 context_keep: int | None = None) -> None:
        super().__init__()
        self.env, self.path = env, path
        self.eval_freq, self.n_episodes, self.seed = eval_freq, n_episodes, seed
        self.on_record = on_record
        self.context_keep = context_keep
        self.seconds = 0.0  # spent evaluating, in all

    def evaluate(self, agent: OfflineAgent) -> dict[str, Any]:
        """Run one evaluation of ``agent`` and return its record (also appended to the file)."""
        start = time.perf_counter()
        returns, lengths = self._play(agent)
        record = {"step": agent.num_timesteps, "returns": returns, "lengths": lengths}
        if getattr(agent, "average", None) is not None:
            agent.act_with_average = False
            try:
                record["returns_trained"], _ = self._play(agent)
            finally:
                agent.act_with_average = True
        with self.path.open("a") as file:
            file.write(json.dumps(record) + "\n")
        self.seconds += time.perf_counter() - start
        return record

    def _play(self, agent: OfflineAgent) -> tuple[list[float], list[int]]:
        return evaluate_agent(agent, self.env, self.n_episodes, self.seed, self.context_keep)

    def _on_step(self) -> bool:
        if self.num_timesteps % self.eval_freq == 0:
            record = self.evaluate(self.model)
            self.logger.record("eval/mean_reward", float(np.mean(record["returns"])))
            self.logger.record("eval/mean_ep_length", float(np.mean(record["lengths"])))
            if self.on_record is not None:
                self.on_record(record)
        return True


def read_evaluations(path: Path, up_to: int | None = None) -> list[dict[str, Any]]:
    """The evaluation records of a run, optionally only those at or before step ``up_to``."""
    if not path.exists():
        return []
    records = [json.loads(line) for line in path.read_text().splitlines() if line.strip()]
    return [r for r in records if up_to is None or r["step"] <= up_to]


def _latest_checkpoint(folder: Path) -> tuple[Path, int] | None:
    found = [(p, int(m.group(1))) for p in folder.glob("model_*_steps.zip")
             if (m := re.match(r"model_(\d+)_steps\.zip", p.name))]
    return max(found, key=lambda item: item[1]) if found else None


def _holds_run(folder: Path) -> bool:
    """Whether a run folder holds a finished run or a checkpoint to resume."""
    return (folder / "result.json").exists() or \
        _latest_checkpoint(folder / "checkpoints") is not None


def _read_result(folder: Path, identity: dict[str, Any]) -> dict[str, Any]:
    """A finished run's ``result.json`` with the key of its identity."""
    return {**json.loads((folder / "result.json").read_text()), "identity": identity_key(identity)}


def finished_result(spec: RunSpec, root: str | Path = "logs") -> dict[str, Any] | None:
    """The result of ``spec``'s run under ``root`` when its folder holds a finished run of the
    identity ``spec`` asks for; ``None`` otherwise (unfinished, or another budget or config).

    :param spec: the run asked for.
    :param root: the logs folder.
    """
    folder = run_dir(root, spec.algo, spec.dataset, spec.seed)
    recorded = recorded_identity(folder)
    if recorded is None or not (folder / "result.json").exists():
        return None
    identity = run_identity(spec)
    return None if identity_differences(recorded, identity) else _read_result(folder, identity)


def _check_folder(folder: Path, identity: dict[str, Any], overwrite: bool) -> bool:
    """Whether ``folder`` holds a run of ``identity`` (to return or resume); a run of another
    identity raises :class:`RunIdentityError`, or with ``overwrite`` is deleted."""
    if not _holds_run(folder):
        return False
    recorded = recorded_identity(folder)
    differences = (["no config.json"] if recorded is None
                   else identity_differences(recorded, identity))
    if not differences:
        return True
    if not overwrite:
        raise RunIdentityError(
            f"{folder} holds a run of another identity ({'; '.join(differences)}): give "
            "another --root, or --overwrite to discard that run and start afresh")
    shutil.rmtree(folder)
    return False


def train_run(spec: RunSpec, root: str | Path = "logs", progress_bar: bool = True,
              verbose: int = 0,
              on_evaluation: Callable[[dict[str, Any]], None] | None = None,
              overwrite: bool = False) -> dict[str, Any]:
    """Train and evaluate one run, resuming or skipping it as its folder says.

    :param spec: what to run.
    :param root: the logs folder.
    :param progress_bar: show a progress bar over gradient steps.
    :param verbose: 1 also logs to stdout.
    :param on_evaluation: called with each evaluation record during training (see
        :class:`EvaluationLog`).
    :param overwrite: discard a run of another identity found in the run's folder, instead of
        raising.
    :return: the run's result (also in ``result.json``), with its ``identity`` key (see
        :func:`identity_key`).
    :raises RunIdentityError: when the folder holds a run of another identity (naming what
        differs) and ``overwrite`` is off.
    """
    folder = run_dir(root, spec.algo, spec.dataset, spec.seed)
    clock = time.perf_counter()
    dataset = load_dataset(spec.dataset)
    seconds = {"load": time.perf_counter() - clock}
    identity = run_identity(spec, dataset)
    if _check_folder(folder, identity, overwrite) and (folder / "result.json").exists():
        return _read_result(folder, identity)
    variant = ALGOS[spec.algo]
    table = identity["hyperparameters"]
    total, eval_freq = identity["total_steps"], identity["eval_freq"]
    episodes, n_envs = identity["eval_episodes"], identity["eval_envs"]
    context_keep = identity["eval_context_keep"]
    checkpoint_freq = load_budget(variant.config_name, spec.dataset).get("checkpoint_freq",
                                                                        eval_freq)
    folder.mkdir(parents=True, exist_ok=True)

    clock = time.perf_counter()
    latest = _latest_checkpoint(folder / "checkpoints")
    if latest is None:
        agent = variant.agent_class(dataset, seed=spec.seed, verbose=verbose, **table)
        (folder / "evaluations.jsonl").unlink(missing_ok=True)
    else:
        agent = variant.agent_class.load(latest[0], dataset=dataset, verbose=verbose,
                                         precision=table.get("precision", "fp32"))
        kept = read_evaluations(folder / "evaluations.jsonl", up_to=latest[1])
        (folder / "evaluations.jsonl").write_text("".join(json.dumps(r) + "\n" for r in kept))
    (folder / "config.json").write_text(json.dumps(
        {"spec": dataclasses.asdict(spec), "dataset_files": identity["dataset_files"],
         **{key: identity[key] for key in ("hyperparameters", "total_steps", "eval_freq",
                                           "eval_episodes", "eval_envs", "eval_context_keep")}},
        indent=2))
    env = evaluation_env(dataset, n_envs, agent)
    agent.set_logger(configure(str(folder), ["csv", "stdout"] if verbose else ["csv"]))
    evaluations = EvaluationLog(env, folder / "evaluations.jsonl", eval_freq, episodes, spec.seed,
                                on_record=on_evaluation, context_keep=context_keep)
    checkpoints = CheckpointCallback(checkpoint_freq, str(folder / "checkpoints"), "model")
    seconds["setup"] = time.perf_counter() - clock  # the agent (sub-goal labels) and the envs
    clock = time.perf_counter()
    if agent.num_timesteps < total:
        agent.learn(total - agent.num_timesteps, callback=[evaluations, checkpoints],
                    reset_num_timesteps=False, progress_bar=progress_bar,
                    log_interval=max(1, eval_freq // 5))
    records = read_evaluations(folder / "evaluations.jsonl")
    if not records or records[-1]["step"] != agent.num_timesteps:
        records.append(evaluations.evaluate(agent))
    seconds["train"] = time.perf_counter() - clock - evaluations.seconds
    seconds["evaluate"] = evaluations.seconds
    clock = time.perf_counter()
    agent.save(folder / "final_model.zip")
    means = [float(np.mean(r["returns"])) for r in records]
    best = int(np.argmax(means))
    result = {"algo": spec.algo, "dataset": spec.dataset, "seed": spec.seed,
              "identity": identity_key(identity), "steps": agent.num_timesteps,
              "best_return": means[best],
              "best_step": records[best]["step"], "final_return": means[-1],
              "curve": [[r["step"], m] for r, m in zip(records, means, strict=True)],
              **dataset_facts(dataset)}
    if all("returns_trained" in r for r in records):
        trained = [float(np.mean(r["returns_trained"])) for r in records]
        result.update(best_return_trained=max(trained), final_return_trained=trained[-1])
    (folder / "result.json").write_text(json.dumps(result, indent=2))
    # Wall times apart from result.json, which stays a function of the seed alone; a resumed
    # run's cover its last part.
    seconds["write"] = time.perf_counter() - clock
    (folder / "timings.json").write_text(json.dumps(
        {k: round(v, 2) for k, v in seconds.items()}, indent=2))
    return result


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


def evaluate_run(folder: str | Path, n_episodes: int = 10, seed: int = 0,
                 n_envs: int = 10) -> tuple[float, float]:
    """Evaluate a run's ``final_model.zip`` on its dataset's eval env: (mean, std) return,
    acting as the run's own evaluations did (its ``eval_context_keep``; runs older than it
    used the sliding window).

    :param folder: a run folder written by :func:`train_run`.
    :param n_episodes: evaluation episodes.
    :param seed: evaluation seed.
    :param n_envs: parallel envs.
    :raises RunIdentityError: when ``folder`` holds no finished run.
    """
    folder = Path(folder)
    if not (folder / "config.json").exists() or not (folder / "final_model.zip").exists():
        raise RunIdentityError(f"{folder} holds no finished run (no config.json and "
                               "final_model.zip): give a folder that `zoo train` wrote")
    config = json.loads((folder / "config.json").read_text())
    spec = config["spec"]
    agent = ALGOS[spec["algo"]].agent_class.load(folder / "final_model.zip")
    env = evaluation_env(load_dataset(spec["dataset"]), n_envs, agent)
    returns, _ = evaluate_agent(agent, env, n_episodes, seed, config.get("eval_context_keep"))
    return float(np.mean(returns)), float(np.std(returns))


def relabel_run(folder: str | Path, algo: str, root: str | Path = "logs") -> Path:
    """Copy a finished run to the folder of variant ``algo``, which must give it the same
    identity (same merged hyper-parameters, budget and evaluation), as when a variant is
    defined after the run that measured it: the one checked way to relabel runs.

    :param folder: a finished run folder.
    :param algo: the variant it is also a run of (a key of :data:`ALGOS`).
    :param root: the logs folder the copy goes under (``root/ALGO/DATASET_seedN``).
    :return: the new folder.
    :raises RunIdentityError: when ``folder`` holds no finished run, when ``algo`` would give
        it another identity (naming what differs), or when the target folder holds a run.
    """
    folder = Path(folder)
    recorded = recorded_identity(folder)
    if recorded is None or not (folder / "result.json").exists():
        raise RunIdentityError(f"{folder} holds no finished run (no config.json and "
                               "result.json)")
    config = json.loads((folder / "config.json").read_text())
    spec = RunSpec(**{**config["spec"], "algo": algo})
    asked = run_identity(spec)
    differences = identity_differences(recorded, asked, ignore=("algo",))
    if differences:
        raise RunIdentityError(f"{folder} is not a run of {algo!r}: " + "; ".join(differences))
    target = run_dir(root, algo, spec.dataset, spec.seed)
    if _holds_run(target):
        raise RunIdentityError(f"{target} already holds a run")
    shutil.copytree(folder, target, dirs_exist_ok=True)
    (target / "config.json").write_text(json.dumps(
        {**config, "spec": dataclasses.asdict(spec), "dataset_files": asked["dataset_files"],
         "relabelled_from": str(folder)}, indent=2))
    result = json.loads((folder / "result.json").read_text())
    (target / "result.json").write_text(json.dumps(
        {**result, "algo": algo, "identity": identity_key(asked)}, indent=2))
    return target


def dataset_facts(dataset: Any) -> dict[str, Any]:
    """What a table says about a ``MinariDataset`` beside a run's returns, recorded in
    ``result.json`` so that the table can be made without the dataset:
    ``reference_scores`` (``[ref_min_score, ref_max_score]``, ``None`` where it has none) and
    ``data`` (episodes, mean length, mean episode return)."""
    metadata = dataset.storage.metadata
    scores = (None if metadata.get("ref_min_score") is None or
              metadata.get("ref_max_score") is None else
              [float(metadata["ref_min_score"]), float(metadata["ref_max_score"])])
    returns = TrajectoryDataset.from_minari(dataset).episode_returns()  # cached after once
    return {"reference_scores": scores,
            "data": {"episodes": int(dataset.total_episodes),
                     "mean_length": float(dataset.total_steps / dataset.total_episodes),
                     "mean_return": float(returns.mean())}}


def record_command(root: str | Path, command: str) -> None:
    """Add ``command`` to ``root/commands.txt`` (once): the commands that made a root's runs,
    which :func:`summarize` lists under its table."""
    path = Path(root) / COMMANDS_FILE
    path.parent.mkdir(parents=True, exist_ok=True)
    known = path.read_text().splitlines() if path.exists() else []
    if command not in known:
        path.write_text("".join(line + "\n" for line in [*known, command]))


def recorded_commands(roots: Sequence[str | Path]) -> list[str]:
    """The commands of :func:`record_command` under ``roots``, in order, each once."""
    commands: list[str] = []
    for root in roots:
        path = Path(root) / COMMANDS_FILE
        lines = path.read_text().splitlines() if path.exists() else []
        commands += [line for line in lines if line.strip() and line not in commands]
    return commands


def _finished_runs(roots: Sequence[str | Path], algos: Sequence[str] | None,
                   datasets: Sequence[str] | None) -> Iterator[tuple[Path, Path, dict[str, Any]]]:
    """``(root, folder, result)`` of every finished run under ``roots``
    (``ROOT/ALGO/RUN/result.json``) of the given algorithms and datasets (``None``: all)."""
    for root in roots:
        for path in sorted(Path(root).glob("*/*/result.json")):
            result = json.loads(path.read_text())
            if (algos is None or result["algo"] in algos) and \
                    (datasets is None or result["dataset"] in datasets):
                yield Path(root), path.parent, result


def _with_local_facts(results: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    """``results``, those written before ``result.json`` recorded :func:`dataset_facts` given
    them from the local dataset (read once per dataset), or left as they are where it is not
    on this machine."""
    facts: dict[str, dict[str, Any] | None] = {}
    for dataset_id in {r["dataset"] for r in results if "data" not in r}:
        try:
            facts[dataset_id] = dataset_facts(load_dataset(dataset_id))
        except FileNotFoundError:
            facts[dataset_id] = None
    return [r if "data" in r or facts[r["dataset"]] is None else {**r, **facts[r["dataset"]]}
            for r in results]


def collect_results(roots: Sequence[str | Path], algos: Sequence[str] | None = None,
                    datasets: Sequence[str] | None = None) -> list[dict[str, Any]]:
    """The results of every finished run under ``roots`` (``ROOT/ALGO/RUN/result.json``),
    whichever command made it, each with the identity key its ``config.json`` records.

    :param roots: run roots (``--root`` of ``benchmark``) or records folders
        (:func:`export_records`).
    :param algos: keep only these algorithms (``None``: all).
    :param datasets: keep only these dataset ids (``None``: all).
    """
    results = []
    for _, folder, result in _finished_runs(roots, algos, datasets):
        identity = recorded_identity(folder)
        if identity is not None:
            result["identity"] = identity_key(identity)
        results.append(result)
    return results


def export_records(roots: Sequence[str | Path], destination: str | Path,
                   algos: Sequence[str] | None = None,
                   datasets: Sequence[str] | None = None) -> int:
    """Copy the record of every finished run under ``roots`` (:data:`RECORD_FILES`, a few kB,
    no model) to ``destination/ALGO/RUN/``, with the roots' commands, so its table can be
    remade without the runs (``zoo summarize DESTINATION``). The dataset's facts missing from an
    older ``result.json`` (:func:`dataset_facts`) are added from the local dataset.

    :return: the number of runs copied.
    :raises RunIdentityError: when ``destination`` holds a record of another identity for a
        run (it is never overwritten).
    """
    destination = Path(destination)
    runs = list(_finished_runs(roots, algos, datasets))
    completed = _with_local_facts([result for _, _, result in runs])
    for (root, folder, result), complete in zip(runs, completed, strict=True):
        target = destination / folder.relative_to(root)
        recorded, there = recorded_identity(folder), recorded_identity(target)
        if there is not None and recorded is not None and \
                identity_key(there) != identity_key(recorded):
            raise RunIdentityError(f"{target} holds a record of another identity than "
                                   f"{folder}: " + "; ".join(
                                       identity_differences(there, recorded)))
        target.mkdir(parents=True, exist_ok=True)
        for name in RECORD_FILES:
            if (folder / name).exists():
                shutil.copy2(folder / name, target / name)
        if complete is not result:  # written before result.json recorded the facts
            (target / "result.json").write_text(json.dumps(complete, indent=2))
    for command in recorded_commands(roots):
        record_command(destination, command)
    return len(runs)


def _normalised(runs: Sequence[dict[str, Any]], key: str) -> np.ndarray | None:
    """``key`` of ``runs`` normalised with their recorded reference scores (D4RL's
    ``(x - random) / (expert - random)``, as ``minari.get_normalized_score``), ``None`` where
    a run has none."""
    if any(run.get("reference_scores") is None for run in runs):
        return None
    return np.array([(run[key] - run["reference_scores"][0]) /
                     (run["reference_scores"][1] - run["reference_scores"][0]) for run in runs])


def summarize(results: Sequence[dict[str, Any]], out_dir: str | Path,
              command: str, made_by: Sequence[str] = ()) -> Path:
    """Write ``RESULTS.md`` (mean ± std over seeds, raw and normalised) and curve PNGs.

    :param results: run results from :func:`train_run`.
    :param out_dir: where ``RESULTS.md`` and the figures go.
    :param command: the command that produced the results, written beside the table.
    :param made_by: the commands that trained the runs, when ``command`` only tabulated them
        (``zoo summarize``), listed under it.
    :return: the path of ``RESULTS.md``.
    :raises RunIdentityError: when the seeds of one row had different identities (another
        budget, config or dataset): a row never mixes them.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    groups: dict[tuple[str, str], list[dict[str, Any]]] = {}
    for result in _with_local_facts(results):
        groups.setdefault((result["dataset"], result["algo"]), []).append(result)
    for (dataset_id, algo), runs in groups.items():
        keys = sorted({str(r.get("identity")) for r in runs})
        if len(keys) > 1:
            raise RunIdentityError(f"the runs of {algo} on {dataset_id} had different "
                                   f"identities {keys}: a table row never mixes them")
    rows = dict(groups)
    for (dataset_id, algo), runs in groups.items():
        if all("best_return_trained" in r for r in runs):  # what the weight average changes
            rows[dataset_id, f"{algo} (trained weights)"] = [
                {**r, "best_return": r["best_return_trained"],
                 "final_return": r["final_return_trained"]} for r in runs]
    lines = ["# Results", "", f"Produced by `{command}`.", ""]
    if made_by:
        lines += ["The runs were trained by:", "", *[f"- `{c}`" for c in made_by], ""]
    lines += [
             "Best: the best evaluation during training (the paper's protocol); final: the last.",
             "Mean ± std over seeds; normalised with the dataset's reference scores (random 0, "
             "expert 1: `minari.get_normalized_score`'s formula). Identity: "
             "the seeds of a row share it (the same dataset files, hyper-parameters, budget and "
             "evaluation; `zoo/benchmark.py`'s `identity_key`).", "",
             "| dataset | algo | seeds | steps | best return | final return | best normalised "
             "| final normalised | identity |", "|---|---|---|---|---|---|---|---|---|"]
    for (dataset_id, algo), runs in sorted(rows.items()):
        best = np.array([r["best_return"] for r in runs])
        final = np.array([r["final_return"] for r in runs])
        norm_best, norm_final = _normalised(runs, "best_return"), _normalised(runs, "final_return")
        normalised = ("- | -" if norm_best is None or norm_final is None else
                      f"{norm_best.mean():.2f} ± {norm_best.std():.2f} | "
                      f"{norm_final.mean():.2f} ± {norm_final.std():.2f}")
        lines.append(f"| {dataset_id} | {algo} | {len(runs)} | {runs[0]['steps']} | "
                     f"{best.mean():.2f} ± {best.std():.2f} | {final.mean():.2f} ± "
                     f"{final.std():.2f} | {normalised} | {runs[0].get('identity', '-')} |")
    paper_tables = _paper_tables(groups)
    if paper_tables:
        lines += ["", "## In the paper's shape", "",
                  "Best return during training, mean ± std over seeds (number of seeds); the "
                  "paper's value, at 100k steps, in brackets where it has the task."]
        lines += paper_tables
    for dataset_id in sorted({d for d, _ in groups}):
        figure, axis = plt.subplots(figsize=(6, 4))
        for (d, algo), runs in sorted(groups.items()):
            if d != dataset_id:
                continue
            steps = [s for s, _ in runs[0]["curve"]]
            curves = np.array([[m for _, m in r["curve"]][: len(steps)] for r in runs])
            mean, std = curves.mean(axis=0), curves.std(axis=0)
            axis.plot(steps, mean, label=algo)
            axis.fill_between(steps, mean - std, mean + std, alpha=0.2)
        axis.set_xlabel("gradient steps")
        axis.set_ylabel("evaluation return")
        axis.set_title(dataset_id)
        axis.legend()
        figure.tight_layout()
        name = f"curve_{dataset_id.replace('/', '_')}.png"
        figure.savefig(out_dir / name, dpi=100)
        plt.close(figure)
        lines += ["", f"![{dataset_id}]({name})"]
    path = out_dir / "RESULTS.md"
    path.write_text("\n".join(lines) + "\n")
    return path
