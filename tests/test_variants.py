"""configs/variants.yml: every variant builds its config, bad entries fail clearly, and the move
from Python literals to YAML changed no configuration."""

import dataclasses
from pathlib import Path

import pytest
import yaml
from hdt_agent.zoo.__main__ import main as zoo_main
from hdt_agent.zoo.config import (
    config_dir,
    load_budget,
    load_hyperparameters,
    merge_hyperparameters,
)
from hdt_agent.zoo.identity import RunSpec, run_identity
from hdt_agent.zoo.variants import ALGOS, VARIANTS_FILE, load_variants

from hdt_agent import HDTConfig
from hdt_agent.config import make_config

DATASET = "test/pointmaze/umaze-v0"
REPO = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize("name", sorted(ALGOS))
def test_every_variant_builds_its_config_on_every_entry(name):
    variant = ALGOS[name]
    config_class = variant.agent_class.config_class
    entries = yaml.safe_load((config_dir() / f"{variant.config_name}.yml").read_text())
    fields = set(config_class.__dataclass_fields__)  # the rest are agent options (precision)
    # Every dataset entry; `default` alone (a dataset without one) keeps the paper's 10k-step
    # warm-up, which the 5k-step decay variants cannot follow, and says so (ValueError).
    for dataset_id in set(entries) - {"default"}:
        table = variant.hyperparameters(dataset_id)
        config = make_config(config_class, {k: v for k, v in table.items() if k in fields})
        for key, value in variant.overrides.items():
            option, _, field = key.partition(".")
            if option in fields:
                got = getattr(config, option)
                assert (got[field] if field else got) == value, (name, dataset_id, key)
    assert variant.why
    if variant.results is not None:
        assert (REPO / variant.results).is_dir(), f"{name}: no results folder {variant.results}"


@pytest.mark.parametrize(("algo", "medium_steps"), [
    ("hdt", (3000, 6000)), ("dt", (3000, 6000)), ("bc", (3000, 6000)),
    # The peers' budgets are HDT's wall-clock on each task: any but the file's default.
    ("iql", None), ("td3bc", None), ("rebrac", None), ("cql", None)])
def test_every_locomotion_set_runs_its_tasks_medium_entry(algo, medium_steps):
    # A set without an entry would run the paper's defaults (a 100k-step budget, 100
    # evaluation episodes, reward-rate labels): the second medium sets, the replay sets and
    # the medium-expert sets take their task's medium entry.
    from hdt_agent.zoo.datasets import locomotion

    variant = ALGOS[algo]

    def entry(dataset_id):
        return variant.hyperparameters(dataset_id), load_budget(variant.config_name, dataset_id)

    checked = set()
    for task in locomotion.LOCOMOTION_ENVS:
        medium = entry(f"hdt/{task}/medium-v0")
        assert medium[1]["total_steps"] != load_budget(variant.config_name,
                                                       "no/such-set-v0")["total_steps"]
        assert medium_steps is None or medium[1]["total_steps"] in medium_steps
        for level in (*locomotion.HELD_OUT_LEVELS, "medium-replay", "medium-expert"):
            dataset_id = f"hdt/{task}/{level}-v0"
            # A level is a recipe only where its policies are committed.
            if dataset_id in locomotion.LOCOMOTION_DATASETS:
                assert entry(dataset_id) == medium, (task, level)
                checked.add(dataset_id)
    assert {"hdt/hopper/medium-b-v0", "hdt/hopper/medium-c-v0", "hdt/hopper/medium-expert-v0",
            "hdt/walker2d/medium-expert-v0"} <= checked


def test_every_committed_record_of_a_pinned_variant_is_what_its_pin_runs_today():
    """A variant measured against an older entry pins what that entry said (`datasets:`): on
    every dataset it pins, the records that today's tables are remade from (the main table's
    and the held-out study's) hold today's hyper-parameters, so a rerun reproduces them and an
    entry's change cannot move them unnoticed. Older studies keep records of entries from
    before their pins existed."""
    from hdt_agent.zoo.identity import recorded_identity, run_hyperparameters

    compared = set()
    for config in sorted([*REPO.glob("zoo/results/runs/*/*/config.json"),
                          *REPO.glob("zoo/results/heldout/runs/*/*/config.json")]):
        recorded = recorded_identity(config.parent)
        variant = ALGOS.get(recorded["algo"]) if recorded else None
        if variant is None or recorded["dataset"] not in variant.datasets:
            continue
        today = run_hyperparameters(RunSpec(recorded["algo"], recorded["dataset"]))
        assert today == recorded["hyperparameters"], config.parent
        compared.add((recorded["algo"], recorded["dataset"]))
    hopper = {(algo, dataset) for algo, dataset in compared if dataset.startswith("hdt/hopper/")}
    assert {("hdt-top25", "hdt/hopper/medium-b-v0"), ("hdt-ema", "hdt/hopper/medium-v0"),
            ("hdt-top10", "hdt/hopper/medium-replay-v0")} <= hopper


