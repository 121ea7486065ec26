"""Does ``torch.compile`` pay for a whole zoo run? Compile time counted, on this machine.

    .venv/bin/python -m benchmarks.bench_compile [--entry hdt:pointmaze-medium] [--threads 1]
        [--steps 200] [--run-steps 5000]

The zoo's agent for ``--entry`` (the dataset must have been made), trained eagerly and then,
as a fresh agent of the same seed, with every network wrapped in ``torch.compile`` (inductor,
the default mode). The first compiled steps include the compiling; the steps after them are
timed as the eager ones. Prints both rates and what a ``--run-steps`` run would take each way,
compiling included. Dropout draws differ under inductor, so the two runs' losses are not
compared; this times, it does not check.
"""

from __future__ import annotations

import argparse
import time

import torch

from benchmarks.profile_step import zoo_agent


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--entry", default="hdt:pointmaze-medium")
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--steps", type=int, default=200)
    parser.add_argument("--run-steps", type=int, default=5000)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)

    eager = zoo_agent(args.entry)
    eager.learn(10)
    start = time.perf_counter()
    eager.learn(args.steps)
    eager_rate = args.steps / (time.perf_counter() - start)

    compiled = zoo_agent(args.entry)
    compiled.networks = {name: torch.compile(net) for name, net in compiled.networks.items()}
    start = time.perf_counter()
    compiled.learn(10)  # compiles (forward and backward graphs)
    first = time.perf_counter() - start
    start = time.perf_counter()
    compiled.learn(args.steps)
    compiled_rate = args.steps / (time.perf_counter() - start)

    eager_run = args.run_steps / eager_rate
    compiled_run = first + (args.run_steps - 10) / compiled_rate
    print(f"torch {torch.__version__}, {args.threads} thread(s), {args.entry}")
    print(f"eager {eager_rate:.1f} steps/s; compiled {compiled_rate:.1f} steps/s after "
          f"{first:.1f} s for its first 10 steps (compiling)")
    print(f"a {args.run_steps}-step run: eager {eager_run:.0f} s, compiled {compiled_run:.0f} s "
          f"({eager_run / compiled_run:.2f}x)")


if __name__ == "__main__":
    main()
