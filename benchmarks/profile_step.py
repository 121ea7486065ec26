"""Where the time goes: torch profiler tables for HDT training steps and cached acting.

    .venv/bin/python -m benchmarks.profile_step [--threads 2] [--rows 12]

Training: HDTAgent's own gradient steps (both levels, sampler included) at the reference size
(batch 64, K=20, embed 128, 3 layers). Acting: a 200-step rollout of ``predict`` at batch 100
with the key/value cache (``context_keep=K/2``). Ops are sorted by their own CPU time.
"""

import argparse

import numpy as np
import torch
from torch.profiler import ProfilerActivity, profile

from benchmarks.bench_agent import synthetic_dataset
from hdt_agent import HDTAgent


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--rows", type=int, default=12)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    agent = HDTAgent(synthetic_dataset(20_000), seed=0, device="cpu", context_keep=10)
    agent.learn(3)
    with profile(activities=[ProfilerActivity.CPU]) as training:
        agent.learn(10)
    print(f"HDT training, 10 steps, {args.threads} threads")
    print(training.key_averages().table(sort_by="self_cpu_time_total", row_limit=args.rows))

    observations = np.random.default_rng(0).normal(size=(200, 100, 17)).astype(np.float32)

    def rollout() -> None:
        state = None
        for t, obs in enumerate(observations):
            _, state = agent.predict(obs, state=state, episode_start=np.full(100, t == 0))

    rollout()
    with profile(activities=[ProfilerActivity.CPU]) as acting:
        rollout()
    print(f"HDT predict, batch 100, context_keep 10, 200 steps, {args.threads} threads")
    print(acting.key_averages().table(sort_by="self_cpu_time_total", row_limit=args.rows))


if __name__ == "__main__":
    main()
