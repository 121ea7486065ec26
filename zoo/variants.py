"""The zoo's algorithms and their variants, read from ``configs/variants.yml``.

Each entry names a base agent family (``hdt``, ``dt``, ``bc``, or one of the offline RL peers
``iql``, ``td3bc``, ``rebrac``, ``cql``: the agent class and its config file), the
hyper-parameters it puts over that file's entry for a dataset, one line of why, and the
results folder that measured it; ``datasets`` pins, per dataset, what that dataset's entry
said when the variant was measured, where the entry has changed since; ``budget`` puts budget
keys (``total_steps``, ...) over the entry's (a longer run of the same agent).
:func:`load_variants` reads the file with ``yaml.safe_load`` and checks it: an unknown key,
base or option is a :class:`ValueError` naming the entry.
"""

from __future__ import annotations

import dataclasses
import functools
import inspect
from pathlib import Path
from typing import Any

import yaml
from hdt_agent.zoo.agents import BCAgent, DTAgent
from hdt_agent.zoo.config import (
    BUDGET_KEYS,
    load_budget,
    load_hyperparameters,
    merge_hyperparameters,
)
from hdt_agent.zoo.peers import CQLAgent, IQLAgent, ReBRACAgent, TD3BCAgent

from hdt_agent import HDTAgent, OfflineAgent

__all__ = ["ALGOS", "BASES", "VARIANTS_FILE", "Variant", "load_variants", "agent_options"]

#: base name -> (agent class, config file stem under ``configs/``).
BASES: dict[str, tuple[type[OfflineAgent], str]] = {
    "hdt": (HDTAgent, "hdt"), "dt": (DTAgent, "dt"), "bc": (BCAgent, "bc"),
    "iql": (IQLAgent, "iql"), "td3bc": (TD3BCAgent, "td3bc"), "rebrac": (ReBRACAgent, "rebrac"),
    "cql": (CQLAgent, "cql")}
VARIANTS_FILE = Path(__file__).parent / "configs" / "variants.yml"
_ENTRY_KEYS = {"base", "overrides", "datasets", "why", "results", "entry", "budget"}
_REQUIRED_KEYS = {"base", "why"}


@dataclasses.dataclass(frozen=True)
class Variant:
    """One algorithm of the zoo.

    :param agent_class: the agent family's class.
    :param config_name: its config file's stem (``configs/<config_name>.yml``).
    :param overrides: hyper-parameters put over that file's entry for a dataset.
    :param why: one line on what it is for.
    :param results: the results folder that measured it (``None`` for a base).
    :param datasets: per dataset id, hyper-parameters put over its entry before
        ``overrides``: the entry as it was when the variant was measured.
    :param entry: start from the config file's entry for the dataset (``False``: from the
        agent's own defaults, what ``Agent(dataset)`` gets; the budget stays the entry's).
    :param budget: budget keys (:data:`~hdt_agent.zoo.config.BUDGET_KEYS`) put over the
        entry's on every dataset.
    """

    agent_class: type[OfflineAgent]
    config_name: str
    overrides: dict[str, Any] = dataclasses.field(default_factory=dict)
    why: str = ""
    results: str | None = None
    datasets: dict[str, dict[str, Any]] = dataclasses.field(default_factory=dict)
    entry: bool = True
    budget: dict[str, int] = dataclasses.field(default_factory=dict)

    def hyperparameters(self, dataset_id: str) -> dict[str, Any]:
        """The variant's hyper-parameters on ``dataset_id``: the config file's entry (or,
        with ``entry=False``, every field of the agent's default config, named so that a run's
        identity says what it ran with), then what ``datasets`` pins for it, then
        ``overrides`` (no budget keys)."""
        start = (load_hyperparameters(self.config_name, dataset_id) if self.entry
                 else dataclasses.asdict(self.agent_class.config_class()))
        return merge_hyperparameters(start, self.datasets.get(dataset_id, {}), self.overrides)

    def run_budget(self, dataset_id: str) -> dict[str, int]:
        """The benchmark budget on ``dataset_id``: the config file's entry, then ``budget``."""
        return {**load_budget(self.config_name, dataset_id), **self.budget}


