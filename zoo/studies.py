"""Optuna storages and studies, shared by tuning (:mod:`hdt_agent.zoo.tune`) and by grids
that workers share (:mod:`hdt_agent.zoo.grid`).

Storages: a file path or ``sqlite:///PATH`` (the default, a file beside the logs: no server,
workers on one machine) or any SQLAlchemy URL Optuna takes, e.g.
``postgresql://user:password@host/db`` for workers on several machines. Workers on several
machines share the storage and the logs folder (e.g. on NFS); nothing else.
"""

from __future__ import annotations

import time
import warnings
from pathlib import Path
from typing import Any

__all__ = ["StorageError", "optuna_module", "open_storage", "create_or_check_study"]


class StorageError(ValueError):
    """An Optuna storage that cannot be opened, or a study in it made with other settings."""


def optuna_module() -> Any:
    """Optuna, quiet, or an ``ImportError`` that says how to install it."""
    try:
        import optuna
    except ImportError:
        raise ImportError("tuning and shared benchmark queues need Optuna: pip install "
                          "'hdt-agent[tune]'") from None
    warnings.filterwarnings("ignore", category=optuna.exceptions.ExperimentalWarning)
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    return optuna


def open_storage(url: str | Path, heartbeat: int = 60) -> Any:
    """An Optuna RDB storage with heartbeats, whose stale trials are queued again.

    :param url: a file path (SQLite), ``sqlite:///PATH``, or another SQLAlchemy URL.
    :param heartbeat: seconds between a running trial's heartbeats; after twice that without
        one, the trial counts as dead.
    :raises StorageError: when the storage cannot be opened, with the reason.
    """
    optuna = optuna_module()
    import sqlalchemy  # Optuna's own dependency for RDB storages

    url = str(url)
    if "://" not in url:
        Path(url).parent.mkdir(parents=True, exist_ok=True)
        url = f"sqlite:///{Path(url).resolve()}"
    # Several processes write one SQLite file: wait for its lock rather than fail at once.
    engine = {"connect_args": {"timeout": 60}} if url.startswith("sqlite") else {}
    error: Exception | None = None
    for attempt in range(5):
        try:
            return optuna.storages.RDBStorage(
                url, engine_kwargs=engine, heartbeat_interval=heartbeat,
                grace_period=2 * heartbeat,
                heartbeat_stale_trial_callback=optuna.storages.RetryHeartbeatStaleTrialCallback(
                    max_retry=3))
        except Exception as caught:  # SQLAlchemy raises many kinds: bad URL, driver, server
            error = caught
            # Workers opening a new storage together race to create its tables (a table or
            # version row that already exists): the losers find them made on a second look.
            if not isinstance(caught, sqlalchemy.exc.DBAPIError):
                break
            time.sleep(0.2 * (attempt + 1))
    raise StorageError(f"cannot open the Optuna storage {url!r}: "
                     f"{type(error).__name__}: {error}") from None


def create_or_check_study(storage: Any, name: str, attrs: dict[str, Any], what: str,
                          optional: tuple[str, ...] = (), **create: Any) -> Any:
    """Create study ``name`` with ``attrs``, or load it and check it was made with the same.

    :param optional: attribute names that ``attrs`` holds only when set: a study made with
        one of them does not continue without it, nor one made without it with it.
    """
    optuna = optuna_module()
    study = optuna.create_study(study_name=name, storage=storage, load_if_exists=True,
                                direction="maximize", **create)
    attrs = {**{k: None for k in optional}, **attrs}
    held = {k: study.user_attrs.get(k) for k in attrs}
    if all(v is None for v in held.values()):
        for key, value in attrs.items():
            if key not in optional or value is not None:
                study.set_user_attr(key, value)
    elif held != attrs:
        differ = [k for k in attrs if held[k] != attrs[k]]
        raise StorageError(f"study {name!r} in this storage was made with another {what} "
                         f"({', '.join(differ)}: {[held[k] for k in differ]} there, "
                         f"{[attrs[k] for k in differ]} here); use another --study-name")
    return study
