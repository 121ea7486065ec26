"""``zoo wrapper-study``: PPO raw and with HDT's sub-goals, every condition recorded, evaluated on
the unshaped env, resumed and shared between processes, and tabulated."""

import json
import os
import subprocess
import sys

import numpy as np
import pytest
from hdt_agent.zoo.__main__ import main as zoo_main
from hdt_agent.zoo.runs import run_dir

DATASET = "test/pointmaze/umaze-v0"
TINY_HDT = {"total_steps": 4, "eval_freq": 4, "eval_episodes": 2, "batch_size": 8,
            "context_length": 4, "embed_dim": 16, "n_layers": 1, "warmup_steps": 1}


@pytest.fixture
def tiny_configs(tmp_path, monkeypatch):
    folder = tmp_path / "configs"
    folder.mkdir()
    (folder / "hdt.yml").write_text(json.dumps({DATASET: TINY_HDT}))  # JSON is YAML
    monkeypatch.setenv("HDT_ZOO_CONFIGS", str(folder))


def _argv(tmp_path, *extra):
    # A bonus on every step (threshold 1e6) of a size no integer count of steps makes whole:
    # if it reached an evaluation, the returns would stop being whole numbers.
    return ["wrapper-study", "--dataset", DATASET, "--agents-root", str(tmp_path / "agents"),
            "--timesteps", "64", "--eval-freq", "512", "--eval-episodes", "2", "--n-envs", "2",
            "--bonus-scale", "0.013", "--bonus-threshold", "1e6", "--out",
            str(tmp_path / "study"), *extra]


def test_every_condition_runs_is_evaluated_unshaped_and_is_tabulated(umaze_dataset, tmp_path,
                                                                     tiny_configs):
    zoo_main(_argv(tmp_path, "--seeds", "0"))  # PPO's loggers leave nothing in the temp root
    study = tmp_path / "study"
    names = {"raw": "raw", "hdt": "hdt", "hdt-bonus": "hdt + bonus",
             "untrained-bonus": "untrained + bonus"}
    for folder, condition in names.items():
        record = json.loads((study / folder / "seed0.json").read_text())
        assert record["condition"] == condition and record["seed"] == 0
        (steps, mean_return, success), = record["curve"]  # one rollout of 2 x 256 steps
        assert steps == 512 and 0 <= success <= 1
        assert float(mean_return * 2).is_integer(), "the bonus reached an evaluation"
    assert (run_dir(tmp_path / "agents", "hdt", DATASET, 0) / "final_model.zip").exists()
    table = (study / "RESULTS.md").read_text()
    assert "--seeds 0`" in table and "--timesteps 64" in table
    assert sum(line.startswith(f"| {c} | 1 |") for c in names.values() for line in
               table.splitlines()) == 4
    assert (study / "wrapper.png").stat().st_size > 0

    # A rerun finds every run finished; a changed option runs them again.
    stamps = {p: p.stat().st_mtime_ns for p in study.glob("*/seed0.json")}
    zoo_main(_argv(tmp_path, "--seeds", "0"))
    assert {p: p.stat().st_mtime_ns for p in stamps} == stamps
    zoo_main(_argv(tmp_path, "--seeds", "0", "--no-untrained", "--eval-episodes", "4"))
    assert all(p.stat().st_mtime_ns != stamps[p] for p in stamps if "untrained" not in str(p))
    assert (study / "untrained-bonus" / "seed0.json").stat().st_mtime_ns == \
        stamps[study / "untrained-bonus" / "seed0.json"]


def test_a_live_claim_is_left_to_its_process_and_a_dead_ones_is_taken(umaze_dataset, tmp_path,
                                                                      tiny_configs):
    study = tmp_path / "study"
    (study / "raw").mkdir(parents=True)
    (study / "raw" / "seed0.claim").write_text(str(os.getpid()))  # this process: alive
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"],
                          capture_output=True, text=True).stdout.strip()
    (study / "raw" / "seed1.claim").write_text(dead)
    zoo_main(_argv(tmp_path, "--seeds", "0", "1", "--no-untrained"))
    assert not (study / "raw" / "seed0.json").exists()
    assert (study / "raw" / "seed1.json").exists() and not (study / "raw" / "seed1.claim").exists()
    assert (study / "hdt" / "seed0.json").exists()
    curve = np.asarray(json.loads((study / "raw" / "seed1.json").read_text())["curve"])
    assert curve.shape == (1, 3)
