"""A run's record: the few kB of it that its table needs, and the folders that keep them.

A finished run's record is its ``config.json`` (identity), ``result.json`` (best and final
evaluation, the learning curve, the dataset's facts), ``evaluations.jsonl`` (every episode) and,
where the run wrote one, ``timings.json`` (its wall seconds: the tables' training wall-clock).
:func:`export_records` copies records to a folder that can be committed, with the commands that
made them (``commands.txt``), and :func:`collect_results` reads them back on any machine, so
``zoo summarize`` remakes a table without the runs' models or datasets.
"""

from __future__ import annotations

import json
import shlex
import shutil
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

from hdt_agent.zoo.datasets import load_dataset, resolve_dataset_id
from hdt_agent.zoo.identity import (
    RunIdentityError,
    identity_differences,
    identity_key,
    recorded_identity,
)

from hdt_agent.data import TrajectoryDataset

__all__ = ["RECORD_FILES", "commands_that_trained", "dataset_facts", "record_command",
           "recorded_commands",
           "collect_results", "export_records", "with_local_facts", "with_train_seconds"]

#: What a run's record keeps (:func:`export_records`): its identity, result, evaluations and
#: wall times (runs recorded before timings.json have none).
RECORD_FILES = ("config.json", "result.json", "evaluations.jsonl", "timings.json")
COMMANDS_FILE = "commands.txt"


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
    which a table lists under its own command."""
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


def _option_values(words: list[str], option: str) -> list[str]:
    """The values after ``option`` in a command's words, up to the next option."""
    if option not in words:
        return []
    values = []
    for word in words[words.index(option) + 1:]:
        if word.startswith("--"):
            break
        values.append(word)
    return values


def commands_that_trained(commands: Sequence[str],
                          results: Sequence[dict[str, Any]]) -> list[str]:
    """The ``commands`` that trained some of ``results``: a benchmark command that names
    algorithms (``--algos``) or datasets (``--datasets``, aliases too) none of the results has
    trained none of them (a records folder shared by several tables lists every command).

    :param commands: e.g. :func:`recorded_commands`'s.
    :param results: the runs a table shows.
    """
    algos = {r["algo"] for r in results}
    datasets = {r["dataset"] for r in results}
    kept = []
    for command in commands:
        words = shlex.split(command)
        named_algos = set(_option_values(words, "--algos"))
        named_datasets = {resolve_dataset_id(d) for d in _option_values(words, "--datasets")}
        if (not named_algos or named_algos & algos) and (
                not named_datasets or named_datasets & datasets):
            kept.append(command)
    return kept


def with_train_seconds(result: dict[str, Any], folder: Path) -> dict[str, Any]:
    """``result`` with the training wall seconds of the run in ``folder`` (``train_seconds``)
    where it wrote a ``timings.json`` and was not resumed (a resumed run's cover its last part
    only, so it has none)."""
    path = folder / "timings.json"
    timings = json.loads(path.read_text()) if path.exists() else {}
    if "train" in timings and "resumed_at" not in timings:
        result["train_seconds"] = timings["train"]
    return result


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


def with_local_facts(results: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    """``results``, those written before ``result.json`` recorded :func:`dataset_facts` given
    them from the local dataset (read once per dataset), or left as they are where it is not
    on this machine."""
    facts: dict[str, dict[str, Any] | None] = {}
    for dataset_id in {r["dataset"] for r in results if "data" not in r}:
        try:
            facts[dataset_id] = dataset_facts(load_dataset(dataset_id))
        except FileNotFoundError:
            facts[dataset_id] = None
    completed = []
    for result in results:
        found = None if "data" in result else facts[result["dataset"]]
        completed.append(result if found is None else {**result, **found})
    return completed


def collect_results(roots: Sequence[str | Path], algos: Sequence[str] | None = None,
                    datasets: Sequence[str] | None = None) -> list[dict[str, Any]]:
    """The results of every finished run under ``roots`` (``ROOT/ALGO/RUN/result.json``),
    whichever command made it, each with the identity key its ``config.json`` records and,
    where it has a ``timings.json``, its training wall seconds (``train_seconds``).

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
        results.append(with_train_seconds(result, folder))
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
    completed = with_local_facts([result for _, _, result in runs])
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
