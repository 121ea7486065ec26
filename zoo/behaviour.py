"""Train the behaviour policies (MuJoCo locomotion, CartPole) with SB3 and store them as small
weight files.

``python -m hdt_agent.zoo.behaviour train Hopper-v5 --level medium`` trains the algorithm that
``configs/behaviour.yml`` names for the env. Every ``eval_freq`` steps the actor is written as
a snapshot (the stored-policy format of :mod:`hdt_agent.zoo.policies`, a few hundred kB at
most) under
the run folder and evaluated on ``eval_episodes`` episodes, acting as the datasets will
(sampling from the policy's distribution). At the end the chosen snapshots are evaluated on
``final_eval_episodes`` episodes and copied to ``zoo/policies/``:

- ``medium``: the snapshot whose return is nearest the config's ``medium_return`` (the HDT
  paper's average return of D4RL's medium data). With ``--level medium`` the run stops at
  the first snapshot that reaches that return.
- ``expert``: the run's best snapshot, after the full budget; the same run also provides the
  medium snapshot (the one a medium run with the same seed stops at), when it came within a
  factor 1.5 of the medium return and no medium policy is stored yet (a stored one is kept).
"""

from __future__ import annotations

import argparse
import json
import shlex
import shutil
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import gymnasium as gym
import stable_baselines3
import torch
import yaml
from hdt_agent.zoo.policies import ACTIVATIONS, POLICY_DIR, StoredPolicy, export_policy, policy_stem
from hdt_agent.zoo.policies.rollout import evaluate
from stable_baselines3 import A2C, PPO, SAC
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.logger import configure
from stable_baselines3.common.utils import LinearSchedule
from stable_baselines3.common.vec_env import VecNormalize

__all__ = ["CONFIG_PATH", "EVAL_SEED", "LEVELS", "SnapshotCallback", "load_config", "main",
           "make_model", "train"]

CONFIG_PATH = Path(__file__).parent / "configs" / "behaviour.yml"
LEVELS = ("medium", "expert")
ALGORITHMS: dict[str, type[BaseAlgorithm]] = {"PPO": PPO, "SAC": SAC, "A2C": A2C}
# Evaluation episodes reset from this seed on, away from the seeds datasets start from.
EVAL_SEED = 1_000_000
# An expert run exports its nearest snapshot as `medium` only if it is this close (ratio).
MEDIUM_TOLERANCE = 1.5


def load_config(env_id: str, path: Path | str = CONFIG_PATH) -> dict[str, Any]:
    """The ``default`` block of the YAML file updated with ``env_id``'s entry.

    :param env_id: a Gymnasium id with an entry in the file.
    :param path: the YAML file (read with ``yaml.safe_load``).
    """
    table = yaml.safe_load(Path(path).read_text()) or {}
    if env_id not in table:
        known = sorted(k for k in table if k != "default")
        raise KeyError(f"no behaviour config for {env_id!r} in {path}; known: {known}")
    return {**table.get("default", {}), **table[env_id]}


def _schedule(value: Any) -> Any:
    """rl-zoo3's ``"lin_X"`` (linear from X to 0 over the run) as SB3's schedule; any other
    value as it is."""
    if isinstance(value, str) and value.startswith("lin_"):
        return LinearSchedule(float(value.removeprefix("lin_")), 0.0, 1.0)
    return value


