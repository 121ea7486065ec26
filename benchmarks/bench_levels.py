"""What HDT's second level costs, and what running both levels in one dispatch could win.

    .venv/bin/python -m benchmarks.bench_levels [--dataset pointmaze-medium] [--threads 1]
        [--steps 50] [--rounds 5]

1. **HDT over DT at the same width**: the zoo's HDT entry for ``--dataset`` against a DT with
   the same trunk and schedule (width, layers, heads, dropout, context, batch, learning rate,
   warm-up, weight average, past actions and timestep mode), both through their own ``learn``
   on the same data, in alternating rounds; the ratio is the median of the rounds' own ratios.
2. **The most that stacking could win**: both levels' trunks (the entry's size, its tokens per
   step) forward and backward one after the other, against one trunk on the two batches
   joined (2B windows: the same arithmetic in half the kernel calls, which is what stacking
   the levels' weights along a leading dimension would give, before its own costs: stacking
   the weights, per-level layer-norm scales, per-level read rows). The same at the reference
   size (batch 64, K=20, embed 128, 3 layers, the paper's 2 and 3 tokens a step: there the two
   levels differ in length, so one level would be padded).
"""

from __future__ import annotations

import argparse
import dataclasses
import statistics
import time

import torch

from hdt_agent.models import CausalTransformer, TrunkConfig

TRUNK_FIELDS = ("embed_dim", "n_layers", "n_heads", "dropout", "context_length", "batch_size",
                "learning_rate", "warmup_steps", "weight_decay", "grad_clip", "ema_decay",
                "past_actions", "timestep_mode", "sampling")


def rate(run, steps: int) -> float:
    start = time.perf_counter()
    run(steps)
    return steps / (time.perf_counter() - start)


def agents_at_one_width(dataset: str):
    """The zoo's HDT for ``dataset`` and a DT with HDT's trunk and schedule."""
    from hdt_agent.zoo.agents import DTAgent

    from benchmarks.profile_step import zoo_agent

    hdt = zoo_agent(f"hdt:{dataset}")
    same = {k: v for k, v in dataclasses.asdict(hdt.config).items() if k in TRUNK_FIELDS}
    return hdt, DTAgent(hdt.dataset, seed=0, **same)


def trunk_pair(config: TrunkConfig, batch: int, lengths: tuple[int, int]):
    """Forward and backward of two trunks on their own batches, and of one on both joined."""
    trunks = [CausalTransformer(config).train() for _ in lengths]
    joined = max(lengths)
    inputs = [torch.randn(batch, n, config.embed_dim) for n in lengths]
    both = torch.randn(2 * batch, joined, config.embed_dim)

    def run(x: torch.Tensor, trunk: CausalTransformer) -> None:
        x = x.requires_grad_()
        trunk(x, torch.ones(x.shape[:2], dtype=torch.bool)).sum().backward()

    def separate(n: int) -> None:
        for _ in range(n):
            for x, trunk in zip(inputs, trunks, strict=True):
                run(x, trunk)

    def stacked(n: int) -> None:
        for _ in range(n):
            run(both, trunks[0])

    return separate, stacked


def rounds_of(cases: dict, steps: int, rounds: int) -> dict[str, list[float]]:
    """Steps/s of every case, the cases alternating within each round."""
    for run in cases.values():
        run(3)  # warm-up
    result: dict[str, list[float]] = {name: [] for name in cases}
    for _ in range(rounds):
        for name, run in cases.items():
            result[name].append(rate(run, steps))
    return result


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--dataset", default="pointmaze-medium")
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--steps", type=int, default=50)
    parser.add_argument("--rounds", type=int, default=5)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    print(f"torch {torch.__version__}, {args.threads} thread(s), {args.rounds} rounds of "
          f"{args.steps} steps; ratios are medians of the rounds' own ratios")

    hdt, dt = agents_at_one_width(args.dataset)
    c = hdt.config
    print(f"1. HDT's {args.dataset} entry against a DT of its trunk: batch {c.batch_size}, "
          f"K={c.context_length}, embed {c.embed_dim}, {c.n_layers} layers; tokens per step "
          f"HDT {[len(n.token_names) for n in hdt.networks.values()]}, DT "
          f"{len(dt.networks['policy'].token_names)}")
    result = rounds_of({"hdt": hdt.learn, "dt": dt.learn}, args.steps, args.rounds)
    pairs = list(zip(result["hdt"], result["dt"], strict=True))
    print(f"   HDT {statistics.median(h for h, _ in pairs):.1f} steps/s, DT "
          f"{statistics.median(d for _, d in pairs):.1f}: one HDT step costs "
          f"{statistics.median(d / h for h, d in pairs):.2f}x one DT step (rounds "
          f"{', '.join(f'{d / h:.2f}' for h, d in pairs)})")

    sizes = {
        f"{args.dataset} entry": (TrunkConfig(c.embed_dim, c.n_layers, c.n_heads, c.dropout),
                                  c.batch_size, tuple(len(n.token_names) * c.context_length
                                                      for n in hdt.networks.values())),
        "reference": (TrunkConfig(128, 3, 1, 0.1), 64, (2 * 20, 3 * 20)),
    }
    print("2. both levels' trunks, forward and backward: one after the other, or as one "
          "trunk on both batches joined (the bound on stacking)")
    for label, (config, batch, lengths) in sizes.items():
        separate, stacked = trunk_pair(config, batch, lengths)
        result = rounds_of({"separate": separate, "joined": stacked}, args.steps, args.rounds)
        ratios = [j / s for s, j in zip(result["separate"], result["joined"], strict=True)]
        print(f"   {label} (batch {batch}, tokens {lengths}, embed {config.embed_dim}): "
              f"separate {statistics.median(result['separate']):.1f}/s, joined "
              f"{statistics.median(result['joined']):.1f}/s: at most "
              f"{statistics.median(ratios):.2f}x (rounds "
              f"{', '.join(f'{r:.2f}' for r in ratios)})")


if __name__ == "__main__":
    main()
