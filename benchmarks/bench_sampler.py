"""Window sampler speed: one batch of 64 windows x K=20 from a 1M-transition dataset.

    .venv/bin/python benchmarks/bench_sampler.py [--steps 1000000]
"""

import argparse
import statistics
import time

import numpy as np

from hdt_agent.data import TrajectoryDataset, WindowSampler


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=1_000_000)
    parser.add_argument("--episode-length", type=int, default=1000)
    parser.add_argument("--obs-dim", type=int, default=17)
    parser.add_argument("--repeats", type=int, default=500)
    args = parser.parse_args()
    rng = np.random.default_rng(0)
    n = args.steps
    truncations = np.zeros(n, bool)
    truncations[args.episode_length - 1 :: args.episode_length] = True
    data = TrajectoryDataset.from_arrays(
        rng.normal(size=(n, args.obs_dim)).astype(np.float32),
        rng.uniform(-1, 1, (n, 6)).astype(np.float32),
        rng.normal(size=n), np.zeros(n, bool), truncations)
    sampler = WindowSampler(data, 20, data.subgoal_indices(), seed=0)
    times = []
    for _ in range(args.repeats):
        start = time.perf_counter()
        sampler.sample(64)
        times.append(time.perf_counter() - start)
    print(f"{data}: batch 64 x K=20 in {statistics.median(times) * 1e3:.3f} ms median "
          f"(min {min(times) * 1e3:.3f}, max {max(times) * 1e3:.3f}) over {args.repeats} batches")


if __name__ == "__main__":
    main()
