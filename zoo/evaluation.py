"""How the zoo evaluates an agent: SB3's ``evaluate_policy`` on seeded copies of the dataset's
eval env, and the callback that does so during training.

Episode ``i`` of an evaluation resets with ``seed + i`` on an env of its own, as if played
alone, so every evaluation of every run of a seed plays the same start states. The agent acts
with a cached context that restarts from its last three quarters (a config entry's
``eval_context_keep`` sets it; the context length itself is the original DT's sliding window).
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.evaluation import evaluate_policy
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env import DummyVecEnv, VecEnv

from hdt_agent import OfflineAgent
from hdt_agent.config import check_context_keep
from hdt_agent.rollout import flatten_nested

__all__ = ["evaluation_env", "evaluate_agent", "EvaluationLog", "read_evaluations"]


def evaluation_env(dataset: Any, n_envs: int, agent: OfflineAgent) -> VecEnv:
    """``n_envs`` copies of ``dataset``'s (a ``MinariDataset``) eval env, each in a
    ``Monitor``, as one ``DummyVecEnv`` wrapped as ``agent`` acts on it."""
    def make() -> Monitor:
        return Monitor(flatten_nested(dataset.recover_environment(eval_env=True)))

    env = DummyVecEnv([make] * n_envs)
    return agent.wrap_env(env)


def evaluate_agent(agent: OfflineAgent, env: VecEnv, n_episodes: int, seed: int,
                   context_keep: int | None = None) -> tuple[list[float], list[int]]:
    """Play ``n_episodes`` episodes with SB3's ``evaluate_policy``: their returns and lengths.

    ``env`` is seeded first (its env ``i`` with ``seed + i``), so with as many envs as
    episodes episode ``i`` starts from reset seed ``seed + i`` and the result equals playing
    the episodes one by one, each on one env seeded so; with fewer envs, an env's later
    episodes start where its random generator has got to.

    :param agent: the agent, acting deterministically.
    :param env: from :func:`evaluation_env`.
    :param n_episodes: episodes in all.
    :param seed: the env's seed.
    :param context_keep: acts with this ``context_keep`` (cached acting, see
        :class:`~hdt_agent.rollout.RolloutContext`) instead of the agent's own.
    """
    own = agent.context_keep
    if context_keep is not None:
        agent.context_keep = check_context_keep(context_keep, agent.config.context_length)
    env.seed(seed)
    agent.reset()
    try:
        returns, lengths = evaluate_policy(agent, env, n_eval_episodes=n_episodes,
                                           return_episode_rewards=True)
    finally:
        agent.context_keep = own
        agent.reset()
    return [float(r) for r in returns], [int(n) for n in lengths]


class EvaluationLog(BaseCallback):
    """Evaluates every ``eval_freq`` gradient steps and appends the episodes to a JSONL file.

    The env is re-seeded before every evaluation, so every evaluation of every run of a seed
    plays the same start states. The file survives interruptions (unlike SB3's
    ``EvalCallback``'s ``evaluations.npz``, which a resumed run would overwrite). An agent
    that acts with averaged weights (``ema_decay``) plays the same episodes with its trained
    weights too (``returns_trained``), so one run shows what the average changes.

    :param env: the evaluation VecEnv.
    :param path: the JSONL file.
    :param eval_freq: gradient steps between evaluations.
    :param n_episodes: episodes per evaluation.
    :param seed: evaluation seed.
    :param on_record: called with each record made during training (e.g. to report it to an
        Optuna trial, which may stop the run by raising ``optuna.TrialPruned``).
    :param context_keep: the agent acts with this ``context_keep`` in evaluations (``None``:
        its own), see :func:`evaluate_agent`.
    """

    def __init__(self, env: VecEnv, path: Path, eval_freq: int, n_episodes: int,
                 seed: int, on_record: Callable[[dict[str, Any]], None] | None = None,
                 context_keep: int | None = None) -> None:
        super().__init__()
        self.env, self.path = env, path
        self.eval_freq, self.n_episodes, self.seed = eval_freq, n_episodes, seed
        self.on_record = on_record
        self.context_keep = context_keep
        self.seconds = 0.0  # spent evaluating, in all

    def evaluate(self, agent: OfflineAgent) -> dict[str, Any]:
        """Run one evaluation of ``agent`` and return its record (also appended to the file)."""
        start = time.perf_counter()
        returns, lengths = self._play(agent)
        record: dict[str, Any] = {"step": agent.num_timesteps, "returns": returns,
                                  "lengths": lengths}
        if getattr(agent, "average", None) is not None:
            agent.act_with_average = False
            try:
                record["returns_trained"], _ = self._play(agent)
            finally:
                agent.act_with_average = True
        with self.path.open("a") as file:
            file.write(json.dumps(record) + "\n")
        self.seconds += time.perf_counter() - start
        return record

    def _play(self, agent: OfflineAgent) -> tuple[list[float], list[int]]:
        return evaluate_agent(agent, self.env, self.n_episodes, self.seed, self.context_keep)

    def _on_step(self) -> bool:
        if self.num_timesteps % self.eval_freq == 0:
            record = self.evaluate(self.model)
            self.logger.record("eval/mean_reward", float(np.mean(record["returns"])))
            self.logger.record("eval/mean_ep_length", float(np.mean(record["lengths"])))
            if self.on_record is not None:
                self.on_record(record)
        return True


def read_evaluations(path: Path, up_to: int | None = None) -> list[dict[str, Any]]:
    """The records of an :class:`EvaluationLog` file, optionally only those at or before
    step ``up_to``."""
    if not path.exists():
        return []
    records = [json.loads(line) for line in path.read_text().splitlines() if line.strip()]
    return [r for r in records if up_to is None or r["step"] <= up_to]
