"""One run of the zoo: train and evaluate an (algorithm, dataset, seed), resumably.

Each run lives in ``ROOT/ALGO/DATASET_seedN/`` (:func:`run_dir`)::

    config.json         the run's identity (:mod:`hdt_agent.zoo.identity`)
    progress.csv        SB3 logger output (training losses, learning rate, evaluations)
    evaluations.jsonl   one line per evaluation: step, episode returns and lengths
    checkpoints/        agent files every ``checkpoint_freq`` steps (resume from the latest)
    final_model.zip     the trained agent
    result.json         best and final evaluation; its presence marks the run finished
    timings.json        wall seconds loading, setting up, training, evaluating and writing

A rerun with the same identity skips a finished run and continues an interrupted one from its
latest checkpoint; a folder that holds a run of another identity is refused
(:class:`~hdt_agent.zoo.identity.RunIdentityError`, naming what differs) unless ``overwrite``
discards it, so a changed budget or config never returns, or resumes into, a stale run.
"""

from __future__ import annotations

import json
import re
import shutil
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from hdt_agent.zoo.datasets import load_dataset
from hdt_agent.zoo.evaluation import EvaluationLog, evaluate_agent, evaluation_env, read_evaluations
from hdt_agent.zoo.identity import (
    RunIdentityError,
    RunSpec,
    identity_differences,
    identity_key,
    recorded_identity,
    run_identity,
    spec_record,
)
from hdt_agent.zoo.records import dataset_facts, with_train_seconds
from hdt_agent.zoo.variants import ALGOS
from stable_baselines3.common.callbacks import CheckpointCallback
from stable_baselines3.common.logger import configure

__all__ = ["run_dir", "finished_result", "train_run", "evaluate_run", "relabel_run"]


def run_dir(root: str | Path, algo: str, dataset: str, seed: int) -> Path:
    """``root/ALGO/DATASET_seedN`` with the dataset id's slashes made safe."""
    return Path(root) / algo / f"{dataset.replace('/', '_')}_seed{seed}"


def _latest_checkpoint(folder: Path) -> tuple[Path, int] | None:
    found = [(p, int(m.group(1))) for p in folder.glob("model_*_steps.zip")
             if (m := re.match(r"model_(\d+)_steps\.zip", p.name))]
    return max(found, key=lambda item: item[1]) if found else None


def _holds_run(folder: Path) -> bool:
    """Whether a run folder holds a finished run or a checkpoint to resume."""
    return (folder / "result.json").exists() or \
        _latest_checkpoint(folder / "checkpoints") is not None


def _read_result(folder: Path, identity: dict[str, Any]) -> dict[str, Any]:
    """A finished run's ``result.json`` with the key of its identity and, from its
    ``timings.json`` where it has one, its training wall seconds (``train_seconds``)."""
    return with_train_seconds({**json.loads((folder / "result.json").read_text()),
                               "identity": identity_key(identity)}, folder)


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
        :func:`identity_key`) and its training wall seconds (``train_seconds``).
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
    checkpoint_freq = variant.run_budget(spec.dataset).get("checkpoint_freq", eval_freq)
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
        {"spec": spec_record(spec), "dataset_files": identity["dataset_files"],
         **{key: identity[key] for key in ("hyperparameters", "total_steps", "eval_freq",
                                           "eval_episodes", "eval_envs", "eval_context_keep",
                                           "eval_seed") if key in identity}},
        indent=2))
    env = evaluation_env(dataset, n_envs, agent)
    agent.set_logger(configure(str(folder), ["csv", "stdout"] if verbose else ["csv"]))
    evaluations = EvaluationLog(env, folder / "evaluations.jsonl", eval_freq, episodes,
                                identity.get("eval_seed", spec.seed),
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
    if latest is not None:  # its train seconds cover the steps after this one only
        seconds["resumed_at"] = latest[1]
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
        result.update(best_return_trained=max(trained), final_return_trained=trained[-1],
                      curve_trained=[[r["step"], m] for r, m in zip(records, trained,
                                                                    strict=True)])
    (folder / "result.json").write_text(json.dumps(result, indent=2))
    # Wall times apart from result.json, which stays a function of the seed alone.
    seconds["write"] = time.perf_counter() - clock
    (folder / "timings.json").write_text(json.dumps(
        {k: round(v, 2) for k, v in seconds.items()}, indent=2))
    return with_train_seconds(result, folder)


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
        {**config, "spec": spec_record(spec), "dataset_files": asked["dataset_files"],
         "relabelled_from": str(folder)}, indent=2))
    result = json.loads((folder / "result.json").read_text())
    (target / "result.json").write_text(json.dumps(
        {**result, "algo": algo, "identity": identity_key(asked)}, indent=2))
    return target
