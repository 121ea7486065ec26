"""An agent file written by an older release loads with the values it was trained with.

``tests/golden/hdt-2026-12-18.zip`` was saved by the release whose defaults are the paper's
(``HDTConfig.paper()``), with a few values of its own and every other field left to those
defaults; ``hdt-2026-12-18.json`` holds its config and its actions on five start states. When
the defaults change, the file must still load as it was trained (its metadata, not the new
defaults) and act the same. Rewrite both (only for a change meant to break old files, which
the save format's version must then say): ``HDT_WRITE_GOLDEN=1 python -m pytest
tests/test_old_files.py``.
"""

from __future__ import annotations

import dataclasses
import json
import os
from pathlib import Path

import numpy as np
from hdt_agent.zoo.datasets.pointmaze import make_env

from hdt_agent import HDTAgent, HDTConfig

FILE = Path(__file__).parent / "golden" / "hdt-2026-12-18.zip"
EXPECTED = FILE.with_suffix(".json")
OWN = dict(embed_dim=16, n_layers=1, batch_size=8, context_length=4, warmup_steps=5)


def _actions(agent: HDTAgent) -> list[list[float]]:
    env = make_env("umaze", continuing_task=False)
    actions = []
    for seed in range(5):
        obs, _ = env.reset(seed=seed)
        agent.reset()
        actions.append(agent.predict(obs, deterministic=True)[0].tolist())
    return actions


def test_a_file_of_the_papers_defaults_loads_as_it_was_trained(umaze_dataset):
    if os.environ.get("HDT_WRITE_GOLDEN"):
        agent = HDTAgent(umaze_dataset, seed=0, device="cpu", **OWN)
        agent.learn(20)
        agent.save(FILE)
        EXPECTED.write_text(json.dumps({"config": dataclasses.asdict(agent.config),
                                        "actions": _actions(agent)}, indent=1) + "\n")
    expected = json.loads(EXPECTED.read_text())
    loaded = HDTAgent.load(FILE, device="cpu")
    assert loaded.config == HDTConfig.paper(**OWN)
    # Fields added after the file was written take the values that do what the code did then.
    fields = dataclasses.asdict(loaded.config)
    assert {k: fields[k] for k in expected["config"]} == expected["config"]
    assert {k: v for k, v in fields.items() if k not in expected["config"]} == {
        "high_level_returns": False, "high_level_top_share": 1.0}
    np.testing.assert_allclose(_actions(loaded), expected["actions"], atol=1e-4)
