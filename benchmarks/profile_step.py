"""Where a training step goes: its phases for the zoo's entries, and the ops inside them.

    .venv/bin/python -m benchmarks.profile_step [--entries hdt:pointmaze-medium ...]
        [--threads 1 2] [--steps 30] [--rows 0]

Each entry (``ALGO:DATASET``, the zoo's merged config for that run; the datasets must have
been made) trains ``--steps`` gradient steps through the agent's own ``learn`` under the torch
profiler, after a warm-up, once per thread count, each in a fresh process. The phases are the
agent's own methods, labelled for the profiler from outside (nothing in the library is
changed): ``sample`` (the window sampler), ``batches`` (a batch into each network's tensors),
``forward`` (the networks and their losses), ``backward``, ``clip`` (gradient norms),
``optimizer`` (AdamW), ``average`` (the weight average), and ``rest`` (the loop, logging,
callbacks). ``--rows N`` also prints the N ops with the most self CPU time. Each case is
first timed without the profiler (steps/s). ``--python OTHER/.venv/bin/python`` runs the
cases with another checkout's install, so that two versions are timed by the same script.

The defaults are the entries of issue 41: HDT and DT on the Medium maze (the README's main
job) and HDT on Hopper.
"""

from __future__ import annotations

import argparse
import functools
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import torch
from torch.profiler import ProfilerActivity, profile, record_function

PHASES = ("sample", "batches", "forward", "backward", "clip", "optimizer", "average")
DEFAULT_ENTRIES = ("hdt:pointmaze-medium", "dt:pointmaze-medium", "hdt:hopper-medium")


def zoo_agent(entry: str):
    """The agent a benchmark run of ``ALGO:DATASET`` builds, with the zoo's merged config."""
    from hdt_agent.zoo.datasets import load_dataset, resolve_dataset_id
    from hdt_agent.zoo.identity import RunSpec, run_identity
    from hdt_agent.zoo.variants import ALGOS

    algo, name = entry.split(":")
    dataset_id = resolve_dataset_id(name)
    data = load_dataset(dataset_id)
    identity = run_identity(RunSpec(algo, dataset_id, 0), data)
    return ALGOS[algo].agent_class(data, seed=0, **identity["hyperparameters"])


def labelled(label: str, function):
    @functools.wraps(function)
    def wrapper(*args, **kwargs):
        with record_function(label):
            return function(*args, **kwargs)
    return wrapper


def label_phases(agent) -> None:
    """Wrap the agent's phases in profiler labels (instance attributes, so only this agent)."""
    agent.sampler.sample = labelled("sample", agent.sampler.sample)
    agent._level_batches = labelled("batches", agent._level_batches)
    if hasattr(agent, "_level_loss"):  # a network's forward and its loss
        agent._level_loss = labelled("forward", agent._level_loss)
    else:
        for net in agent.networks.values():
            net.forward = labelled("forward", net.forward)
    torch.Tensor.backward = labelled("backward", torch.Tensor.backward)
    torch.nn.utils.clip_grad_norm_ = labelled("clip", torch.nn.utils.clip_grad_norm_)
    for optimizer in agent.optimizers.values():
        optimizer.step = labelled("optimizer", optimizer.step)
    if agent.average is not None:
        agent.average.update = labelled("average", agent.average.update)


def run_case(entry: str, threads: int, steps: int, rows: int) -> dict:
    torch.set_num_threads(threads)
    agent = zoo_agent(entry)
    label_phases(agent)
    agent.learn(10)  # warm-up: allocator, first calls
    start = time.perf_counter()
    agent.learn(steps)
    plain = steps / (time.perf_counter() - start)
    with profile(activities=[ProfilerActivity.CPU]) as prof:
        start = time.perf_counter()
        agent.learn(steps)
        wall = time.perf_counter() - start
    averages = prof.key_averages()
    ms = {phase: 0.0 for phase in PHASES}
    for event in averages:
        if event.key in ms:
            ms[event.key] += event.cpu_time_total / 1e3 / steps
    ms = {k: v for k, v in ms.items() if v}
    ms["rest"] = wall * 1e3 / steps - sum(ms.values())
    table = averages.table(sort_by="self_cpu_time_total", row_limit=rows) if rows else ""
    return {"entry": entry, "threads": threads, "steps_per_s": plain,
            "ms_per_step": wall * 1e3 / steps,
            "phases_ms": ms, "ops": table}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--entries", nargs="+", default=list(DEFAULT_ENTRIES))
    parser.add_argument("--threads", nargs="+", type=int, default=[1, 2])
    parser.add_argument("--steps", type=int, default=30)
    parser.add_argument("--rows", type=int, default=0)
    parser.add_argument("--python", default=sys.executable,
                        help="the interpreter of the cases: another checkout's venv times "
                             "that checkout's library with this script")
    parser.add_argument("--case", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.case:
        entry, threads = args.case.rsplit("@", 1)
        print(json.dumps(run_case(entry, int(threads), args.steps, args.rows)))
        return
    print(f"torch {torch.__version__}, {args.python}; steps/s unprofiled, then ms per "
          "gradient step profiled (the profiler adds a little to every op), each case in a "
          "fresh process")
    print(f"{'entry':28s} {'thr':>3s} {'/s':>6s} {'step':>7s}  " + "  ".join(
        f"{p:>9s}" for p in (*PHASES, "rest")))
    for entry in args.entries:
        for threads in args.threads:
            # By path, from the temp folder: the interpreter's own hdt_agent is imported.
            out = subprocess.run(
                [args.python, str(Path(__file__).resolve()), "--case", f"{entry}@{threads}",
                 "--steps", str(args.steps), "--rows", str(args.rows)],
                check=True, capture_output=True, text=True, cwd=tempfile.gettempdir()).stdout
            result = json.loads(out.strip().splitlines()[-1])
            phases = result["phases_ms"]
            print(f"{entry:28s} {threads:3d} {result['steps_per_s']:6.1f} "
                  f"{result['ms_per_step']:7.1f}  " + "  ".join(
                      f"{phases.get(p, 0.0):9.2f}" for p in (*PHASES, "rest")), flush=True)
            if result["ops"]:
                print(result["ops"])


if __name__ == "__main__":
    main()