def make_model(env_id: str, config: dict[str, Any],
               env_wrapper: Callable[[gym.Env], gym.Env] | None = None,
               ) -> tuple[BaseAlgorithm, VecNormalize | None]:
    """Build the SB3 model and its (normalised) training VecEnv from a config.

    :param env_id: Gymnasium id.
    :param config: as returned by :func:`load_config`.
    :param env_wrapper: wraps each training env (inside the normaliser), e.g. a recorder of
        the roll-outs.
    """
    hyperparams = {k: _schedule(v) for k, v in (config.get("hyperparams") or {}).items()}
    policy_kwargs = dict(hyperparams.pop("policy_kwargs", None) or {})
    if "activation_fn" in policy_kwargs:
        policy_kwargs["activation_fn"] = ACTIVATIONS[policy_kwargs["activation_fn"]]
    seed = int(config["seed"])
    venv = make_vec_env(env_id, n_envs=int(config.get("n_envs", 1)), seed=seed,
                        wrapper_class=env_wrapper)
    normalizer = None
    if config.get("normalize"):
        normalizer = venv = VecNormalize(venv, gamma=hyperparams.get("gamma", 0.99),
                                         **config["normalize"])
    algorithm = ALGORITHMS[config["algo"]]
    model = algorithm("MlpPolicy", venv, seed=seed, policy_kwargs=policy_kwargs, verbose=0,
                      **hyperparams)
    return model, normalizer


class SnapshotCallback(BaseCallback):
    """Write and evaluate a snapshot of the actor every ``eval_freq`` steps.

    :param env_id: the env (a fresh copy is used for evaluation).
    :param run_dir: snapshots go to ``run_dir/snapshots/<steps>.{json,safetensors}``.
    :param eval_freq: env steps between snapshots.
    :param eval_episodes: episodes per snapshot evaluation (stochastic actions).
    :param info: fields written into every snapshot's JSON (config, seed, command).
    :param vec_normalize: the training env's normaliser, whose statistics each snapshot keeps.
    :param stop_return: stop training once a snapshot's mean return reaches this.
    :param max_seconds: stop training after this much wall time.
    """

    def __init__(self, env_id: str, run_dir: Path, eval_freq: int, eval_episodes: int,
                 info: dict[str, Any], vec_normalize: VecNormalize | None = None,
                 stop_return: float | None = None, max_seconds: float | None = None) -> None:
        super().__init__()
        self.env_id, self.run_dir = env_id, Path(run_dir)
        self.eval_freq, self.eval_episodes = eval_freq, eval_episodes
        self.info, self.vec_normalize = info, vec_normalize
        self.stop_return, self.max_seconds = stop_return, max_seconds
        self.snapshots: list[dict[str, Any]] = []
        self.last_snapshot = 0
        self.start = time.monotonic()

    def _snapshot(self) -> dict[str, Any]:
        elapsed = time.monotonic() - self.start
        stem = self.run_dir / "snapshots" / f"{self.num_timesteps:08d}"
        export_policy(self.model, stem, self.env_id, self.vec_normalize,
                      info={**self.info, "timesteps": self.num_timesteps,
                            "train_seconds": round(elapsed, 1)})
        policy = StoredPolicy.load(stem, seed=0)
        returns = evaluate(lambda obs: policy(obs, deterministic=False), self.env_id,
                           self.eval_episodes, seed=EVAL_SEED)
        record = {"timesteps": self.num_timesteps, "stem": str(stem),
                  "mean_return": float(returns.mean()), "std_return": float(returns.std()),
                  "train_seconds": round(elapsed, 1)}
        self.snapshots.append(record)
        self.last_snapshot = self.num_timesteps
        print(f"{self.num_timesteps:>9,} steps  {elapsed:7.0f} s  "
              f"{self.num_timesteps / max(elapsed, 1e-9):6.0f} steps/s  "
              f"return {record['mean_return']:8.1f} ± {record['std_return']:6.1f}", flush=True)
        return record

    def _on_step(self) -> bool:
        if self.num_timesteps - self.last_snapshot < self.eval_freq:
            return True
        record = self._snapshot()
        if self.stop_return is not None and record["mean_return"] >= self.stop_return:
            print(f"reached {self.stop_return:.0f}: stopping", flush=True)
            return False
        if self.max_seconds is not None and record["train_seconds"] >= self.max_seconds:
            print("time budget spent: stopping", flush=True)
            return False
        return True

    def _on_training_end(self) -> None:
        if self.num_timesteps > self.last_snapshot:
            self._snapshot()


