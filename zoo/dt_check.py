"""Our DT checked against a well-known one: d3rlpy's ``DecisionTransformer`` on the same data.

    EXTRAS=peers scripts/install.sh        # puts d3rlpy 2.8.1 in without its pins
    .venv/bin/python -m hdt_agent.zoo dt-check --dataset hdt/hopper/medium-v0 [--steps 1200]

Both learners get the same transitions and the zoo's DT hyper-parameters for the dataset
(context length, width, layers, heads, dropout, batch size, AdamW learning rate, warm-up,
weight decay, gradient clipping), returns-to-go divided by the same scale, states standardised,
and the same target return; both are evaluated on the same seeded episodes of the dataset's
eval env, in one plain loop that hands each the reward of its last step. d3rlpy's states are
embedded by one linear layer (``VectorEncoderFactory([width], exclude_last_activation=True)``,
as in d3rlpy's own DT reproduction), so the two differ only where the libraries do: trunk,
initialisation, loss, padding and the optimizer's parameter groups.

On a Discrete action space the check is against d3rlpy's ``DiscreteDecisionTransformer``
(minGPT's Atari DT: cross-entropy, tanh on the embeddings), which warms its learning rate up
over tokens rather than steps: ``warmup_steps * batch_size * context_length`` tokens, and no
decay after (``final_tokens`` out of reach), as ours; timesteps as ours in episode mode
(``PositionEncodingType.SIMPLE``); acting greedily, as ours does by default.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from gymnasium import spaces
from hdt_agent.zoo.agents import DTAgent
from hdt_agent.zoo.arguments import add_command, command_line, positive_int
from hdt_agent.zoo.config import load_budget, load_hyperparameters
from hdt_agent.zoo.datasets import load_dataset
from hdt_agent.zoo.datasets.commands import ensure_dataset
from hdt_agent.zoo.peers import d3rlpy_module

from hdt_agent import TrajectoryDataset
from hdt_agent.rollout import flatten_observation

__all__ = ["d3rlpy_dataset", "d3rlpy_dt", "train_d3rlpy_dt", "play_episodes", "agent_policy",
           "compare_dt"]

Policy = Callable[[np.ndarray, float, bool], np.ndarray]


def d3rlpy_dataset(data: TrajectoryDataset) -> Any:
    """Every episode of ``data`` as a ``d3rlpy.dataset.MDPDataset`` (flat observations); an
    episode that ends neither terminated nor truncated counts as truncated."""
    d3rlpy = d3rlpy_module("the DT cross-check")
    ends = np.zeros(len(data), dtype=bool)
    ends[data.step_starts[1:] - 1] = True
    timeouts = (data.truncations | ends) & ~data.terminations
    # A Discrete space's one-hot rows as the integers d3rlpy reads as discrete actions.
    actions = (data.actions.argmax(axis=1) if isinstance(data.action_space, spaces.Discrete)
               else data.actions)
    return d3rlpy.dataset.MDPDataset(
        observations=data.observations[data.observation_rows()], actions=actions,
        rewards=data.rewards.astype(np.float32), terminals=data.terminations.astype(np.float32),
        timeouts=timeouts.astype(np.float32))


def d3rlpy_dt(config: Any, rtg_scale: float, max_timestep: int, seed: int,
              device: str = "cpu:0", discrete: bool = False) -> Any:
    """d3rlpy's DT (with ``discrete``, its ``DiscreteDecisionTransformer``: the module's
    docstring) with the hyper-parameters of our ``config`` (a :class:`DTConfig`, or any config
    with its fields), not yet built."""
    d3rlpy = d3rlpy_module("the DT cross-check")
    d3rlpy.seed(seed)
    common = dict(
        batch_size=config.batch_size, learning_rate=config.learning_rate,
        encoder_factory=d3rlpy.models.VectorEncoderFactory([config.embed_dim],
                                                           exclude_last_activation=True),
        observation_scaler=d3rlpy.preprocessing.StandardObservationScaler(),
        reward_scaler=d3rlpy.preprocessing.MultiplyRewardScaler(1.0 / rtg_scale),
        context_size=config.context_length, max_timestep=max_timestep,
        num_heads=config.n_heads, num_layers=config.n_layers, attn_dropout=config.dropout,
        resid_dropout=config.dropout, embed_dropout=config.dropout)
    if discrete:
        return d3rlpy.algos.DiscreteDecisionTransformerConfig(
            **common, optim_factory=d3rlpy.optimizers.GPTAdamWFactory(
                weight_decay=config.weight_decay, clip_grad_norm=config.grad_clip),
            warmup_tokens=config.warmup_steps * config.batch_size * config.context_length,
            final_tokens=2**62, position_encoding_type=d3rlpy.PositionEncodingType.SIMPLE,
        ).create(device=device)
    optimizer = d3rlpy.optimizers.GPTAdamWFactory(
        weight_decay=config.weight_decay, clip_grad_norm=config.grad_clip,
        lr_scheduler_factory=d3rlpy.optimizers.WarmupSchedulerFactory(config.warmup_steps))
    return d3rlpy.algos.DecisionTransformerConfig(**common, optim_factory=optimizer).create(
        device=device)


def train_d3rlpy_dt(data: TrajectoryDataset, steps: int, config: Any, rtg_scale: float,
                    max_timestep: int, seed: int) -> Any:
    """:func:`d3rlpy_dt` trained ``steps`` gradient steps on ``data`` on CPU; returns the
    algorithm."""
    d3rlpy = d3rlpy_module("the DT cross-check")
    algo = d3rlpy_dt(config, rtg_scale, max_timestep, seed,
                     discrete=isinstance(data.action_space, spaces.Discrete))
    algo.fit(d3rlpy_dataset(data), n_steps=steps, n_steps_per_epoch=steps, show_progress=False,
             logger_adapter=d3rlpy.logging.NoopAdapterFactory(), save_interval=steps + 1)
    return algo


def play_episodes(make_policy: Callable[[], Policy], env: Any, episodes: int,
                  seed: int) -> list[float]:
    """Returns of ``episodes`` episodes of ``env``, episode ``i`` reset with ``seed + i``; a
    fresh ``make_policy()`` is called as ``policy(observation, last_reward, first)``."""
    returns = []
    for episode in range(episodes):
        policy = make_policy()
        observation, _ = env.reset(seed=seed + episode)
        reward, total, first, done = 0.0, 0.0, True, False
        while not done:
            observation, reward, terminated, truncated, _ = env.step(
                policy(observation, reward, first))
            total, first, done = total + float(reward), False, terminated or truncated
        returns.append(total)
    return returns


def agent_policy(agent: DTAgent) -> Policy:
    """``agent`` as a :func:`play_episodes` policy: its own context cleared, each reward
    handed to ``predict`` for the returns-to-go."""
    agent.reset()
    return lambda obs, reward, first: agent.predict(
        obs, episode_start=np.array([first]), reward=reward)[0]


def compare_dt(dataset: str, steps: int | None = None, seed: int = 0, episodes: int = 5,
               **hyperparameters: Any) -> dict[str, Any]:
    """Train our DT and d3rlpy's on ``dataset`` with the zoo's DT config; play both on the
    same seeded episodes.

    :param dataset: a Minari dataset id on disk with an eval env.
    :param steps: gradient steps (default: the config's ``total_steps``).
    :param seed: training seed; episode ``i`` is reset with ``seed * 1000 + i``.
    :param episodes: evaluation episodes each.
    :param hyperparameters: DT hyper-parameters in place of the config's (both learners).
    :return: ``{"ours": returns, "d3rlpy": returns, "config": DTConfig as a dict}``, one
        return per episode.
    """
    d3rlpy = d3rlpy_module("the DT cross-check")
    table = {**load_hyperparameters("dt", dataset), **hyperparameters}
    steps = steps or load_budget("dt", dataset).get("total_steps", 10_000)
    source = load_dataset(dataset)
    ours = DTAgent(source, seed=seed, device="cpu", **table)
    ours.learn(steps)
    env = source.recover_environment(eval_env=True)
    # d3rlpy's timestep embedding covers the eval episode and every training one.
    max_timestep = max(env.spec.max_episode_steps or 0, int(ours.dataset.episode_lengths.max()))
    theirs = train_d3rlpy_dt(ours.dataset, steps, ours.config, ours.data_stats.rtg_scale,
                             max_timestep, seed)
    target = ours.data_stats.target_return

    greedy = d3rlpy.algos.GreedyTransformerActionSampler() if ours.discrete_actions else None

    def theirs_policy() -> Policy:
        wrapper = theirs.as_stateful_wrapper(target_return=target, action_sampler=greedy)
        # d3rlpy reads flat observations, flattened as our agent flattens them.
        return lambda obs, reward, first: wrapper.predict(
            flatten_observation(ours.observation_space, obs)[0][0], reward)

    return {"ours": play_episodes(lambda: agent_policy(ours), env, episodes, seed * 1000),
            "d3rlpy": play_episodes(theirs_policy, env, episodes, seed * 1000),
            "config": dataclasses.asdict(ours.config)}


def _dt_check(args: argparse.Namespace) -> None:
    dataset_id = ensure_dataset(args.dataset, None, 0)
    runs = []
    print(f"DT on {dataset_id}, {args.episodes} evaluation episodes per seed and learner:")
    for seed in args.seeds:
        result = compare_dt(dataset_id, steps=args.steps, seed=seed, episodes=args.episodes)
        runs.append({"seed": seed, **result})
        print(f"  seed {seed}: " + ", ".join(
            f"{name} {np.mean(result[name]):.1f} ± {np.std(result[name]):.1f}"
            for name in ("ours", "d3rlpy")))
    means = {name: [float(np.mean(run[name])) for run in runs] for name in ("ours", "d3rlpy")}
    print("  mean of seeds: " + ", ".join(
        f"{name} {np.mean(values):.1f} ± {np.std(values):.1f}" for name, values in means.items()))
    if args.output:
        Path(args.output).parent.mkdir(parents=True, exist_ok=True)
        Path(args.output).write_text(json.dumps(
            {"command": command_line(args), "dataset": dataset_id, "runs": runs,
             "mean_of_seeds": means}, indent=2))


def add_commands(commands: Any) -> None:
    """Add ``dt-check`` to the zoo's command line."""
    parser = add_command(commands, "dt-check", _dt_check,
                         "our DT against d3rlpy's DT, same data")
    parser.add_argument("--dataset", default="hdt/hopper/medium-v0", help="Minari id or zoo alias")
    parser.add_argument("--steps", type=positive_int, default=None,
                        help="gradient steps (default: config)")
    parser.add_argument("--seeds", type=int, nargs="+", default=[0])
    parser.add_argument("--episodes", type=positive_int, default=5)
    parser.add_argument("--output", default=None, help="write the returns as JSON here")
