"""Tuned hyper-parameters: YAML files per algorithm, keyed by dataset id (read with safe_load).

Each file has a ``default`` block and per-dataset entries listing only what differs. Besides
the agent's hyper-parameters an entry may set a benchmark run's budget (:data:`BUDGET_KEYS`).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import yaml

__all__ = ["BUDGET_KEYS", "load_hyperparameters", "load_budget"]

CONFIG_DIR = Path(__file__).parent / "configs"
BUDGET_KEYS = ("total_steps", "eval_freq", "eval_episodes", "checkpoint_freq")


def _entry(algo: str, dataset_id: str) -> dict[str, Any]:
    path = CONFIG_DIR / f"{algo}.yml"
    if not path.exists():
        known = sorted(p.stem for p in CONFIG_DIR.glob("*.yml"))
        raise FileNotFoundError(f"no config for algorithm {algo!r}; known: {known}")
    table = yaml.safe_load(path.read_text()) or {}
    return {**table.get("default", {}), **table.get(dataset_id, {})}


def load_hyperparameters(algo: str, dataset_id: str) -> dict[str, Any]:
    """The agent hyper-parameters of ``configs/<algo>.yml``: ``default`` updated with the
    entry of ``dataset_id``, without the budget keys."""
    return {k: v for k, v in _entry(algo, dataset_id).items() if k not in BUDGET_KEYS}


def load_budget(algo: str, dataset_id: str) -> dict[str, int]:
    """The benchmark budget (:data:`BUDGET_KEYS`) of ``configs/<algo>.yml`` for a dataset."""
    return {k: v for k, v in _entry(algo, dataset_id).items() if k in BUDGET_KEYS}