def test_hoppers_old_entry_is_pinned_on_every_hopper_set():
    from hdt_agent.zoo.datasets import locomotion

    old = ALGOS["hdt-hopper-1223"]
    # Every Hopper set the benchmark runs (the expert's alone is a part of medium-expert).
    hopper_sets = [d for d in locomotion.LOCOMOTION_DATASETS
                   if d.startswith("hdt/hopper/") and d != "hdt/hopper/expert-v0"]
    assert "hdt/hopper/medium-d-v0" in hopper_sets and len(hopper_sets) == 6
    for dataset_id in hopper_sets:
        entry = ALGOS["hdt"].hyperparameters(dataset_id)
        assert (entry["high_level_top_share"], entry["ema_decay"]) == (0.25, 0.999), dataset_id
        assert old.hyperparameters(dataset_id) == {**entry, "high_level_top_share": 1.0,
                                                   "ema_decay": 0.0}, dataset_id
    assert old.hyperparameters("hdt/walker2d/medium-v0") == ALGOS["hdt"].hyperparameters(
        "hdt/walker2d/medium-v0")


def _write(tmp_path, entries):
    path = tmp_path / "variants.yml"
    path.write_text(yaml.safe_dump(entries))
    return path


@pytest.mark.parametrize(("entry", "message"), [
    ({"base": "hdt", "why": "x", "overides": {}}, r"entry 'bad': unknown key\(s\) \['overides'\]"),
    ({"base": "hdt"}, r"entry 'bad': missing \['why'\]"),
    ({"base": "hdx", "why": "x"},
     r"entry 'bad': unknown base 'hdx'; choose from \['bc', 'cql', 'dt', 'hdt', 'iql'"),
    ({"base": "bc", "why": "x", "overrides": {"subgoal_method": "final"}},
     r"entry 'bad': BCAgent has no option\(s\) \['subgoal_method'\]"),
    ({"base": "hdt", "why": "x", "overrides": {"subgoal_optionz.fallback": 25}},
     r"entry 'bad': HDTAgent has no option\(s\) \['subgoal_optionz.fallback'\]"),
    ({"base": "hdt", "why": "x", "datasets": {"d": {"goal_dimz": [0]}}},
     r"entry 'bad': HDTAgent has no option\(s\) \['goal_dimz'\]"),
    ({"base": "hdt", "why": "x", "datasets": [1]},
     r"entry 'bad': datasets must map dataset ids to hyper-parameters"),
    ("hdt", r"entry 'bad' must be a mapping"),
    ({"base": "hdt", "why": "x", "entry": "no"}, r"entry 'bad': entry must be true or false"),
    ({"base": "hdt", "why": "x", "budget": {"total_step": 10}},
     r"entry 'bad': budget must map keys of \['total_steps', 'eval_freq'"),
    ({"base": "hdt", "why": "x", "budget": {"total_steps": 0}},
     r"entry 'bad': budget must map .* to positive integers, not \{'total_steps': 0\}"),
])
def test_a_bad_entry_is_a_clear_error_naming_it(tmp_path, entry, message):
    path = _write(tmp_path, {"fine": {"base": "dt", "why": "ok"}, "bad": entry})
    with pytest.raises(ValueError, match=message):
        load_variants(path)


def test_a_dataset_pin_goes_over_the_entry_and_under_the_overrides(tmp_path):
    path = _write(tmp_path, {"pinned": {
        "base": "hdt", "why": "x", "overrides": {"subgoal_options.max_steps": 25},
        "datasets": {"hdt/pointmaze/medium-v0": {"subgoal_method": "reward_rate_hindsight",
                                                 "subgoal_options": {"fallback": "final"},
                                                 "embed_dim": 32}}}})
    variant = load_variants(path)["pinned"]
    entry = load_hyperparameters("hdt", "hdt/pointmaze/medium-v0")
    assert variant.hyperparameters("hdt/pointmaze/medium-v0") == {
        **entry, "subgoal_method": "reward_rate_hindsight", "embed_dim": 32,
        "subgoal_options": {"fallback": "final", "max_steps": 25}}
    umaze = load_hyperparameters("hdt", "hdt/pointmaze/umaze-v0")
    assert variant.hyperparameters("hdt/pointmaze/umaze-v0") == merge_hyperparameters(
        umaze, {"subgoal_options.max_steps": 25})


