"""Loading a 1M-transition Minari dataset: Minari's read against the flat cache.

    python benchmarks/bench_load.py [--dataset hdt/pointmaze/medium-v0]

Reads the dataset twice with an empty cache folder (``HDT_AGENT_CACHE`` set to a fresh
temporary folder): the first read goes through Minari and writes the cache, the second reads
the cache. Prints both times and checks the arrays are identical.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time

import numpy as np


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--dataset", default="hdt/pointmaze/medium-v0")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as cache:
        os.environ["HDT_AGENT_CACHE"] = cache
        from hdt_agent.data import TrajectoryDataset

        start = time.perf_counter()
        first = TrajectoryDataset.from_minari(args.dataset)
        minari_read = time.perf_counter() - start
        start = time.perf_counter()
        second = TrajectoryDataset.from_minari(args.dataset)
        cached_read = time.perf_counter() - start
    same = all(np.array_equal(getattr(first, k), getattr(second, k))
               for k in ("observations", "actions", "rewards", "terminations", "truncations",
                         "episode_lengths"))
    print(f"{args.dataset}: {len(first):,} transitions, {first.num_episodes:,} episodes")
    print(f"  through Minari (and writing the cache) {minari_read:6.2f} s")
    print(f"  from the cache                         {cached_read:6.2f} s")
    print(f"  identical arrays: {same}")


if __name__ == "__main__":
    main()