def _publish(snapshot: dict[str, Any], level: str, out_dir: Path, env_id: str,
             episodes: int) -> Path:
    """Evaluate a snapshot on ``episodes`` episodes and copy it to ``out_dir`` as ``level``."""
    source = Path(snapshot["stem"])
    policy = StoredPolicy.load(source, seed=0)
    stochastic = evaluate(lambda obs: policy(obs, deterministic=False), env_id, episodes,
                          seed=EVAL_SEED)
    deterministic = evaluate(policy, env_id, episodes, seed=EVAL_SEED)
    stem = policy_stem(env_id, level, out_dir)
    stem.parent.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(source.with_suffix(".safetensors"), stem.with_suffix(".safetensors"))
    spec = json.loads(source.with_suffix(".json").read_text())
    spec["level"] = level
    spec["evaluation"] = {
        "episodes": episodes, "seed": EVAL_SEED, "env_id": env_id,
        "mean_return": float(stochastic.mean()), "std_return": float(stochastic.std()),
        "actions": "sampled from the policy's distribution, as the datasets are",
        "deterministic_mean_return": float(deterministic.mean()),
        "deterministic_std_return": float(deterministic.std()),
    }
    path = stem.with_suffix(".json")
    path.write_text(json.dumps(spec, indent=1) + "\n")
    print(f"{level}: {snapshot['timesteps']:,} steps, return {stochastic.mean():.1f} ± "
          f"{stochastic.std():.1f} (deterministic {deterministic.mean():.1f}) -> {path}",
          flush=True)
    return path


