"""What a run is: :class:`RunSpec` asks for one, and its identity says what decides its result.

A run's identity (:func:`run_identity`) is its algorithm, its dataset and the dataset's files,
its seed, the merged hyper-parameters (every field of the agent's config, its library default
where no config file sets it), the budget and the evaluation settings; ``config.json`` records
it. Two runs of one identity give the same result on one machine, so a rerun may return or
resume a recorded run of its identity and must refuse any other (:class:`RunIdentityError`,
naming what differs). The seeds of one table row share an identity without its seed
(:func:`identity_key`).
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import yaml
from hdt_agent.zoo.config import merge_hyperparameters
from hdt_agent.zoo.datasets import load_dataset
from hdt_agent.zoo.variants import ALGOS

from hdt_agent.data.cache import dataset_fingerprint

__all__ = ["RunSpec", "RunIdentityError", "run_identity", "run_hyperparameters",
           "unnamed_defaults", "recorded_identity", "identity_differences", "identity_key",
           "spec_record"]

UNNAMED_DEFAULTS_FILE = Path(__file__).parent / "configs" / "unnamed_defaults.yml"


@dataclasses.dataclass(frozen=True)
class RunSpec:
    """One training run and its evaluation protocol.

    :param algo: a key of :data:`~hdt_agent.zoo.variants.ALGOS`.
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
    :param eval_seed: the reset seed of every evaluation's first episode (``None``: ``seed``,
        as the benchmark's runs): a tuning study's held-out episodes
        (``zoo/results/tuning/README.md``).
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
    eval_seed: int | None = None

    def __post_init__(self) -> None:
        # Checked here, before any dataset is read: a bad number fails at once.
        for name in ("total_steps", "eval_freq", "eval_episodes", "n_envs"):
            value = getattr(self, name)
            if value is not None and value < 1:
                raise ValueError(f"RunSpec.{name} must be at least 1, not {value}")


def spec_record(spec: RunSpec) -> dict[str, Any]:
    """``spec`` as a run's ``config.json`` records it: its fields, ``eval_seed`` only when set
    (so the benchmark's runs record what they always did)."""
    fields = dataclasses.asdict(spec)
    if fields["eval_seed"] is None:
        del fields["eval_seed"]
    return fields


class RunIdentityError(ValueError):
    """A run folder holds a run of another identity than the one asked for, or none at all."""


def _json(value: Any) -> Any:
    """``value`` as it reads back from JSON (tuples as lists), so identities compare equal."""
    return json.loads(json.dumps(value))


def run_hyperparameters(spec: RunSpec) -> dict[str, Any]:
    """Every field of ``spec``'s agent config as its run gets it: the library default where
    nothing sets it, then the variant's table for the dataset, then ``spec.hyperparameters``.

    :raises KeyError: for an algorithm not in :data:`~hdt_agent.zoo.variants.ALGOS`.
    """
    if spec.algo not in ALGOS:
        raise KeyError(f"unknown algorithm {spec.algo!r}; choose from {sorted(ALGOS)}")
    variant = ALGOS[spec.algo]
    # A changed default then changes the identity, so no rerun takes an old run for its own.
    return merge_hyperparameters(dataclasses.asdict(variant.agent_class.config_class()),
                                 variant.hyperparameters(spec.dataset),
                                 spec.hyperparameters or {})


def run_identity(spec: RunSpec, dataset: Any = None) -> dict[str, Any]:
    """What determines ``spec``'s result: algorithm, dataset id and files, seed, the merged
    hyper-parameters, budget and evaluation settings, as ``config.json`` records them.

    :param spec: the run asked for.
    :param dataset: its ``MinariDataset``, when already loaded (else loaded here).
    :raises KeyError: for an algorithm not in :data:`~hdt_agent.zoo.variants.ALGOS`.
    """
    table = run_hyperparameters(spec)
    budget = ALGOS[spec.algo].run_budget(spec.dataset)
    total = spec.total_steps or budget.get("total_steps", 10_000)
    episodes = spec.eval_episodes or budget.get("eval_episodes", 10)
    context_length = table["context_length"]
    # Cached acting restarts the context from its last 3K/4 steps: several times faster
    # evaluations at the sliding window's return (zoo/results/evaluation/README.md).
    context_keep = budget.get("eval_context_keep", max(1, 3 * context_length // 4))
    return _json({
        "algo": spec.algo, "dataset": spec.dataset,
        "dataset_files": dataset_fingerprint(dataset or load_dataset(spec.dataset)),
        "seed": spec.seed, "hyperparameters": table, "total_steps": total,
        "eval_freq": spec.eval_freq or budget.get("eval_freq", max(1, total // 10)),
        "eval_episodes": episodes, "eval_envs": spec.n_envs or episodes,
        "eval_context_keep": context_keep,
        # Only when set: the benchmark's runs keep the identities they always had.
        **({} if spec.eval_seed is None else {"eval_seed": spec.eval_seed})})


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
    for an algorithm :data:`~hdt_agent.zoo.variants.ALGOS` still knows."""
    path = Path(folder) / "config.json"
    if not path.exists():
        return None
    config = json.loads(path.read_text())
    spec = config["spec"]
    identity = {"algo": spec["algo"], "dataset": spec["dataset"],
                "dataset_files": config.get("dataset_files"), "seed": spec["seed"],
                **{key: config.get(key) for key in ("hyperparameters", "total_steps",
                                                    "eval_freq", "eval_episodes", "eval_envs",
                                                    "eval_context_keep")},
                **{key: config[key] for key in ("eval_seed",) if key in config}}
    if spec["algo"] in ALGOS and isinstance(identity["hyperparameters"], dict):
        # Agents added after identities named every field (the peers) have no entry.
        unnamed = unnamed_defaults().get(ALGOS[spec["algo"]].config_name, {})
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
