"""A flat copy of a Minari dataset's arrays, so that loading it again takes a moment.

Minari reads its HDF5 file one episode group at a time: a 1M-transition maze dataset takes
10-80 s to read on 2 cores, and every training run, evaluation and notebook pays it again.
The first :meth:`~hdt_agent.data.TrajectoryDataset.from_minari` of a dataset writes its
flattened arrays as ``.npy`` files (read back with ``allow_pickle=False``: nothing in them is
executed) under ``$HDT_AGENT_CACHE`` (default ``~/.cache/hdt-agent``), in a folder keyed by
the dataset id and the names, sizes and modification times of its data files: a remade or
edited dataset gets a new key, so a stale copy is never read. ``HDT_AGENT_CACHE=off`` turns
the cache off. A cache that cannot be written (a read-only home) is skipped silently.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["ARRAYS", "cache_folder", "dataset_fingerprint", "read_cached", "write_cached"]

ARRAYS = ("observations", "actions", "rewards", "terminations", "truncations",
          "episode_lengths")
CACHE_VERSION = 1  # bump when what is stored changes


def _data_files(dataset: Any) -> list[list[Any]] | None:
    """The names, sizes and modification times of ``dataset``'s data files; ``None`` when it
    has no local data folder."""
    data_path = getattr(getattr(dataset, "storage", None), "data_path", None)
    if data_path is None or not Path(data_path).is_dir():
        return None
    files = sorted(p for p in Path(data_path).iterdir() if p.is_file())
    return [[p.name, p.stat().st_size, p.stat().st_mtime_ns] for p in files]


def dataset_fingerprint(dataset: Any) -> str | None:
    """A key of ``dataset``'s (a ``MinariDataset``) files, as the cache keys them: a remade or
    edited dataset gets another. ``None`` when it has no local data folder."""
    files = _data_files(dataset)
    return None if files is None else hashlib.sha256(json.dumps(files).encode()).hexdigest()[:16]


def cache_folder(dataset: Any) -> Path | None:
    """Where ``dataset``'s (a ``MinariDataset``) arrays are cached; ``None`` when the cache is
    off or the dataset has no local data folder."""
    root = os.environ.get("HDT_AGENT_CACHE", "")
    files = _data_files(dataset)
    if root.lower() == "off" or files is None:
        return None
    key = hashlib.sha256(json.dumps([CACHE_VERSION, *files]).encode()).hexdigest()[:16]
    base = Path(root) if root else Path.home() / ".cache" / "hdt-agent"
    return base / str(dataset.spec.dataset_id) / key


def read_cached(folder: Path | None) -> dict[str, np.ndarray] | None:
    """The arrays cached in ``folder`` (from :func:`cache_folder`), or ``None`` when there are
    none (yet) or the cache is off."""
    if folder is None or not (folder / "complete").exists():
        return None
    return {name: np.load(folder / f"{name}.npy", allow_pickle=False) for name in ARRAYS}


def write_cached(folder: Path | None, arrays: dict[str, np.ndarray]) -> None:
    """Cache ``arrays`` in ``folder`` (from :func:`cache_folder`; ``None``: the cache is off);
    written to a scratch folder that is renamed into place, so a reader never sees half a
    copy."""
    if folder is None or folder.exists():
        return
    try:
        folder.parent.mkdir(parents=True, exist_ok=True)
        scratch = Path(tempfile.mkdtemp(dir=folder.parent, prefix=".partial-"))
        for name in ARRAYS:
            np.save(scratch / f"{name}.npy", arrays[name], allow_pickle=False)
        (scratch / "complete").touch()
        try:
            scratch.rename(folder)
        except OSError:  # another process cached it first
            shutil.rmtree(scratch, ignore_errors=True)
            return
        for old in folder.parent.iterdir():  # copies of earlier versions of the dataset
            if old != folder and not old.name.startswith(".partial-"):
                shutil.rmtree(old, ignore_errors=True)
    except OSError:
        return