def test_a_variant_off_the_entry_is_the_agents_defaults_with_its_overrides(
        tmp_path, umaze_dataset, monkeypatch):
    """``entry: false`` gives what ``HDTAgent(dataset, **overrides)`` builds, every field named
    (so a run's identity says what it ran with), on any dataset; the budget stays the entry's."""
    path = _write(tmp_path, {"bare": {"base": "hdt", "why": "x", "entry": False,
                                      "overrides": {"embed_dim": 32,
                                                    "subgoal_options.horizon": 5}}})
    variant = load_variants(path)["bare"]
    expected = HDTConfig(embed_dim=32, subgoal_options={"horizon": 5})
    for dataset_id in ("hdt/pointmaze/medium-v0", "hdt/hopper/medium-v0"):
        table = variant.hyperparameters(dataset_id)
        assert set(table) == set(HDTConfig.__dataclass_fields__)
        assert HDTConfig(**table) == expected
    assert HDTConfig(**ALGOS["hdt"].hyperparameters("hdt/pointmaze/medium-v0")) != expected
    monkeypatch.setitem(ALGOS, "bare", variant)
    identity = run_identity(RunSpec("bare", DATASET))
    assert identity["total_steps"] == run_identity(RunSpec("hdt", DATASET))["total_steps"]
    assert HDTConfig(**identity["hyperparameters"]) == expected


def test_the_defaults_tables_variants_are_the_defaults_and_the_paper_on_every_entry():
    """`hdt-defaults` is ``HDTAgent(dataset)`` and `hdt-paper-config` ``HDTConfig.paper()``,
    whatever the task's entry says."""
    for dataset_id in ("hdt/pointmaze/medium-v0", "hdt/hopper/medium-v0", DATASET):
        assert ALGOS["hdt-defaults"].hyperparameters(dataset_id) == dataclasses.asdict(
            HDTConfig())
        assert ALGOS["hdt-paper-config"].hyperparameters(dataset_id) == dataclasses.asdict(
            HDTConfig.paper())


def test_the_file_is_the_one_place_variants_are_defined():
    assert load_variants(VARIANTS_FILE) == ALGOS
    assert list(ALGOS)[:2] == ["hdt", "hdt-paper"] and {"dt", "bc"} <= set(ALGOS)


def test_hdt_and_the_papers_hdt_keep_their_configs_on_the_tests_data(umaze_dataset):
    """The merged hyper-parameters of a benchmark run, as the Python literals gave them, and
    the paper's for every other field (the hdt.yml `default:` block keeps them so)."""
    defaults = {"batch_size": 64, "context_length": 20, "dropout": 0.1, "embed_dim": 128,
                "grad_clip": 0.25, "learning_rate": 0.0001, "n_heads": 1, "n_layers": 3,
                "subgoal_method": "reward_rate", "warmup_steps": 10000, "weight_decay": 0.0001}
    paper = {**defaults, "action_dropout": 0.0, "high_level_steps": "all",
             "past_actions": "keep", "relative_subgoal": False, "subgoal_dims": None,
             "subgoal_options": {}, "timestep_mode": "episode",
             # The goal-conditioned options, pinned off since the mazes' entry took them.
             "goal_dims": None, "past_subgoals": "keep", "snap_to_goal": False}
    for algo, expected in (("hdt", defaults), ("hdt-paper", paper)):
        table = run_identity(RunSpec(algo, DATASET))["hyperparameters"]
        assert {key: table[key] for key in expected} == expected
        assert table == dataclasses.asdict(HDTConfig.paper())


def test_algos_lists_every_variant_and_algos_checks_names(capsys):
    zoo_main(["algos"])
    lines = capsys.readouterr().out.splitlines()
    assert [line.split()[0] for line in lines] == list(ALGOS)
    assert lines[1].split()[1] == "hdt" and "paper" in lines[1]
    with pytest.raises(SystemExit):
        zoo_main(["benchmark", "--algos", "hdt-slid25", "--datasets", DATASET])
    error = capsys.readouterr().err
    assert "unknown algorithm 'hdt-slid25' (did you mean hdt-slide25" in error
    assert "hdt-zoo algos" in error


def test_a_budget_goes_over_the_entrys_budget_and_leaves_the_hyperparameters(
        tmp_path, umaze_dataset, monkeypatch):
    path = _write(tmp_path, {"longer": {"base": "hdt", "why": "x",
                                        "budget": {"total_steps": 7000}}})
    variant = load_variants(path)["longer"]
    entry = load_budget("hdt", DATASET)
    assert entry["total_steps"] != 7000
    assert variant.run_budget(DATASET) == {**entry, "total_steps": 7000}
    monkeypatch.setitem(ALGOS, "longer", variant)
    longer, base = run_identity(RunSpec("longer", DATASET)), run_identity(RunSpec("hdt", DATASET))
    assert longer["total_steps"] == 7000
    assert longer["hyperparameters"] == base["hyperparameters"]
    assert longer["eval_freq"] == base["eval_freq"] and longer["eval_episodes"] == base[
        "eval_episodes"]
    assert run_identity(RunSpec("longer", DATASET, total_steps=50))["total_steps"] == 50
