"""Golden numbers: seeded agents trained a few hundred steps must not change.

A refactor of the agent layer is neutral only if every agent trains and acts exactly as before.
``tests/golden/agents.json`` holds, per agent, a hash of its weights, a hash of its optimizer
state and 20 predicted actions, recorded on one machine. On a machine with the same
fingerprint (CPU model and generation, torch's vector instructions, torch version) everything
must match bit for bit; elsewhere matrix kernels round differently, so only the actions are
compared, to 1e-3.

Rewrite the file (only for a change that is meant to alter training): ``HDT_WRITE_GOLDEN=1
python -m pytest tests/test_golden.py``.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import platform
from pathlib import Path

import numpy as np
import pytest
import torch
from gymnasium import spaces
from hdt_agent.zoo.agents import BCAgent, DTAgent

from hdt_agent import HDTAgent, HDTConfig, TrajectoryDataset

GOLDEN = Path(__file__).parent / "golden" / "agents.json"
STEPS = 200
SMALL = dict(batch_size=16, context_length=8, embed_dim=32, n_layers=2, dropout=0.1,
             learning_rate=1e-3, warmup_steps=20)
MAZE_OPTIONS = dict(subgoal_method="reward_rate_hindsight", high_level_steps="rewarded",
                    past_actions="remove", relative_subgoal=True, subgoal_dims=[0, 1],
                    timestep_mode="window")
# HDT's numbers were recorded when its defaults were the paper's: its agents start from them.
PAPER = dataclasses.asdict(HDTConfig.paper())
AGENTS = {
    "hdt": (HDTAgent, {**PAPER, **SMALL}),
    "hdt-maze": (HDTAgent, {**PAPER, **SMALL, **MAZE_OPTIONS}),
    "hdt-rtg": (HDTAgent, {**PAPER, **SMALL, "use_returns": True}),
    "dt": (DTAgent, SMALL),
    "bc": (BCAgent, dict(batch_size=16, learning_rate=1e-3)),
}
RETURN_CONDITIONED = {"hdt-rtg", "dt"}


def fingerprint() -> str:
    """CPU model (with its family and model numbers: "AMD EPYC" names several generations),
    the vector instructions torch's kernels use, and torch's version."""
    cpu = platform.processor()
    cpuinfo = Path("/proc/cpuinfo")
    if cpuinfo.exists():
        fields: dict[str, str] = {}
        for line in cpuinfo.read_text().splitlines():
            key, _, value = line.partition(":")
            fields.setdefault(key.strip(), value.strip())
        cpu = " ".join(fields[k] for k in ("model name", "cpu family", "model") if k in fields)
    return (f"{cpu} | {platform.machine()} | {torch.backends.cpu.get_cpu_capability()} | "
            f"torch {torch.__version__}")


def dataset() -> TrajectoryDataset:
    """40 episodes of a 3-D state, 2-D bounded action and sparse reward, seeded."""
    rng = np.random.default_rng(0)
    n = 40 * 25
    observations = np.cumsum(rng.normal(0, 0.1, (n, 3)), axis=0).astype(np.float32)
    actions = np.clip(rng.normal(0, 0.6, (n, 2)), -1, 1).astype(np.float32)
    rewards = (rng.random(n) < 0.05).astype(np.float32)
    ends = np.arange(n) % 25 == 24
    return TrajectoryDataset.from_arrays(
        observations, actions, rewards, ends,
        observation_space=spaces.Box(-np.inf, np.inf, (3,), np.float32),
        action_space=spaces.Box(-1.0, 1.0, (2,), np.float32))


def digest(tensors: dict[str, torch.Tensor]) -> str:
    h = hashlib.sha256()
    for name in sorted(tensors):
        h.update(name.encode())
        h.update(tensors[name].detach().cpu().contiguous().numpy().tobytes())
    return h.hexdigest()


def optimizer_tensors(optimizer: torch.optim.Optimizer) -> dict[str, torch.Tensor]:
    out = {}
    for index, state in optimizer.state_dict()["state"].items():
        for key, value in state.items():
            out[f"{index}.{key}"] = torch.as_tensor(value)
    return out


def record(name: str) -> dict:
    cls, hyperparameters = AGENTS[name]
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        agent = cls(dataset(), seed=0, **hyperparameters)
        agent.learn(STEPS)
        observations = np.random.default_rng(1).normal(0, 1, (20, 3)).astype(np.float32)
        agent.reset()
        # Return-conditioned agents are told a reward of 1 after every step.
        reward = {"reward": 1.0} if name in RETURN_CONDITIONED else {}
        actions = [agent.predict(obs, **reward)[0].tolist() for obs in observations]
    finally:
        torch.set_num_threads(threads)
    weights = {f"{net}.{key}": value for net, module in agent.networks.items()
               for key, value in module.state_dict().items()}
    optim = {f"{net}.{key}": value for net, optimizer in agent.optimizers.items()
             for key, value in optimizer_tensors(optimizer).items()}
    return {"weights": digest(weights), "optimizer": digest(optim), "actions": actions}


def test_golden_file_covers_every_agent():
    golden = json.loads(GOLDEN.read_text())
    assert set(golden["agents"]) == set(AGENTS)


@pytest.mark.parametrize("name", sorted(AGENTS))
def test_agent_trains_and_acts_as_recorded(name):
    now = record(name)
    if os.environ.get("HDT_WRITE_GOLDEN"):
        golden = json.loads(GOLDEN.read_text()) if GOLDEN.exists() else {"agents": {}}
        golden["fingerprint"] = fingerprint()
        golden["agents"][name] = now
        GOLDEN.parent.mkdir(exist_ok=True)
        GOLDEN.write_text(json.dumps(golden, indent=1) + "\n")
        return
    golden = json.loads(GOLDEN.read_text())
    was = golden["agents"][name]
    if golden["fingerprint"] == fingerprint():
        assert now == was
    else:
        np.testing.assert_allclose(now["actions"], was["actions"], atol=1e-3)
