"""Gradient steps per second of the value-based offline methods users would pick instead of HDT
(IQL, TD3+BC, CQL, ReBRAC), beside the zoo's HDT and DT, on one zoo dataset.

    EXTRAS=peers scripts/install.sh        # puts d3rlpy 2.8.1 in without its pins
    .venv/bin/python -m benchmarks.bench_offline_rl [--dataset hdt/hopper/medium-v0]
        [--steps 300] [--rounds 3] [--threads 1] [--d3rlpy-fit]

The question it answers: what budget is fair, in steps, for an MLP method beside a transformer
(issue 43). Every learner is a zoo algorithm with its config entry for the dataset, trained by
its ``learn`` on the same data: ``hdt``, ``dt`` and the peers ``iql``, ``td3bc``, ``cql``,
``rebrac`` (zoo/peers.py: d3rlpy's updates on the zoo's transition sampler). ``--d3rlpy-fit``
adds d3rlpy's own ``fit`` loop for the four (its Python-loop replay buffer, its configs'
defaults), the reference the zoo's peers are compared with. The learners run in ``--rounds``
rounds, each round every learner once, and each one's speed is the median of its rounds: this
machine's speed drifts too much between minutes for learners timed minutes apart to compare.
Prints steps/s and each learner's speed relative to HDT's.
"""

from __future__ import annotations

import argparse
import statistics
import time
from collections.abc import Callable

import torch

PEERS = ("iql", "td3bc", "cql", "rebrac")
D3RLPY_CONFIGS = {"iql": "IQLConfig", "td3bc": "TD3PlusBCConfig", "cql": "CQLConfig",
                  "rebrac": "ReBRACConfig"}


def d3rlpy_learner(name: str, data: object, seed: int) -> Callable[[int], None]:
    """A function that trains d3rlpy's ``name`` with its own ``fit`` for a number of steps."""
    from hdt_agent.zoo.peers import d3rlpy_module

    d3rlpy = d3rlpy_module("the d3rlpy reference rows")
    d3rlpy.seed(seed)
    algo = getattr(d3rlpy.algos, D3RLPY_CONFIGS[name])().create(device="cpu:0")
    algo.build_with_dataset(data)

    def train(steps: int) -> None:
        algo.fit(data, n_steps=steps, n_steps_per_epoch=steps, show_progress=False,
                 save_interval=10**9, logger_adapter=d3rlpy.logging.NoopAdapterFactory())

    return train


def zoo_learner(algo: str, dataset_id: str, seed: int) -> Callable[[int], None]:
    """A function that trains the zoo's ``algo`` (its config entry for the dataset)."""
    from hdt_agent.zoo.datasets import load_dataset
    from hdt_agent.zoo.variants import ALGOS

    variant = ALGOS[algo]
    agent = variant.agent_class(load_dataset(dataset_id), seed=seed,
                                **variant.hyperparameters(dataset_id))
    return lambda steps: agent.learn(steps, reset_num_timesteps=False)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--dataset", default="hdt/hopper/medium-v0")
    parser.add_argument("--steps", type=int, default=300, help="gradient steps per timing")
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--d3rlpy-fit", action="store_true",
                        help="also time d3rlpy's own fit loop for the four peers")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)

    from hdt_agent.zoo.datasets import load_dataset
    from hdt_agent.zoo.dt_check import d3rlpy_dataset

    from hdt_agent import TrajectoryDataset

    learners = {algo: zoo_learner(algo, args.dataset, args.seed)
                for algo in ("hdt", "dt", *PEERS)}
    if args.d3rlpy_fit:
        data = d3rlpy_dataset(TrajectoryDataset.from_minari(load_dataset(args.dataset)))
        learners.update({f"{name} (fit)": d3rlpy_learner(name, data, args.seed)
                         for name in PEERS})
    for train in learners.values():
        train(10)  # warm-up: first-step allocations and lazy imports
    rates: dict[str, list[float]] = {name: [] for name in learners}
    for _ in range(args.rounds):
        for name, train in learners.items():
            start = time.perf_counter()
            train(args.steps)
            rates[name].append(args.steps / (time.perf_counter() - start))
    hdt = statistics.median(rates["hdt"])
    print(f"{args.dataset}, {args.steps} steps x {args.rounds} rounds, {args.threads} torch "
          f"thread(s), torch {torch.__version__}")
    print(f"{'learner':12s} {'steps/s':>9s} {'min':>8s} {'max':>8s} {'x HDT':>7s}")
    for name, values in rates.items():
        median = statistics.median(values)
        print(f"{name:12s} {median:9.1f} {min(values):8.1f} {max(values):8.1f} "
              f"{median / hdt:7.2f}")


if __name__ == "__main__":
    main()
