"""Our BC checked against a well-known one: ``imitation.algorithms.bc.BC`` on the same data.

    .venv/bin/python -m pip install --no-deps imitation==1.0.1   # pins old gymnasium/SB3
    .venv/bin/python -m hdt_agent.zoo bc-check --dataset pointmaze-umaze [--steps 3000] [--seed 0]

Both learners get the same transitions, batch size, learning rate, number of gradient steps
and two hidden layers of the same width, and are evaluated with SB3's ``evaluate_policy`` on
the same seeded episodes of the dataset's eval env. They differ where the two libraries do:
ours regresses tanh-bounded actions from normalised states (MSE, dropout, AdamW); imitation's
maximises a Gaussian log-likelihood with an entropy bonus on raw observations (Adam) and acts
with the Gaussian's mean. Agreement within noise says our BC is a fair baseline.
"""

from __future__ import annotations

import argparse
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from gymnasium.wrappers import FlattenObservation
from hdt_agent.zoo.agents import BCAgent
from hdt_agent.zoo.arguments import add_command, positive_int
from hdt_agent.zoo.config import load_budget, load_hyperparameters
from hdt_agent.zoo.datasets import load_dataset
from hdt_agent.zoo.datasets.commands import ensure_dataset
from stable_baselines3.common.evaluation import evaluate_policy
from stable_baselines3.common.logger import Logger
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.policies import ActorCriticPolicy
from stable_baselines3.common.vec_env import DummyVecEnv

from hdt_agent import TrajectoryDataset

__all__ = ["imitation_transitions", "train_imitation_bc", "compare_bc"]


def imitation_transitions(data: TrajectoryDataset) -> Any:
    """Every step of ``data`` as ``imitation.data.types.Transitions`` (flat observations)."""
    from imitation.data import types

    index = data.observation_rows()
    return types.Transitions(
        obs=data.observations[index], acts=data.actions, infos=np.array([{}] * len(data)),
        next_obs=data.observations[index + 1], dones=data.terminations | data.truncations)


def train_imitation_bc(data: TrajectoryDataset, steps: int, batch_size: int,
                       learning_rate: float, hidden_size: int, seed: int) -> ActorCriticPolicy:
    """imitation's BC with an SB3 policy of two ``hidden_size`` layers; returns the policy."""
    from imitation.algorithms import bc
    from imitation.util import logger as imitation_logger

    obs_space = gym.spaces.Box(-np.inf, np.inf, (data.obs_dim,), np.float32)
    policy = ActorCriticPolicy(obs_space, data.action_space, lambda _: learning_rate,
                               net_arch=[hidden_size, hidden_size])
    trainer = bc.BC(observation_space=obs_space, action_space=data.action_space,
                    rng=np.random.default_rng(seed), policy=policy,
                    demonstrations=imitation_transitions(data), batch_size=batch_size,
                    optimizer_kwargs={"lr": learning_rate},
                    # No folder: imitation's configure() would leave one in the temp root.
                    custom_logger=imitation_logger.HierarchicalLogger(Logger(None, []), []))
    trainer.train(n_batches=steps, log_interval=max(steps, 1), progress_bar=False)
    return trainer.policy


def compare_bc(dataset: str, steps: int | None = None, seed: int = 0, episodes: int = 20,
               n_envs: int = 10, **hyperparameters: Any) -> dict[str, tuple[float, float]]:
    """Train our BC and imitation's on ``dataset`` with the zoo's BC config; evaluate both.

    :param dataset: a Minari dataset id on disk with an eval env.
    :param steps: gradient steps (default: the config's ``total_steps``).
    :param seed: training and evaluation seed.
    :param episodes: evaluation episodes each.
    :param n_envs: parallel eval envs.
    :param hyperparameters: BC hyper-parameters in place of the config's (both learners).
    :return: ``{"ours": (mean, std), "imitation": (mean, std)}`` episode returns.
    """
    try:
        import imitation  # noqa: F401
    except ImportError:
        raise ImportError("the BC cross-check needs imitation: .venv/bin/python -m pip install "
                          "--no-deps imitation==1.0.1 (it pins old gymnasium and SB3)") from None

    table = {**load_hyperparameters("bc", dataset), **hyperparameters}
    steps = steps or load_budget("bc", dataset).get("total_steps", 10_000)
    source = load_dataset(dataset)
    ours = BCAgent(source, seed=seed, device="cpu", **table)
    ours.learn(steps)
    torch.manual_seed(seed)
    theirs = train_imitation_bc(ours.dataset, steps, table["batch_size"],
                                table["learning_rate"], table["hidden_size"], seed)

    def evaluate(policy: Any, wrap: Any) -> tuple[float, float]:
        # The same seeded episodes for both; imitation's policy reads flattened observations.
        env = DummyVecEnv([lambda: wrap(Monitor(source.recover_environment(eval_env=True)))
                           for _ in range(n_envs)])
        env.seed(seed)
        mean, std = evaluate_policy(policy, env, n_eval_episodes=episodes)
        return float(mean), float(std)

    return {"ours": evaluate(ours, lambda env: env),
            "imitation": evaluate(theirs, FlattenObservation)}


def _bc_check(args: argparse.Namespace) -> None:
    dataset_id = ensure_dataset(args.dataset, None, 0)
    results = compare_bc(dataset_id, steps=args.steps, seed=args.seed, episodes=args.episodes)
    print(f"BC on {dataset_id}, seed {args.seed}, {args.episodes} evaluation episodes each:")
    for name, (mean, std) in results.items():
        print(f"  {name:10s} return {mean:.2f} ± {std:.2f}")


def add_commands(commands: Any) -> None:
    """Add ``bc-check`` to the zoo's command line."""
    parser = add_command(commands, "bc-check", _bc_check,
                         "our BC against imitation's BC, same data")
    parser.add_argument("--dataset", default="pointmaze-umaze", help="Minari id or zoo alias")
    parser.add_argument("--steps", type=positive_int, default=None,
                        help="gradient steps (default: config)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--episodes", type=positive_int, default=20)
