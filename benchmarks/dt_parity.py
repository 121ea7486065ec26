"""Where our DT and d3rlpy's differ, measured one difference at a time (issue 17).

    .venv/bin/python -m benchmarks.dt_parity --variants ours timestep-init gpt-init relu \
        wd-groups --seeds 0 1 2 [--steps 1200] [--episodes 5] [--output FILE]

Each variant is our ``DTAgent`` with the zoo's DT config for the dataset and one of d3rlpy's
choices put in after construction; every one plays the seeded episodes of
``hdt_agent.zoo.dt_check`` (episode ``i`` of seed ``s`` reset with ``1000 s + i``), so its
returns sit beside ``python -m hdt_agent.zoo dt-check``'s for d3rlpy.

- ``timestep-init``: the timestep embedding drawn from N(0, 0.02) (torch's default: N(0, 1)).
- ``gpt-init``: every linear and embedding weight from N(0, 0.02), biases 0 (GPT-2's, as in
  d3rlpy's trunk and HuggingFace's DT).
- ``relu``: ReLU in the blocks' MLPs (ours: GELU).
- ``wd-groups``: weight decay only on linear weights (d3rlpy's GPTAdamW), not on biases, layer
  norms and embeddings.
"""

from __future__ import annotations

import argparse
import json
from collections.abc import Callable
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F
from hdt_agent.zoo.agents import DTAgent
from hdt_agent.zoo.config import load_hyperparameters
from hdt_agent.zoo.dt_check import play_episodes
from torch import nn

from hdt_agent import load_minari_dataset
from hdt_agent import models as trunk


def _timestep_init(agent: DTAgent) -> None:
    nn.init.normal_(agent.networks["policy"].embed_timestep.weight, std=0.02)


def _gpt_init(agent: DTAgent) -> None:
    for module in agent.networks["policy"].modules():
        if isinstance(module, (nn.Linear, nn.Embedding)):
            nn.init.normal_(module.weight, std=0.02)
        if isinstance(module, nn.Linear) and module.bias is not None:
            nn.init.zeros_(module.bias)


def _wd_groups(agent: DTAgent) -> None:
    policy = agent.networks["policy"]
    decay = {id(m.weight) for m in policy.modules() if isinstance(m, nn.Linear)}
    params = list(policy.parameters())
    agent.optimizers["policy"] = torch.optim.AdamW(
        [{"params": [p for p in params if id(p) in decay],
          "weight_decay": agent.config.weight_decay},
         {"params": [p for p in params if id(p) not in decay], "weight_decay": 0.0}],
        lr=agent.config.learning_rate)


def _relu_forward(self: trunk.MLP, x: torch.Tensor) -> torch.Tensor:
    return self.dropout(self.proj(F.relu(self.fc(x))))


VARIANTS: dict[str, Callable[[DTAgent], None] | None] = {
    "ours": None, "timestep-init": _timestep_init, "gpt-init": _gpt_init, "relu": None,
    "wd-groups": _wd_groups}


def run(variant: str, dataset: str, steps: int, seed: int, episodes: int) -> list[float]:
    """Returns of ``variant`` trained ``steps`` steps with ``seed`` on ``episodes`` episodes."""
    gelu_forward = trunk.MLP.forward
    if variant == "relu":
        trunk.MLP.forward = _relu_forward
    try:
        source = load_minari_dataset(dataset)
        agent = DTAgent(source, seed=seed, device="cpu", **load_hyperparameters("dt", dataset))
        if VARIANTS[variant] is not None:
            VARIANTS[variant](agent)
        agent.learn(steps)

        def policy() -> Callable:
            agent.reset()
            return lambda obs, reward, first: agent.predict(
                obs, episode_start=np.array([first]), reward=reward)[0]

        return play_episodes(policy, source.recover_environment(eval_env=True), episodes,
                             seed * 1000)
    finally:
        trunk.MLP.forward = gelu_forward


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--dataset", default="hdt/hopper/medium-v0")
    parser.add_argument("--variants", nargs="+", default=list(VARIANTS), choices=list(VARIANTS))
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--steps", type=int, default=1200)
    parser.add_argument("--episodes", type=int, default=5)
    parser.add_argument("--output", default=None)
    args = parser.parse_args()
    table = {}
    for variant in args.variants:
        returns = {seed: run(variant, args.dataset, args.steps, seed, args.episodes)
                   for seed in args.seeds}
        means = [float(np.mean(r)) for r in returns.values()]
        table[variant] = {"returns": returns, "seed_means": means}
        print(f"{variant:14s} " + "  ".join(f"{m:7.1f}" for m in means)
              + f"   mean {np.mean(means):7.1f} ± {np.std(means):5.1f}", flush=True)
    if args.output:
        Path(args.output).write_text(json.dumps(table, indent=2))


if __name__ == "__main__":
    main()
