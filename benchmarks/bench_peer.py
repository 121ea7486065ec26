"""Our HDT and DT against HuggingFace's ``DecisionTransformerModel``, side by side, one run.

    .venv/bin/python -m pip install "transformers>=4.40"     # benchmark-only (extra: bench)
    .venv/bin/python -m benchmarks.bench_peer [--threads 2] [--repeats 5] [--rounds 3]
        [--device cpu|cuda] [--precision fp32|bf16]

Every case runs in its own fresh process (so peak RSS is that case's own), on the same
synthetic batches: batch 64, K=20, embed 128, 3 layers, 1 head, dropout 0.1, AdamW, grad clip.
Training: our HDT (both levels per step), our DT (the same trunk with return tokens), the peer's
single DT, and two peer DTs updated per step (the proxy for HDT's two levels). Acting: whole
rollouts (context growing from 1 to past K) at batch 1, 10 and 100; ours through
``HDTAgent.predict`` with the sliding window (``context_keep=K``, the default: both levels
recomputed over the last K steps every step) and with the key/value cache
(``context_keep=K/2``), the peer re-running its padded context each step (two DTs for HDT).
The training cases run in ``--rounds`` rounds, ours right beside the peer's in each, and each
ratio ours/peer is the median of the rounds' ratios: this machine's speed drifts too much between
minutes for cases timed minutes apart to compare. Prints medians with min/max over repeats, the
ratios, the issue's targets met or missed, and the torch thread count. ``--precision bf16``
runs every forward pass, ours and the peer's, under the same ``torch.autocast`` to bfloat16
(our agent's ``precision="bf16"``); ``--device cuda`` runs everything on the GPU, timed with
``torch.cuda.synchronize``.

``--entries ALGO:DATASET ...`` times training at the zoo's own settings instead (the datasets
must have been made): ours is the zoo's agent for that run (its merged config, its sampler,
its weight average: ``HDTAgent.learn`` or ``DTAgent.learn`` on the real data); the peers are
d3rlpy's ``DecisionTransformer`` (its own trajectory sampler and update, the loop of its
``fit``) and HuggingFace's, one per network of ours (two for HDT), with the entry's batch,
context, width, layers, heads, dropout, learning rate, warm-up, weight decay and gradient
clip. The peers always embed past actions and returns (three tokens a step); where an entry
drops a token family (the maze entries remove past actions), ours has fewer tokens, which the
table states.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import resource
import statistics
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F

OBS, ACT, K, B, EMBED, LAYERS = 17, 6, 20, 64, 128, 3
EPISODE_STEPS = 200  # rollout length for acting: well past K


def synthetic_batch(seed: int = 0) -> dict[str, torch.Tensor]:
    g = torch.Generator().manual_seed(seed)
    mask = torch.ones(B, K, dtype=torch.bool)
    mask[: B // 4, : K // 2] = False  # a quarter of the windows are left-padded
    return {
        "states": torch.randn(B, K, OBS, generator=g),
        "subgoals": torch.randn(B, K, OBS, generator=g),
        "actions": torch.rand(B, K, ACT, generator=g) * 2 - 1,
        "rtg": torch.randn(B, K, 1, generator=g),
        "timesteps": torch.randint(0, 1000, (B, K), generator=g),
        "mask": mask,
    }


def peer_model():
    from transformers import DecisionTransformerConfig, DecisionTransformerModel

    config = DecisionTransformerConfig(
        state_dim=OBS, act_dim=ACT, hidden_size=EMBED, n_layer=LAYERS, n_head=1,
        n_inner=4 * EMBED, activation_function="gelu", max_ep_len=1000, n_positions=1024,
        resid_pdrop=0.1, embd_pdrop=0.1, attn_pdrop=0.1, action_tanh=True)
    return DecisionTransformerModel(config)


def peer_actions(model, b: dict[str, torch.Tensor]) -> torch.Tensor:
    out = model(states=b["states"], actions=b["actions"], returns_to_go=b["rtg"],
                timesteps=b["timesteps"], attention_mask=b["mask"].long(), return_dict=True)
    return out.action_preds


def autocast(device: str, precision: str) -> torch.autocast:
    return torch.autocast(device, dtype=torch.bfloat16, enabled=precision == "bf16")


def synchronize(device: str) -> None:
    if device == "cuda":
        torch.cuda.synchronize()


def train_case(case: str, steps: int, repeats: int, device: str = "cpu",
               precision: str = "fp32") -> list[float]:
    from hdt_agent.models import TokenSequenceModel, TrunkConfig, masked_mse
    from hdt_agent.training import fused_adamw

    batch = {k: v.to(device) for k, v in synthetic_batch().items()}
    trunk = TrunkConfig(embed_dim=EMBED, n_layers=LAYERS, n_heads=1, dropout=0.1)
    bounds = dict(out_low=-torch.ones(ACT, device=device), out_high=torch.ones(ACT, device=device))
    if case == "hdt":
        nets = [TokenSequenceModel({"state": OBS, "subgoal": OBS}, "state", OBS, trunk),
                TokenSequenceModel({"subgoal": OBS, "state": OBS, "action": ACT}, "state", ACT,
                                   trunk, **bounds)]

        def losses():
            g = nets[0]({"state": batch["states"], "subgoal": batch["subgoals"]},
                        batch["timesteps"], batch["mask"])
            a = nets[1]({"subgoal": batch["subgoals"], "state": batch["states"],
                         "action": batch["actions"]}, batch["timesteps"], batch["mask"])
            return [masked_mse(g, batch["subgoals"], batch["mask"]),
                    masked_mse(a, batch["actions"], batch["mask"])]
    elif case == "dt":
        nets = [TokenSequenceModel({"rtg": 1, "state": OBS, "action": ACT}, "state", ACT, trunk,
                                   **bounds)]

        def losses():
            a = nets[0]({"rtg": batch["rtg"], "state": batch["states"],
                         "action": batch["actions"]}, batch["timesteps"], batch["mask"])
            return [masked_mse(a, batch["actions"], batch["mask"])]
    else:
        nets = [peer_model() for _ in range(2 if case == "peer_2dt" else 1)]

        def losses():
            return [masked_mse(peer_actions(net, batch), batch["actions"], batch["mask"])
                    for net in nets]
    nets = [net.to(device) for net in nets]
    # Ours with the optimizer our agents use (fused AdamW); the peer's with torch's default.
    fused = fused_adamw(torch.device(device)) if case in ("hdt", "dt") else None
    optimizers = [torch.optim.AdamW(n.parameters(), lr=1e-4, weight_decay=1e-4, fused=fused)
                  for n in nets]
    for net in nets:
        net.train()

    def step():
        # Each network: its own backward, clip and AdamW step, as in HDT's training loop.
        with autocast(device, precision):
            step_losses = losses()
        for net, optimizer, loss in zip(nets, optimizers, step_losses, strict=True):
            optimizer.zero_grad(set_to_none=True)
            loss.backward()
            torch.nn.utils.clip_grad_norm_(net.parameters(), 0.25)
            optimizer.step()

    for _ in range(3):
        step()
    rates = []
    for _ in range(repeats):
        synchronize(device)
        start = time.perf_counter()
        for _ in range(steps):
            step()
        synchronize(device)
        rates.append(steps / (time.perf_counter() - start))
    return rates


def entry_case(case: str, entry: str, steps: int, repeats: int) -> list[float]:
    """Training steps/s of ``case`` ("ours", "d3rlpy" or "hf") at zoo entry ``entry``."""
    from benchmarks.profile_step import zoo_agent

    agent = zoo_agent(entry)
    copies = len(agent.networks)
    c = agent.config
    if case == "ours":
        def step_n(n: int) -> None:
            agent.learn(n)
    elif case == "d3rlpy":
        from d3rlpy.algos.utility import build_scalers_with_trajectory_slicer
        from hdt_agent.zoo.dt_check import d3rlpy_dataset, d3rlpy_dt

        data = d3rlpy_dataset(agent.dataset)
        algos = [d3rlpy_dt(c, agent.data_stats.rtg_scale or 1.0, agent.data_stats.max_timestep,
                           seed) for seed in range(copies)]
        for algo in algos:  # what d3rlpy's fit does before its loop
            build_scalers_with_trajectory_slicer(algo, data)
            algo.build_with_dataset(data)

        def step_n(n: int) -> None:
            for _ in range(n):
                for algo in algos:  # d3rlpy's fit: sample a batch, update
                    algo.update(data.sample_trajectory_batch(c.batch_size,
                                                             length=c.context_length))
    else:
        from transformers import DecisionTransformerConfig, DecisionTransformerModel

        from hdt_agent.models import masked_mse

        obs, act = int(agent.state_mean.shape[0]), int(np.prod(agent.action_space.shape))
        config = DecisionTransformerConfig(
            state_dim=obs, act_dim=act, hidden_size=c.embed_dim, n_layer=c.n_layers,
            n_head=c.n_heads, n_inner=4 * c.embed_dim, activation_function="gelu",
            max_ep_len=agent.data_stats.max_timestep, n_positions=1024,
            resid_pdrop=c.dropout, embd_pdrop=c.dropout, attn_pdrop=c.dropout, action_tanh=True)
        nets = [DecisionTransformerModel(config).train() for _ in range(copies)]
        optimizers = [torch.optim.AdamW(n.parameters(), lr=c.learning_rate,
                                        weight_decay=c.weight_decay) for n in nets]

        def step_n(n: int) -> None:
            for _ in range(n):
                batch = agent.sampler.sample(c.batch_size)
                b = {"states": batch.states, "actions": batch.actions,
                     "rtg": batch.returns_to_go, "timesteps": batch.timesteps,
                     "mask": batch.mask}
                for net, optimizer in zip(nets, optimizers, strict=True):
                    loss = masked_mse(peer_actions(net, b), b["actions"], b["mask"])
                    optimizer.zero_grad(set_to_none=True)
                    loss.backward()
                    torch.nn.utils.clip_grad_norm_(net.parameters(), c.grad_clip)
                    optimizer.step()
    step_n(5)
    rates = []
    for _ in range(repeats):
        start = time.perf_counter()
        step_n(steps)
        rates.append(steps / (time.perf_counter() - start))
    return rates


def entry_comparison(args: argparse.Namespace, measure) -> None:
    """Rounds of ours, d3rlpy's and HuggingFace's training at each zoo entry; prints the
    ratios (each the median of the rounds' own ratios)."""
    from benchmarks.profile_step import zoo_agent

    print(f"torch {torch.__version__}, {args.threads} threads, {args.repeats} repeats of "
          f"{args.train_steps} steps, {args.rounds} rounds; training steps/s (ours: every "
          "network of the agent; peers: one DT per network of ours)")
    summary = {}
    for entry in args.entries:
        agent = zoo_agent(entry)
        c = agent.config
        tokens = {name: len(net.token_names) for name, net in agent.networks.items()}
        print(f"{entry}: batch {c.batch_size}, K={c.context_length}, embed {c.embed_dim}, "
              f"{c.n_layers} layers, {c.n_heads} head(s), dropout {c.dropout:.3g}; our "
              f"tokens per step {tokens}, the peers' 3")
        rounds = [{case: measure(f"entry:{case}@{entry}") for case in ("ours", "d3rlpy", "hf")}
                  for _ in range(args.rounds)]
        medians = {case: statistics.median(v for r in rounds for v in r[case]["values"])
                   for case in rounds[0]}
        ratios = {peer: [statistics.median(r["ours"]["values"])
                         / statistics.median(r[peer]["values"]) for r in rounds]
                  for peer in ("d3rlpy", "hf")}
        for case, value in medians.items():
            print(f"  {case:8s} {value:8.2f} steps/s  peak RSS "
                  f"{max(r[case]['peak_rss_mb'] for r in rounds):.0f} MB")
        for peer, values in ratios.items():
            print(f"  ours / {peer}: {statistics.median(values):.2f}x (rounds "
                  f"{', '.join(f'{x:.2f}' for x in values)})")
        summary[entry] = {"steps_per_s": medians, "ratios": ratios, "tokens": tokens}
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps({"torch": torch.__version__, "threads": args.threads,
                                         "entries": summary}, indent=2))