def train(env_id: str, level: str = "medium", config_path: Path | str = CONFIG_PATH,
          out_dir: Path | str = POLICY_DIR, run_dir: Path | str | None = None,
          timesteps: int | None = None, max_minutes: float | None = None,
          command: str | None = None, seed: int | None = None,
          env_wrapper: Callable[[gym.Env], gym.Env] | None = None,
          suffix: str | None = None) -> dict[str, Path]:
    """Train a behaviour policy for ``env_id`` and store it; return ``{level: json path}``.

    :param env_id: Gymnasium id with an entry in the config.
    :param level: ``"medium"`` (stop at the config's ``medium_return``) or ``"expert"``
        (the full budget; also stores the run's medium snapshot when there is one and no
        medium policy is stored in ``out_dir`` yet).
    :param config_path: the YAML config.
    :param out_dir: where the chosen policies are written.
    :param run_dir: snapshots folder (default ``logs/behaviour/<env>-<level>-seed<seed>``).
    :param timesteps: override the config's step budget.
    :param max_minutes: stop training after this much wall time.
    :param command: the command line recorded in the policy files.
    :param seed: override the config's seed (PPO's and its envs').
    :param env_wrapper: wraps each training env (see :func:`make_model`).
    :param suffix: stores the policies as ``<env>-<level>-<suffix>`` (``b``: a second,
        independent medium policy, trained with another ``seed``).
    """
    if level not in LEVELS:
        raise ValueError(f"level must be one of {LEVELS}, not {level!r}")
    if suffix is not None and not suffix.isalnum():
        raise ValueError(f"suffix must be letters and digits, not {suffix!r}")
    # Small MLPs train fastest on one thread, and the machine's cores are shared.
    torch.set_num_threads(1)
    config = load_config(env_id, config_path)
    if seed is not None:
        config["seed"] = seed
    steps = int(timesteps or config["timesteps"])
    medium_return = float(config["medium_return"])
    run_dir = Path(run_dir or f"logs/behaviour/{env_id}-{level}-seed{config['seed']}")
    if run_dir.exists():
        shutil.rmtree(run_dir / "snapshots", ignore_errors=True)
    model, normalizer = make_model(env_id, config, env_wrapper)
    info = {"training": {"command": command, "seed": int(config["seed"]),
                         "timesteps_budget": steps, "config": config,
                         "stable_baselines3": stable_baselines3.__version__}}
    callback = SnapshotCallback(
        env_id, run_dir, int(config["eval_freq"]), int(config["eval_episodes"]), info,
        vec_normalize=normalizer, stop_return=medium_return if level == "medium" else None,
        max_seconds=None if max_minutes is None else 60 * max_minutes)
    print(f"training {config['algo']} on {env_id} for up to {steps:,} steps "
          f"(medium return {medium_return:.0f}); snapshots in {run_dir}", flush=True)
    # The run's losses beside its snapshots (SB3's default would be a folder in the temp root).
    model.set_logger(configure(str(run_dir), ["csv"]))
    model.learn(steps, callback=callback)

    snapshots = callback.snapshots
    episodes = int(config["final_eval_episodes"])

    def stored(name: str) -> str:
        return name if suffix is None else f"{name}-{suffix}"

    # The medium candidates are the snapshots up to the first that reaches the medium return,
    # as a medium run stops there: an expert run with the same seed stores the same medium.
    reached = [i for i, s in enumerate(snapshots) if s["mean_return"] >= medium_return]
    candidates = snapshots[:reached[0] + 1] if reached else snapshots
    nearest = min(candidates, key=lambda s: abs(s["mean_return"] - medium_return))
    published = {}
    ratio = max(nearest["mean_return"], 1e-9) / medium_return
    medium_json = policy_stem(env_id, stored("medium"), Path(out_dir)).with_suffix(".json")
    if level == "expert" and medium_json.exists():
        # The stored medium policy is what the medium datasets' recipes name: an expert run
        # must not change it behind their back (retrain it with --level medium).
        print(f"kept the stored medium policy {medium_json}", flush=True)
    elif level == "medium" or 1 / MEDIUM_TOLERANCE <= ratio <= MEDIUM_TOLERANCE:
        published["medium"] = _publish(nearest, stored("medium"), Path(out_dir), env_id,
                                       episodes)
    else:
        print(f"no snapshot near the medium return (nearest {nearest['mean_return']:.0f}); "
              "medium not stored", flush=True)
    if level == "expert":
        best = max(snapshots, key=lambda s: s["mean_return"])
        published["expert"] = _publish(best, stored("expert"), Path(out_dir), env_id, episodes)
    (run_dir / "snapshots.json").write_text(json.dumps(snapshots, indent=1) + "\n")
    return published


def main(argv: list[str] | None = None) -> None:
    """Entry point of ``python -m hdt_agent.zoo.behaviour``."""
    parser = argparse.ArgumentParser(prog="python -m hdt_agent.zoo.behaviour", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    commands = parser.add_subparsers(dest="command", required=True)
    run = commands.add_parser("train", help="train and store a behaviour policy")
    run.add_argument("env_id", help="e.g. Hopper-v5 (an entry of configs/behaviour.yml)")
    run.add_argument("--level", choices=LEVELS, default="medium")
    run.add_argument("--config", default=str(CONFIG_PATH))
    run.add_argument("--out", default=str(POLICY_DIR), help="where policies are stored")
    run.add_argument("--run-dir", default=None, help="snapshots folder")
    run.add_argument("--timesteps", type=int, default=None, help="override the config's")
    run.add_argument("--max-minutes", type=float, default=None, help="wall-time budget")
    run.add_argument("--seed", type=int, default=None, help="override the config's seed")
    run.add_argument("--suffix", default=None,
                     help="store as <env>-<level>-<suffix> (e.g. b: a second medium policy)")
    args = parser.parse_args(argv)
    command = " ".join(shlex.quote(a) for a in
                       ["python", "-m", "hdt_agent.zoo.behaviour", *(sys.argv[1:] if argv is None
                                                           else argv)])
    train(args.env_id, args.level, args.config, args.out, args.run_dir, args.timesteps,
          args.max_minutes, command=command, seed=args.seed, suffix=args.suffix)


if __name__ == "__main__":
    main()
