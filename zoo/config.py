"""Tuned hyper-parameters: YAML files per algorithm, keyed by dataset id (read with safe_load).

Each file has a ``default`` block and per-dataset entries listing only what differs. Besides
the agent's hyper-parameters an entry may set a benchmark run's budget (:data:`BUDGET_KEYS`).
``configs/tuned/<algo>.yml``, written by ``python -m hdt_agent.zoo tune --write-config``, holds
the best trial of a study per dataset with its provenance; its hyper-parameters are read over the
entry's. The environment variable ``HDT_ZOO_CONFIGS`` names a folder laid out like
``configs/`` to use instead (your own configs, or tiny ones for tests).
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import yaml

__all__ = ["BUDGET_KEYS", "load_hyperparameters", "load_budget", "config_dir",
           "merge_hyperparameters"]

BUDGET_KEYS = ("total_steps", "eval_freq", "eval_episodes", "checkpoint_freq",
               "eval_context_keep")


def config_dir() -> Path:
    """The configs folder: ``$HDT_ZOO_CONFIGS`` when set, else the zoo's own ``configs/``
    (``<algo>.yml``, ``search/<algo>.yml``, ``tuned/<algo>.yml``)."""
    return Path(os.environ.get("HDT_ZOO_CONFIGS") or Path(__file__).parent / "configs")


def merge_hyperparameters(base: dict[str, Any], *updates: dict[str, Any]) -> dict[str, Any]:
    """``base`` updated by each of ``updates`` in turn, where a dotted key updates one field
    of a dict-valued option (``{"subgoal_options.fallback": 50}`` keeps the other
    ``subgoal_options``): how tuned values reach nested options.

    >>> merge_hyperparameters({"subgoal_options": {"fallback": 25, "seed": 1}},
    ...                       {"subgoal_options.fallback": 50})
    {'subgoal_options': {'fallback': 50, 'seed': 1}}
    """
    table = dict(base)
    for update in updates:
        for key, value in update.items():
            option, dot, field = key.partition(".")
            if not dot:
                table[key] = value
                continue
            inner = table.get(option) or {}
            if not isinstance(inner, dict):
                raise ValueError(f"{key!r} sets a field of {option!r}, which is {inner!r}, "
                                 "not a dict of options")
            table[option] = {**inner, field: value}
    return table


def _entry(algo: str, dataset_id: str) -> dict[str, Any]:
    folder = config_dir()
    path = folder / f"{algo}.yml"
    if not path.exists():
        known = sorted(p.stem for p in folder.glob("*.yml"))
        raise FileNotFoundError(f"no config for algorithm {algo!r} in {folder}; known: {known}")
    table = yaml.safe_load(path.read_text()) or {}
    tuned_path = folder / "tuned" / f"{algo}.yml"
    tuned = (yaml.safe_load(tuned_path.read_text()) or {}) if tuned_path.exists() else {}
    return merge_hyperparameters(table.get("default", {}), table.get(dataset_id, {}),
                                 tuned.get(dataset_id, {}).get("hyperparameters", {}))


def load_hyperparameters(algo: str, dataset_id: str) -> dict[str, Any]:
    """The agent hyper-parameters of ``configs/<algo>.yml``: ``default`` updated with the
    entry of ``dataset_id``, without the budget keys."""
    return {k: v for k, v in _entry(algo, dataset_id).items() if k not in BUDGET_KEYS}


def load_budget(algo: str, dataset_id: str) -> dict[str, int]:
    """The benchmark budget (:data:`BUDGET_KEYS`) of ``configs/<algo>.yml`` for a dataset."""
    return {k: v for k, v in _entry(algo, dataset_id).items() if k in BUDGET_KEYS}
