"""Where our DT and d3rlpy's differ, measured one difference at a time (issue 17).

    .venv/bin/python -m benchmarks.dt_parity --variants ours timestep-init gpt-init relu \
        wd-groups --seeds 0 1 2 [--steps 1200] [--episodes 5] [--output FILE]

Each variant is our ``DTAgent`` with the zoo's DT config for the dataset and one of d3rlpy's
choices (or our former one) put in after construction; every one plays the seeded episodes of
``hdt_agent.zoo.dt_check`` (episode ``i`` of seed ``s`` reset with ``1000 s + i``), so its
returns sit beside ``python -m hdt_agent.zoo dt-check``'s for d3rlpy.

- ``torch-init``: torch's default initialisation everywhere, our default until issue 17 (the
  timestep embedding from N(0, 1)); today's default is ``d3rlpy-init``'s (see
  :func:`hdt_agent.models.gpt_init`), so the rows of issue 17 measured on top of the old
  default are ``torch-init+relu`` and so on.
- ``timestep-init``: the timestep embedding drawn from N(0, 0.02) (torch's default: N(0, 1)).
- ``gpt-init``: every linear and embedding weight from N(0, 0.02), biases 0 (GPT-2's, as in
  d3rlpy's trunk and HuggingFace's DT).
- ``d3rlpy-init``: d3rlpy's initialisation: the blocks' linear weights and the timestep
  embedding from N(0, 0.02), biases 0, but the token embeddings and the head as torch makes
  them (d3rlpy builds those after applying its init).
- ``sum-loss``: d3rlpy's loss, squared errors summed over action dimensions and averaged over
  every step of the batch, padding included (ours: the mean over dimensions and real steps).
- ``relu``: ReLU in the blocks' MLPs (ours: GELU).
- ``wd-groups``: weight decay only on linear weights (d3rlpy's GPTAdamW), not on biases, layer
  norms and embeddings.

Variants join with ``+`` (``gpt-init+relu+wd-groups``: all of d3rlpy's choices at once).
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
from hdt_agent.zoo.datasets import load_dataset
from hdt_agent.zoo.dt_check import agent_policy, play_episodes
from torch import nn

from hdt_agent import models as trunk
from hdt_agent import sequence


def _torch_init(agent: DTAgent) -> None:
    for module in agent.networks["policy"].modules():
        if isinstance(module, (nn.Linear, nn.Embedding, nn.LayerNorm)):
            module.reset_parameters()


def _timestep_init(agent: DTAgent) -> None:
    trunk.gpt_init(agent.networks["policy"].embed_timestep)


# Module by module in ``modules()`` order (``apply`` visits them in another order, which would
# draw other weights than the recorded runs).
def _gpt_init(agent: DTAgent) -> None:
    for module in agent.networks["policy"].modules():
        trunk.gpt_init(module)


def _d3rlpy_init(agent: DTAgent) -> None:
    policy = agent.networks["policy"]
    for module in policy.trunk.modules():
        if isinstance(module, nn.Linear):
            trunk.gpt_init(module)
    trunk.gpt_init(policy.embed_timestep)


def _sum_loss(prediction: torch.Tensor, target: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    return (((prediction - target) ** 2).sum(dim=-1) * mask).mean()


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
    "ours": None, "torch-init": _torch_init, "timestep-init": _timestep_init, "gpt-init": _gpt_init,
    "d3rlpy-init": _d3rlpy_init, "sum-loss": None, "relu": None, "wd-groups": _wd_groups}


def run(variant: str, dataset: str, steps: int, seed: int, episodes: int) -> list[float]:
    """Returns of ``variant`` trained ``steps`` steps with ``seed`` on ``episodes`` episodes."""
    names = variant.split("+")
    gelu_forward, mean_loss = trunk.MLP.forward, sequence.masked_mse
    if "relu" in names:
        trunk.MLP.forward = _relu_forward
    if "sum-loss" in names:
        sequence.masked_mse = _sum_loss
    try:
        source = load_dataset(dataset)
        agent = DTAgent(source, seed=seed, device="cpu", **load_hyperparameters("dt", dataset))
        for name in names:
            if VARIANTS[name] is not None:
                VARIANTS[name](agent)
        agent.learn(steps)
        return play_episodes(lambda: agent_policy(agent), source.recover_environment(
            eval_env=True), episodes, seed * 1000)
    finally:
        trunk.MLP.forward, sequence.masked_mse = gelu_forward, mean_loss


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--dataset", default="hdt/hopper/medium-v0")
    parser.add_argument("--variants", nargs="+", default=list(VARIANTS),
                        help=f"of {list(VARIANTS)}, or several joined with +")
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--steps", type=int, default=1200)
    parser.add_argument("--episodes", type=int, default=5)
    parser.add_argument("--output", default=None)
    args = parser.parse_args()
    for variant in args.variants:
        if not set(variant.split("+")) <= set(VARIANTS):
            parser.error(f"unknown variant {variant!r}; choose from {list(VARIANTS)}")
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
