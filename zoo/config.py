"""Tuned hyper-parameters: YAML files per algorithm, keyed by dataset id (read with safe_load)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import yaml

__all__ = ["load_hyperparameters"]

CONFIG_DIR = Path(__file__).parent / "configs"


def load_hyperparameters(algo: str, dataset_id: str) -> dict[str, Any]:
    """The ``default`` block of ``configs/<algo>.yml`` updated with ``dataset_id``'s entry."""
    path = CONFIG_DIR / f"{algo}.yml"
    if not path.exists():
        known = sorted(p.stem for p in CONFIG_DIR.glob("*.yml"))
        raise FileNotFoundError(f"no config for algorithm {algo!r}; known: {known}")
    table = yaml.safe_load(path.read_text()) or {}
    return {**table.get("default", {}), **table.get(dataset_id, {})}
