"""Evaluation in a benchmark run: one episode per env at once, and cached acting.

    python -m benchmarks.bench_eval RUN [RUN ...] [--episodes 50] [--protocol-episodes 100]
        [--train-steps 200] [--seed 0] [--output FILE]

For each run folder (``logs/ALGO/DATASET_seedN``, from ``python -m hdt_agent.zoo train`` or
``benchmark``) it plays the final model's evaluation three ways and prints the return and the
wall time of each:

- ``10 envs, sliding``: the benchmark's evaluation until issue 16 (10 envs, each playing
  several episodes in a row; the original DT's sliding window);
- ``all at once, sliding``: one env per episode, episode ``i`` reset with ``seed + i``;
- ``all at once, cached K/2`` and ``cached 3K/4``: the same, acting with ``context_keep``
  half or three quarters of the context length (the context then holds K/2 to K, or 3K/4 to
  K, steps), with the paired difference to the sliding window on the same start states.

For the first run it also times ``--train-steps`` gradient steps and the three evaluations at
``--protocol-episodes`` episodes, and prints the share of a run spent evaluating under the
paper's protocol (that many episodes every 1,000 steps). Returns of the three modes differ:
the first two by their start states, the cached ones by what the agent sees (a shorter
context on some steps), which the paired differences measure.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path
from typing import Any

import numpy as np
from hdt_agent.zoo.datasets import load_dataset
from hdt_agent.zoo.evaluation import evaluate_agent, evaluation_env
from hdt_agent.zoo.variants import ALGOS

# mode -> (envs, None for one per episode; context_keep as a fraction of the context length)
MODES = {"10 envs, sliding": (10, None), "all at once, sliding": (None, None),
         "all at once, cached K/2": (None, 0.5), "all at once, cached 3K/4": (None, 0.75)}


def play_modes(agent: Any, dataset: Any, episodes: int, seed: int = 0) -> dict[str, Any]:
    """The evaluations of ``agent`` in every mode: returns (mean, std, and the paired
    difference to the sliding window on the same start states) and seconds."""
    rows: dict[str, Any] = {}
    for mode, (n_envs, fraction) in MODES.items():
        env = evaluation_env(dataset, n_envs or episodes, agent)
        keep = None if fraction is None else max(1, int(agent.config.context_length * fraction))
        start = time.perf_counter()
        returns, lengths = evaluate_agent(agent, env, episodes, seed, context_keep=keep)
        rows[mode] = {"context_keep": keep, "mean": float(np.mean(returns)),
                      "std": float(np.std(returns)), "seconds": time.perf_counter() - start,
                      "returns": returns, "lengths": lengths}
        env.close()
    sliding = np.array(rows["all at once, sliding"]["returns"])
    for row in rows.values():
        # Episodes come back as they end: in env order (paired) only if all end together.
        together = len(set(row["lengths"] + rows["all at once, sliding"]["lengths"])) == 1
        if row["context_keep"] is not None and together:
            difference = np.array(row["returns"]) - sliding
            row["paired_difference"] = float(difference.mean())
            row["paired_difference_se"] = float(difference.std(ddof=1) / np.sqrt(len(sliding)))
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("runs", nargs="+")
    parser.add_argument("--episodes", type=int, default=50)
    parser.add_argument("--protocol-episodes", type=int, default=100)
    parser.add_argument("--train-steps", type=int, default=200)
    parser.add_argument("--seed", type=int, default=0,
                        help="evaluation seed (a run's own evaluations used the run's seed)")
    parser.add_argument("--output", type=Path)
    args = parser.parse_args()
    report: dict[str, Any] = {"runs": {}}
    for index, run in enumerate(args.runs):
        folder = Path(run)
        spec = json.loads((folder / "config.json").read_text())["spec"]
        dataset = load_dataset(spec["dataset"])
        agent = ALGOS[spec["algo"]].agent_class.load(folder / "final_model.zip", dataset=dataset)
        rows = play_modes(agent, dataset, args.episodes, args.seed)
        report["runs"][run] = rows
        print(f"{run} ({args.episodes} episodes)")
        for mode, row in rows.items():
            paired = (f"   paired {row['paired_difference']:+6.1f} ± "
                      f"{row['paired_difference_se']:.1f}" if "paired_difference" in row else "")
            print(f"  {mode:25s} {row['mean']:7.1f} ± {row['std']:5.1f}   "
                  f"{row['seconds']:6.1f} s{paired}")
        if index == 0 and args.protocol_episodes:
            start = time.perf_counter()
            agent.learn(args.train_steps, reset_num_timesteps=False)
            per_1k = (time.perf_counter() - start) * 1000 / args.train_steps
            evaluations = play_modes(agent, dataset, args.protocol_episodes, args.seed)
            shares = {mode: row["seconds"] / (row["seconds"] + per_1k)
                      for mode, row in evaluations.items()}
            report["protocol"] = {"run": run, "episodes": args.protocol_episodes,
                                  "training_seconds_per_1k_steps": per_1k,
                                  "evaluation_seconds": {m: r["seconds"]
                                                         for m, r in evaluations.items()},
                                  "evaluation_share": shares}
            print(f"  paper's protocol ({args.protocol_episodes} episodes every 1,000 steps): "
                  f"training {per_1k:.1f} s per 1,000 steps")
            for mode, share in shares.items():
                print(f"  {mode:25s} evaluation {evaluations[mode]['seconds']:6.1f} s, "
                      f"{100 * share:4.1f}% of the run")
    if args.output:
        args.output.parent.mkdir(parents=True, exist_ok=True)
        args.output.write_text(json.dumps(report, indent=2))


if __name__ == "__main__":
    main()