@functools.cache
def agent_options(agent_class: type[OfflineAgent]) -> frozenset[str]:
    """What an agent class takes besides its dataset: its config's fields and its keyword-only
    constructor options (``precision``, ``context_keep``, ...)."""
    fields = {field.name for field in dataclasses.fields(agent_class.config_class)}
    parameters = inspect.signature(agent_class.__init__).parameters.values()
    return frozenset(fields | {p.name for p in parameters
                               if p.kind is inspect.Parameter.KEYWORD_ONLY})


def _variant(name: str, entry: Any, source: Path) -> Variant:
    where = f"{source.name}: entry {name!r}"
    if not isinstance(entry, dict):
        raise ValueError(f"{where} must be a mapping with keys {sorted(_ENTRY_KEYS)}, "
                         f"not {entry!r}")
    unknown, missing = set(entry) - _ENTRY_KEYS, _REQUIRED_KEYS - set(entry)
    if unknown or missing:
        raise ValueError(f"{where}: " + "; ".join(
            ([f"unknown key(s) {sorted(unknown)}"] if unknown else []) +
            ([f"missing {sorted(missing)}"] if missing else [])) +
            f" (keys: {sorted(_ENTRY_KEYS)})")
    if entry["base"] not in BASES:
        raise ValueError(f"{where}: unknown base {entry['base']!r}; choose from {sorted(BASES)}")
    agent_class, config_name = BASES[entry["base"]]
    options = agent_options(agent_class)

    def checked(table: Any, what: str) -> dict[str, Any]:
        if not isinstance(table, dict):
            raise ValueError(f"{where}: {what} must be a mapping, not {table!r}")
        bad = sorted(key for key in table if key.partition(".")[0] not in options)
        if bad:
            raise ValueError(f"{where}: {agent_class.__name__} has no option(s) {bad}; it "
                             f"takes {sorted(options)}")
        return dict(table)

    overrides = checked(entry.get("overrides") or {}, "overrides")
    datasets = entry.get("datasets") or {}
    if not isinstance(datasets, dict):
        raise ValueError(f"{where}: datasets must map dataset ids to hyper-parameters, not "
                         f"{datasets!r}")
    pinned = {str(ds): checked(table, f"datasets[{ds!r}]") for ds, table in datasets.items()}
    from_entry = entry.get("entry", True)
    if not isinstance(from_entry, bool):
        raise ValueError(f"{where}: entry must be true or false, not {from_entry!r}")
    budget = entry.get("budget") or {}
    if not isinstance(budget, dict) or any(
            key not in BUDGET_KEYS or isinstance(value, bool) or not isinstance(value, int)
            or value < 1 for key, value in budget.items()):
        raise ValueError(f"{where}: budget must map keys of {list(BUDGET_KEYS)} to positive "
                         f"integers, not {budget!r}")
    return Variant(agent_class, config_name, overrides, str(entry["why"]),
                   entry.get("results"), pinned, from_entry, dict(budget))


def load_variants(path: str | Path = VARIANTS_FILE) -> dict[str, Variant]:
    """Every algorithm of a variants file, checked, in the file's order.

    :param path: the YAML file (default: the zoo's ``configs/variants.yml``).
    :raises ValueError: for a malformed entry, naming it and what is wrong.
    """
    path = Path(path)
    table = yaml.safe_load(path.read_text()) or {}
    if not isinstance(table, dict):
        raise ValueError(f"{path.name} must map algorithm names to entries")
    return {str(name): _variant(str(name), entry, path) for name, entry in table.items()}


#: Every algorithm and variant of ``configs/variants.yml`` (``hdt-zoo algos`` lists them).
ALGOS: dict[str, Variant] = load_variants()
