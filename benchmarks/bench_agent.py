"""HDTAgent speed: training steps/s and predict ms per env step, at the reference sizes.

    .venv/bin/python benchmarks/bench_agent.py [--threads 2] [--train-steps 100] [--context-keep 10]
        [--precisions fp32 bf16] [--rounds 3]

Synthetic data (obs 17, action 6, 1000-step episodes), the reference hyper-parameters
(batch 64, K=20, embed 128, 3 layers, 1 head), both levels updated every step. ``predict`` is
timed over whole rollouts of 100 steps (context growing from 1 to past K) at batch 1 and 100,
with the sliding window (default) or a context that restarts from ``--context-keep`` steps.
With several ``--precisions`` the same agent (same weights, same batches) is timed in each
precision in turn, ``--rounds`` times, and each ratio to the first precision is the median of
the rounds' own ratios (this machine's speed drifts between minutes).
"""

import argparse
import dataclasses
import statistics
import time

import numpy as np
import torch
from gymnasium import spaces

from hdt_agent import HDTAgent, HDTConfig, TrajectoryDataset


def synthetic_dataset(n_steps: int = 100_000, obs_dim: int = 17, act_dim: int = 6):
    rng = np.random.default_rng(0)
    truncations = np.zeros(n_steps, bool)
    truncations[999::1000] = True
    return TrajectoryDataset.from_arrays(
        rng.normal(size=(n_steps, obs_dim)), rng.uniform(-1, 1, (n_steps, act_dim)),
        rng.normal(size=n_steps), np.zeros(n_steps, bool), truncations,
        action_space=spaces.Box(-1, 1, (act_dim,)))


def time_training(agent: HDTAgent, steps: int, repeats: int) -> list[float]:
    agent.learn(5)  # warm-up: allocator, first-call overheads
    rates = []
    for _ in range(repeats):
        start = time.perf_counter()
        agent.learn(steps)
        rates.append(steps / (time.perf_counter() - start))
    return rates


def time_predict(agent: HDTAgent, batch: int, rollout: int, repeats: int) -> list[float]:
    rng = np.random.default_rng(0)
    obs = rng.normal(size=(batch, agent.state_mean.shape[0])).astype(np.float32)
    times = []
    for _ in range(repeats):
        state = None
        start = time.perf_counter()
        for step in range(rollout):
            _, state = agent.predict(obs, state=state, episode_start=np.full(batch, step == 0))
        times.append((time.perf_counter() - start) / rollout * 1e3)
    return times


def summary(values: list[float]) -> str:
    return f"{statistics.median(values):.2f} (min {min(values):.2f}, max {max(values):.2f})"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--train-steps", type=int, default=100)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--rollout", type=int, default=100)
    parser.add_argument("--context-keep", type=int, default=None)
    parser.add_argument("--precisions", nargs="+", choices=("fp32", "bf16"), default=["fp32"])
    parser.add_argument("--rounds", type=int, default=1)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    # The reference size (HDTAgent's own defaults are the maze entry's).
    agent = HDTAgent(synthetic_dataset(), seed=0, device="cpu", context_keep=args.context_keep,
                     **dataclasses.asdict(HDTConfig.paper()))
    print(f"torch {torch.__version__}, {torch.get_num_threads()} threads, device cpu")
    cases = {"train": lambda: time_training(agent, args.train_steps, args.repeats)}
    for batch in (1, 100):
        cases[f"predict {batch}"] = lambda b=batch: time_predict(agent, b, args.rollout,
                                                                 args.repeats)
    for case, measure in cases.items():
        rounds = []
        for _ in range(args.rounds):
            timed = {}
            for precision in args.precisions:
                agent.precision = precision
                timed[precision] = measure()
            rounds.append(timed)
        for precision in args.precisions:
            values = [v for r in rounds for v in r[precision]]
            unit = "steps/s" if case == "train" else "ms per call"
            line = f"HDT {case}, {precision}: {summary(values)} {unit}"
            if case != "train":
                line += (f", {int(case.split()[1]) / statistics.median(values) * 1e3:,.0f} "
                         f"env steps/s, context_keep {args.context_keep}")
            if precision != args.precisions[0]:
                ratios = [statistics.median(r[args.precisions[0]]) / statistics.median(
                    r[precision]) for r in rounds]
                if case == "train":
                    ratios = [1 / x for x in ratios]
                line += (f"; speed-up over {args.precisions[0]} {statistics.median(ratios):.2f}x"
                         f" (rounds {', '.join(f'{x:.2f}' for x in ratios)})")
            print(line)


if __name__ == "__main__":
    main()
