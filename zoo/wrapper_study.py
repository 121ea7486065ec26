"""Does HDT's sub-goal help another agent? PPO on the raw env vs PPO on the wrapped env.

``python -m hdt_agent.zoo.wrapper_study [--timesteps N] ...`` trains (or loads) an HDT agent on a
local goal-observed PointMaze dataset, then trains PPO (``MultiInputPolicy``, same seed, same
budget) three times: on the raw env, on the env wrapped with
:class:`hdt_agent.wrappers.SubGoalVecEnvWrapper`
(bonus off), and wrapped with the sub-goal reaching bonus on. Each PPO is evaluated on the
unshaped task (sparse reward, episodes end at the goal, so an episode's return is its success)
and the success rates are printed side by side, with HDT's own as a reference.
"""

from __future__ import annotations

import argparse
import functools
import json
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from hdt_agent.wrappers import SubGoalVecEnvWrapper
from hdt_agent.zoo.datasets.pointmaze import make_env
from stable_baselines3 import PPO
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.evaluation import evaluate_policy
from stable_baselines3.common.vec_env import VecEnv

from hdt_agent import HDTAgent

__all__ = ["main", "build_parser", "run_study"]

EVAL_SEED_OFFSET = 10_000  # evaluation episodes never reuse a training reset seed


def build_parser() -> argparse.ArgumentParser:
    """The command's arguments (``python -m hdt_agent.zoo.wrapper_study --help``)."""
    parser = argparse.ArgumentParser(prog="python -m hdt_agent.zoo.wrapper_study",
                                     description=__doc__.splitlines()[0])
    parser.add_argument("--timesteps", type=int, default=50_000,
                        help="PPO env steps per run (the fixed budget)")
    parser.add_argument("--maze", default="umaze", choices=["umaze", "medium", "large"])
    parser.add_argument("--agent", default=None,
                        help="a saved HDTAgent to use (default: train one on the dataset)")
    parser.add_argument("--hdt-steps", type=int, default=2_000,
                        help="HDT gradient steps when training one")
    parser.add_argument("--dataset-steps", type=int, default=20_000,
                        help="transitions of the dataset if it has to be made")
    parser.add_argument("--n-envs", type=int, default=8, help="parallel envs for PPO")
    parser.add_argument("--episodes", type=int, default=50, help="evaluation episodes per run")
    parser.add_argument("--bonus-scale", type=float, default=0.01,
                        help="sub-goal reaching bonus of the bonus run")
    parser.add_argument("--bonus-threshold", type=float, default=0.5,
                        help="distance (achieved_goal to the sub-goal's) that counts as reached")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", default="logs/wrapper_study",
                        help="folder for the HDT agent and results.json")
    return parser


def _hdt_agent(args: argparse.Namespace, out: Path) -> HDTAgent:
    """The saved agent given, or one trained on the maze's goal-observed zoo dataset."""
    if args.agent:
        return HDTAgent.load(args.agent, device="cpu")
    from hdt_agent.zoo.config import load_hyperparameters
    from hdt_agent.zoo.datasets import dataset_exists, make_dataset

    dataset_id = f"hdt/pointmaze/{args.maze}-goal-v0"
    if not dataset_exists(dataset_id):
        print(f"making {dataset_id} ({args.dataset_steps:,} steps) ...")
        make_dataset(dataset_id, steps=args.dataset_steps, seed=args.seed)
    agent = HDTAgent.from_minari(dataset_id, seed=args.seed,
                                 **load_hyperparameters("hdt", dataset_id))
    print(f"training HDT for {args.hdt_steps:,} gradient steps on {dataset_id}")
    agent.learn(args.hdt_steps, progress_bar=True)
    path = agent.save(out / f"hdt_{args.maze}_goal.zip")
    print(f"saved HDT to {path}")
    return agent


def _success(policy: Any, env: VecEnv, episodes: int, seed: int) -> dict[str, float]:
    """Success rate and mean length over ``episodes`` deterministic episodes (Monitor's
    returns: the env's own sparse reward, never the bonus)."""
    env.seed(seed)
    returns, lengths = evaluate_policy(policy, env, n_eval_episodes=episodes,
                                       deterministic=True, return_episode_rewards=True)
    return {"success_rate": float(np.mean(np.asarray(returns) > 0)),
            "mean_length": float(np.mean(lengths))}


def run_study(args: argparse.Namespace) -> dict[str, dict[str, float]]:
    """Train and evaluate the three PPO runs (and HDT itself); return their results by name.

    :param args: parsed :func:`build_parser` arguments.
    """
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    agent = _hdt_agent(args, out)
    env_fn = functools.partial(make_env, args.maze, continuing_task=False)

    def raw(n_envs: int, seed: int) -> VecEnv:
        # Monitor sits inside any sub-goal wrapper, so it records the unshaped reward.
        return make_vec_env(env_fn, n_envs=n_envs, seed=seed)

    def wrapped(bonus_scale: float) -> Callable[[int, int], VecEnv]:
        return lambda n_envs, seed: SubGoalVecEnvWrapper(
            raw(n_envs, seed), agent, bonus_scale=bonus_scale,
            bonus_threshold=args.bonus_threshold)

    runs = {"PPO raw env": raw, "PPO + sub-goal": wrapped(0.0),
            f"PPO + sub-goal + bonus {args.bonus_scale:g}": wrapped(args.bonus_scale)}
    eval_seed = args.seed + EVAL_SEED_OFFSET
    results = {}
    for name, make in runs.items():
        print(f"training {name} for {args.timesteps:,} env steps ...", flush=True)
        start = time.perf_counter()
        model = PPO("MultiInputPolicy", make(args.n_envs, args.seed), n_steps=256,
                    batch_size=256, seed=args.seed, verbose=0)
        model.learn(args.timesteps)
        seconds = time.perf_counter() - start
        results[name] = {**_success(model, make(args.n_envs, eval_seed), args.episodes,
                                    eval_seed), "train_seconds": seconds}
    results["HDT itself (reference)"] = {
        **_success(agent, raw(args.n_envs, eval_seed), args.episodes, eval_seed),
        "train_seconds": float("nan")}
    (out / "results.json").write_text(json.dumps({"args": vars(args), "results": results},
                                                 indent=2))
    return results


def _print_table(args: argparse.Namespace, results: dict[str, dict[str, float]]) -> None:
    print(f"\nPointMaze {args.maze}, PPO MultiInputPolicy, {args.timesteps:,} env steps per run, "
          f"{args.n_envs} envs, seed {args.seed}; {args.episodes} deterministic evaluation "
          "episodes each (sparse reward, ends at the goal)")
    width = max(len(name) for name in results)
    print(f"  {'run':{width}s}  success  mean length  train time")
    for name, r in results.items():
        seconds = "-" if np.isnan(r["train_seconds"]) else f"{r['train_seconds']:.0f} s"
        print(f"  {name:{width}s}  {r['success_rate']:7.2f}  {r['mean_length']:11.1f}  "
              f"{seconds:>10s}")


def main(argv: list[str] | None = None) -> dict[str, dict[str, float]]:
    """Entry point of ``python -m hdt_agent.zoo.wrapper_study``; returns the results it prints.

    :param argv: command-line arguments (``None``: ``sys.argv[1:]``).
    """
    import torch

    args = build_parser().parse_args(argv)
    torch.set_num_threads(1)  # small networks: one thread is as fast, and leaves cores free
    results = run_study(args)
    _print_table(args, results)
    return results


if __name__ == "__main__":
    main()