def act_case(case: str, batch: int, repeats: int, device: str = "cpu",
             precision: str = "fp32") -> list[float]:
    rng = np.random.default_rng(0)
    observations = rng.normal(size=(EPISODE_STEPS, batch, OBS)).astype(np.float32)
    if case in ("hdt", "hdt_cached"):
        from benchmarks.bench_agent import synthetic_dataset
        from hdt_agent import HDTAgent, HDTConfig

        # The reference size, as the peer's (HDTAgent's own defaults are the maze entry's).
        agent = HDTAgent(synthetic_dataset(20_000), seed=0, device=device, precision=precision,
                         **dataclasses.asdict(HDTConfig.paper()),
                         context_keep=K // 2 if case == "hdt_cached" else None)

        def rollout():
            state = None
            for t in range(EPISODE_STEPS):
                _, state = agent.predict(observations[t], state=state,
                                         episode_start=np.full(batch, t == 0))
    else:
        nets = [peer_model().to(device).eval() for _ in range(2)]

        @torch.inference_mode()
        def rollout():
            # The peer's usual loop: keep the history, left-pad the last K steps, re-run; its
            # actions go back to the host each step, as an env's would.
            states = torch.zeros(batch, 0, OBS, device=device)
            actions = torch.zeros(batch, 0, ACT, device=device)
            for t in range(EPISODE_STEPS):
                observation = torch.as_tensor(observations[t], device=device)[:, None]
                states = torch.cat([states, observation], 1)
                actions = torch.cat([actions, torch.zeros(batch, 1, ACT, device=device)], 1)
                n = min(states.shape[1], K)
                pad = K - n
                b = {
                    "states": F.pad(states[:, -n:], (0, 0, pad, 0)),
                    "actions": F.pad(actions[:, -n:], (0, 0, pad, 0)),
                    "rtg": torch.zeros(batch, K, 1, device=device),
                    "timesteps": F.pad(torch.arange(t - n + 1, t + 1, device=device)
                                       .expand(batch, n), (pad, 0)),
                    "mask": F.pad(torch.ones(batch, n, dtype=torch.bool, device=device),
                                  (pad, 0)),
                }
                with autocast(device, precision):
                    peer_actions(nets[0], b)  # stands in for the high level
                    actions[:, -1] = peer_actions(nets[1], b)[:, -1]
                actions[:, -1].cpu()

    rollout()
    per_step = []
    for _ in range(repeats):
        synchronize(device)
        start = time.perf_counter()
        rollout()
        synchronize(device)
        per_step.append((time.perf_counter() - start) / EPISODE_STEPS * 1e3)
    return per_step


def run_case(args: argparse.Namespace) -> None:
    torch.set_num_threads(args.threads)
    torch.manual_seed(0)
    kind, name = args.case.split(":", 1)
    if kind == "entry":
        case, entry = name.split("@")
        values = entry_case(case, entry, args.train_steps, args.repeats)
    elif kind == "train":
        values = train_case(name, args.train_steps, args.repeats, args.device, args.precision)
    else:
        model, batch = name.split("@")
        values = act_case(model, int(batch), args.repeats, args.device, args.precision)
    peak_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    gpu_mb = torch.cuda.max_memory_allocated() / 2**20 if args.device == "cuda" else None
    print(json.dumps({"values": values, "peak_rss_mb": peak_mb, "peak_gpu_mb": gpu_mb}))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--rounds", type=int, default=3, help="training rounds, ours and peer's")
    parser.add_argument("--train-steps", type=int, default=10)
    parser.add_argument("--device", choices=("cpu", "cuda"), default="cpu")
    parser.add_argument("--precision", choices=("fp32", "bf16"), default="fp32")
    parser.add_argument("--json", type=Path, help="also write every case's figures here")
    parser.add_argument("--entries", nargs="+", metavar="ALGO:DATASET",
                        help="time training at these zoo entries against d3rlpy and "
                             "HuggingFace (e.g. hdt:pointmaze-medium dt:pointmaze-medium)")
    parser.add_argument("--case", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.case:
        return run_case(args)

    def measure(case: str) -> dict:
        command = [sys.executable, "-m", "benchmarks.bench_peer", "--case", case,
                   "--threads", str(args.threads), "--repeats", str(args.repeats),
                   "--train-steps", str(args.train_steps), "--device", args.device,
                   "--precision", args.precision]
        out = subprocess.run(command, check=True, capture_output=True, text=True).stdout
        return json.loads(out.strip().splitlines()[-1])

    if args.entries:
        return entry_comparison(args, measure)

    def show(label: str, result: dict, unit: str) -> None:
        v = result["values"]
        gpu = result.get("peak_gpu_mb")
        print(f"  {label:44s} {statistics.median(v):8.2f} {unit} (min {min(v):.2f}, "
              f"max {max(v):.2f})  peak RSS {result['peak_rss_mb']:.0f} MB"
              + (f", GPU {gpu:.0f} MB" if gpu is not None else ""))

    print(f"torch {torch.__version__}, {args.threads} threads, {args.device}, "
          f"{args.precision}, batch {B}, K={K}, embed {EMBED}, {LAYERS} layers, "
          f"{args.repeats} repeats")
    print(f"training (steps/s, higher is better; {args.rounds} rounds of the four cases, "
          "each ratio within a round)")
    rounds = [{name: measure(f"train:{name}") for name in ("hdt", "peer_2dt", "dt", "peer_dt")}
              for _ in range(args.rounds)]
    train = {name: {"values": [v for r in rounds for v in r[name]["values"]],
                    "peak_rss_mb": max(r[name]["peak_rss_mb"] for r in rounds)}
             for name in rounds[0]}
    for name, result in train.items():
        show(name, result, "steps/s")

    def ratios(ours: str, peer: str) -> list[float]:
        return [statistics.median(r[ours]["values"]) / statistics.median(r[peer]["values"])
                for r in rounds]

    hdt_ratios, dt_ratios = ratios("hdt", "peer_2dt"), ratios("dt", "peer_dt")
    hdt_ratio, dt_ratio = statistics.median(hdt_ratios), statistics.median(dt_ratios)
    targets = {
        "HDT train steps/s >= 2.0x peer two-DT": hdt_ratio >= 2.0,
        "DT train steps/s >= 1.5x peer DT": dt_ratio >= 1.5,
        "HDT training peak RSS <= peer two-DT": (train["hdt"]["peak_rss_mb"]
                                                 <= train["peer_2dt"]["peak_rss_mb"]),
    }
    for label, value, per_round, target in (
            ("HDT / peer two-DT proxy", hdt_ratio, hdt_ratios, "2.0x"),
            ("DT / peer DT", dt_ratio, dt_ratios, "1.5x")):
        print(f"  ratio {label + ':':24s} {value:.2f}x, rounds "
              f"{', '.join(f'{x:.2f}' for x in per_round)} (target {target})")
    print(f"acting, whole {EPISODE_STEPS}-step rollouts (ms per env step, lower is better)")
    cached_ms, acting = {}, {}
    for batch in (1, 10, 100):
        runs = {label: measure(f"act:{case}@{batch}") for label, case in (
            ("HDT predict, sliding window", "hdt"),
            ("HDT predict, KV cache keep K/2", "hdt_cached"), ("peer two DTs", "peer"))}
        acting[batch] = runs
        for label, result in runs.items():
            show(f"{label}, batch {batch}", result, "ms")
        o, c, p = (statistics.median(r["values"]) for r in runs.values())
        cached_ms[batch] = c
        print(f"  batch {batch}: env steps/s sliding {batch / o * 1e3:,.0f}, cached "
              f"{batch / c * 1e3:,.0f}, peer {batch / p * 1e3:,.0f}; ratio to peer "
              f"{p / o:.2f}x sliding, {p / c:.2f}x cached")
    targets["HDT predict (cached) <= 1 ms per env step at batch 1"] = cached_ms[1] <= 1.0
    targets["HDT predict (cached) >= 5,000 env steps/s at batch 100"] = (
        100 / cached_ms[100] * 1e3 >= 5000)
    print("targets (issue: performance against the DT peer)")
    for name, met in targets.items():
        print(f"  {'met   ' if met else 'MISSED'} {name}")
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps({
            "torch": torch.__version__, "device": args.device, "precision": args.precision,
            "threads": args.threads, "training_steps_per_s": train,
            "training_ratios": {"hdt_over_peer_2dt": hdt_ratios, "dt_over_peer_dt": dt_ratios},
            "acting_ms_per_env_step": acting}, indent=2))


if __name__ == "__main__":
    main()
