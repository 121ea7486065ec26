"""Sub-goal labelling speed: the O(T) hull sweep against the brute-force O(T^2) reference.

    .venv/bin/python benchmarks/bench_subgoals.py [--episodes 1000] [--steps 1000]

Labels ``episodes x steps`` dense random rewards with the fast method, then a subset with the
brute-force reference (every j for every i, vectorised per i with numpy), and prints both
throughputs and their ratio from the same run. Then it times ``reward_rate`` (held) beside
``reward_rate_hindsight`` on sparse rewards (2% of steps rewarded, maze-like), in one run.
"""

import argparse
import time

import numpy as np

from hdt_agent.subgoals import label_subgoals


def brute_force(rewards: np.ndarray) -> np.ndarray:
    prefix = np.concatenate(([0.0], np.cumsum(rewards)))
    T = len(rewards)
    out = np.empty(T, dtype=np.int64)
    for i in range(T):
        j = np.arange(i + 1, T + 1)
        out[i] = j[np.argmax((prefix[j] - prefix[i]) / (j - i))]
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=1000)
    parser.add_argument("--steps", type=int, default=1000)
    parser.add_argument("--brute-episodes", type=int, default=20)
    args = parser.parse_args()
    rng = np.random.default_rng(0)
    episodes = [rng.normal(size=args.steps) for _ in range(args.episodes)]

    start = time.perf_counter()
    for rewards in episodes:
        label_subgoals(rewards, hold=False)
    fast = time.perf_counter() - start
    start = time.perf_counter()
    for rewards in episodes[: args.brute_episodes]:
        assert np.array_equal(brute_force(rewards), label_subgoals(rewards, hold=False))
    brute = time.perf_counter() - start

    n_fast, n_brute = args.episodes * args.steps, args.brute_episodes * args.steps
    fast_rate, brute_rate = n_fast / fast, n_brute / brute
    print(f"fast (hull sweep): {n_fast:,} transitions in {fast:.3f} s "
          f"({fast_rate / 1e6:.2f} M transitions/s)")
    print(f"brute force:       {n_brute:,} transitions in {brute:.3f} s "
          f"({brute_rate / 1e6:.4f} M transitions/s), same labels")
    print(f"speed-up: {fast_rate / brute_rate:.0f}x at {args.steps} steps per episode")

    sparse = [(rng.random(args.steps) < 0.02).astype(np.float64) for _ in range(args.episodes)]
    times = {}
    for method in ("reward_rate", "reward_rate_hindsight"):
        start = time.perf_counter()
        for rewards in sparse:
            label_subgoals(rewards, method)
        times[method] = time.perf_counter() - start
        print(f"{method:22s} {n_fast:,} sparse transitions in {times[method]:.3f} s")
    print(f"hindsight / paper's rule: {times['reward_rate_hindsight'] / times['reward_rate']:.2f}x")


if __name__ == "__main__":
    main()
