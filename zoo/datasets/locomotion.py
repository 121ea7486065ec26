"""D4RL-style datasets rolled out from the committed behaviour policies: MuJoCo locomotion and
CartPole.

``hdt/<env>/<level>-v0`` (``hopper``, ``halfcheetah``, ``walker2d``, ``ant``, ``cartpole``;
``medium``, ``expert``, and the held-out ``medium-b``, ``medium-c`` and ``medium-d``: medium
policies of a second, third and fourth PPO run, each with another seed)
holds ``steps`` transitions of the env collected by the policy stored
in ``zoo/policies/<env>-<level>`` (trained by ``python -m hdt_agent.zoo.behaviour``). Actions are
sampled from the policy's own distribution (its Gaussian, as D4RL sampled its SAC behaviour
policies; CartPole's categorical); episodes still running when the step budget is spent end
there, marked truncated. Sixteen envs are stepped
side by side with one batched policy call per step, so 1M transitions take minutes.

``hdt/<env>/medium-replay-v0`` is D4RL's medium-replay: every transition that a behaviour PPO
run (the medium policy's config in ``configs/behaviour.yml``) stepped its training envs through
until a snapshot reached the medium return, from the first random actions on. Making it
retrains that run (``--seed`` is PPO's seed; the committed medium policies were trained with
seed 0), so ``--steps`` is the run's step budget, not the transitions it holds.

``ref_min_score`` is the mean return of uniform random actions and ``ref_max_score`` that of
the expert policy (acting as in its dataset), each over 100 episodes of the eval env (the
expert's is measured when it is stored and kept in its JSON). Without a stored expert the
dataset falls back to D4RL's reference expert return and says so in its description.
"""

from __future__ import annotations

import json
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

import gymnasium as gym
import minari
import numpy as np
from hdt_agent.zoo.behaviour import CONFIG_PATH, EVAL_SEED, load_config, train
from hdt_agent.zoo.datasets.recipe import AUTHOR, DatasetRecipe, make_command, record_command
from hdt_agent.zoo.policies import POLICY_DIR, StoredPolicy, load_policy, policy_stem
from hdt_agent.zoo.policies.rollout import Episode, evaluate, random_policy, run_episodes
from hdt_agent.zoo.progress import progress
from minari.data_collector import EpisodeBuffer

__all__ = ["BEHAVIOUR_ENVS", "DATASET_LEVELS", "HELD_OUT_LEVELS", "JOINED_LEVELS",
           "LOCOMOTION_DATASETS", "LOCOMOTION_ENVS", "REF_EPISODES", "RolloutRecorder",
           "make_locomotion_dataset", "make_replay_dataset", "policy_levels", "reference_scores"]

LOCOMOTION_ENVS = {"hopper": "Hopper-v5", "halfcheetah": "HalfCheetah-v5",
                   "walker2d": "Walker2d-v5", "ant": "Ant-v5"}
# Every env with behaviour policies, and the transitions its datasets hold by default.
BEHAVIOUR_ENVS = {**{name: (env_id, 1_000_000) for name, env_id in LOCOMOTION_ENVS.items()},
                  "cartpole": ("CartPole-v1", 100_000)}
REF_EPISODES = 100


def _sampling(policy: StoredPolicy) -> Callable[[np.ndarray], np.ndarray]:
    return lambda obs: policy(obs, deterministic=False)


def reference_scores(env_id: str, seed: int = 0,
                     policy_dir: Path | str = POLICY_DIR) -> tuple[float, float, str]:
    """``(ref_min_score, ref_max_score, where the max comes from)`` for ``env_id``.

    :param env_id: Gymnasium id.
    :param seed: seed of the random policy and of a freshly measured expert's noise.
    :param policy_dir: folder of the stored policies.
    """
    action_space = gym.make(env_id).action_space
    ref_min = float(evaluate(random_policy(action_space, seed), env_id, REF_EPISODES,
                             seed=EVAL_SEED).mean())
    try:
        expert = load_policy(env_id, "expert", seed=seed, directory=policy_dir)
    except FileNotFoundError:
        d4rl = float(load_config(env_id)["d4rl_expert_return"])
        return ref_min, d4rl, f"D4RL's reference expert return {d4rl:g} (no zoo expert yet)"
    evaluation = expert.spec.get("evaluation", {})
    if evaluation.get("episodes", 0) >= REF_EPISODES and evaluation.get("env_id") == env_id:
        ref_max = float(evaluation["mean_return"])
    else:
        ref_max = float(evaluate(_sampling(expert), env_id, REF_EPISODES, seed=EVAL_SEED).mean())
    return ref_min, ref_max, f"the zoo's expert policy ({REF_EPISODES} episodes)"


def _buffer(index: int, episode: Episode) -> EpisodeBuffer:
    return EpisodeBuffer(id=index, seed=episode.seed,
                         observations=np.stack(episode.observations),
                         actions=np.stack(episode.actions), rewards=episode.rewards,
                         terminations=episode.terminations, truncations=episode.truncations,
                         infos={})


# Episode k of a mixed dataset's part i resets with seed + i * PART_SEED_OFFSET + k.
PART_SEED_OFFSET = 100_000
# The levels whose data joins several stored policies' roll-outs, one after another; any other
# level is one stored policy's (``medium-b``, ``-c``, ``-d``: medium policies trained with other
# seeds, data that no entry was tuned on).
JOINED_LEVELS = {"medium-expert": ("medium", "expert")}
HELD_OUT_LEVELS = ("medium-b", "medium-c", "medium-d")
DATASET_LEVELS = ("medium", "expert", "medium-expert", *HELD_OUT_LEVELS)


def policy_levels(level: str) -> tuple[str, ...]:
    """The stored policies whose roll-outs make a ``level`` dataset, in order."""
    return JOINED_LEVELS.get(level, (level,))


def _behaviour(env_id: str, level: str, policy: StoredPolicy) -> str:
    """One phrase naming the policy that acted and how good it is."""
    spec = policy.spec
    returns = spec.get("evaluation", {})
    return (f"{spec['algorithm']} policy {policy_stem(env_id, level).name} "
            f"({spec['architecture']['hidden']} {spec['architecture']['activation']}, "
            f"{spec['timesteps']:,} training steps, seed {spec['training']['seed']}, "
            f"return {returns.get('mean_return', float('nan')):.1f} over "
            f"{returns.get('episodes', 0)} episodes)")


def make_locomotion_dataset(dataset_id: str, env_id: str, level: str, steps: int, seed: int,
                            policy_dir: Path | str = POLICY_DIR) -> minari.MinariDataset:
    """Roll out the stored ``level`` policy for ``steps`` transitions into a Minari dataset.

    :param dataset_id: the id to write under the current Minari root.
    :param env_id: Gymnasium id of the env (MuJoCo's v5, CartPole-v1).
    :param level: which stored policy acts (``medium``, ``expert``, ``medium-b``, ...), or a level
        of :data:`JOINED_LEVELS` (``medium-expert``): each of its policies gives an equal share
        of the transitions (the first the remainder), one after another, as D4RL's
        medium-expert joins its medium and expert sets; part ``i``'s episodes reset from
        ``seed + i * PART_SEED_OFFSET``.
    :param steps: transitions to collect.
    :param seed: episode ``k`` resets with ``seed + k``; also seeds the action noise.
    :param policy_dir: folder of the stored policies.
    """
    levels = policy_levels(level)
    shares = [steps // len(levels)] * len(levels)
    shares[0] += steps - sum(shares)
    episodes: list[Episode] = []
    behaviours, stems, returns = [], [], []
    for part, (name, share) in enumerate(zip(levels, shares, strict=True)):
        policy = load_policy(env_id, name, seed=seed + part, directory=policy_dir)
        with progress(total=share, desc=f"{env_id} {name}", unit="step") as bar:
            episodes += run_episodes(_sampling(policy), env_id, seed + part * PART_SEED_OFFSET,
                                     max_steps=share, on_step=bar.update)
        behaviours.append(f"{share:,} transitions of the behaviour "
                          f"{_behaviour(env_id, name, policy)}")
        stems.append(f"zoo/policies/{policy_stem(env_id, name).name}")
        returns.append(policy.spec.get("evaluation", {}).get("mean_return"))
    ref_min, ref_max, ref_source = reference_scores(env_id, seed, policy_dir)
    command = make_command(dataset_id, steps, seed)
    spec = policy.spec
    distribution = ("categorical" if spec["architecture"]["kind"] == "categorical"
                    else "Gaussian (as D4RL's SAC policies)")
    dataset = minari.create_dataset_from_buffers(
        dataset_id, [_buffer(i, e) for i, e in enumerate(episodes)],
        env=env_id, eval_env=env_id,
        algorithm_name=f"SB3 {spec['algorithm']} behaviour policy, actions sampled from it",
        code_permalink="zoo/datasets/locomotion.py", **AUTHOR,
        ref_min_score=ref_min, ref_max_score=ref_max,
        description=(f"{env_id} {level}: {', then '.join(behaviours)}, "
                     f"actions sampled from its {distribution}; episodes "
                     "running at the step budget are truncated. ref_min_score: uniform random "
                     f"actions ({REF_EPISODES} episodes); ref_max_score: {ref_source}. "
                     f"Made by: {command} (seed {seed})."),
        data_format="hdf5",
    )
    # The same keys as the other zoo datasets, plus the policy files that acted.
    dataset.storage.update_metadata({
        "zoo_command": command, "zoo_seed": seed,
        "zoo_behaviour_policy": " + ".join(stems),
        "zoo_behaviour_return": returns[0] if len(returns) == 1 else returns})
    return dataset


class RolloutRecorder(gym.Wrapper):
    """Keeps every transition its env steps through, as Minari episode buffers appended to
    ``episodes`` (shared by the recorders of a VecEnv's envs) in the order they end.

    :param env: the env to record (SB3 resets it itself when an episode ends).
    :param episodes: where finished episodes go.
    """

    def __init__(self, env: gym.Env, episodes: list[EpisodeBuffer]) -> None:
        super().__init__(env)
        self.episodes = episodes
        self._running: Episode | None = None

    def reset(self, **kwargs: Any) -> tuple[Any, dict[str, Any]]:
        self.end_episode()
        obs, info = self.env.reset(**kwargs)
        self._running = Episode(index=-1, seed=kwargs.get("seed"), observations=[obs])
        return obs, info

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        obs, reward, terminated, truncated, info = self.env.step(action)
        if self._running is not None:
            running = self._running
            running.observations.append(obs)
            running.actions.append(np.asarray(action))
            running.rewards.append(float(reward))
            running.terminations.append(bool(terminated))
            running.truncations.append(bool(truncated))
        return obs, reward, terminated, truncated, info

    def end_episode(self) -> None:
        """Store the running episode, marked truncated if it has not ended (training stopped
        inside it); one without transitions is dropped."""
        running, self._running = self._running, None
        if running is None or not running.length:
            return
        if not (running.terminations[-1] or running.truncations[-1]):
            running.truncations[-1] = True
        self.episodes.append(_buffer(len(self.episodes), running))


def make_replay_dataset(dataset_id: str, env_id: str, steps: int, seed: int,
                        config_path: Path | str = CONFIG_PATH,
                        policy_dir: Path | str = POLICY_DIR) -> minari.MinariDataset:
    """D4RL's medium-replay: train a behaviour PPO run to the medium return (at most ``steps``
    env steps) and store every transition its training envs stepped through.

    :param dataset_id: the id to write under the current Minari root.
    :param env_id: Gymnasium id with an entry in ``configs/behaviour.yml``.
    :param steps: the run's step budget (it stops at the first snapshot at the medium return).
    :param seed: PPO's seed (the committed medium policies': 0).
    :param config_path: the behaviour config.
    :param policy_dir: folder of the stored policies (the reference scores' expert).
    """
    episodes: list[EpisodeBuffer] = []
    recorders: list[RolloutRecorder] = []

    def record(env: gym.Env) -> gym.Env:
        recorders.append(RolloutRecorder(env, episodes))
        return recorders[-1]

    command = make_command(dataset_id, steps, seed)
    with tempfile.TemporaryDirectory() as scratch:
        published = train(env_id, "medium", out_dir=scratch, run_dir=Path(scratch) / "run",
                          timesteps=steps, seed=seed, env_wrapper=record, command=command,
                          config_path=config_path)
        medium = json.loads(published["medium"].read_text())
    evaluation, stopped = medium["evaluation"], medium["timesteps"]
    for recorder in recorders:
        recorder.end_episode()
    ref_min, ref_max, ref_source = reference_scores(env_id, seed, policy_dir)
    returns = [float(np.sum(e.rewards)) for e in episodes]
    dataset = minari.create_dataset_from_buffers(
        dataset_id, episodes, env=env_id, eval_env=env_id,
        algorithm_name="SB3 PPO's training roll-outs up to the medium return",
        code_permalink="zoo/datasets/locomotion.py", **AUTHOR,
        ref_min_score=ref_min, ref_max_score=ref_max,
        description=(f"{env_id} medium-replay: the {sum(len(e.rewards) for e in episodes):,} "
                     f"transitions a behaviour PPO run (configs/behaviour.yml, seed {seed}) "
                     f"stepped its training envs through until a snapshot reached the medium "
                     f"return {load_config(env_id, config_path)['medium_return']:g} "
                     f"(or its {steps:,}-step budget ran out), as D4RL's medium-replay holds its "
                     f"SAC run's replay buffer; its medium snapshot, at {stopped:,} steps, "
                     f"returned {evaluation['mean_return']:.1f} over {evaluation['episodes']} "
                     f"episodes. Episodes running when training "
                     f"stopped are truncated. ref_min_score: uniform random actions "
                     f"({REF_EPISODES} episodes); ref_max_score: {ref_source}. "
                     f"Made by: {command} (seed {seed})."),
        data_format="hdf5",
    )
    dataset.storage.update_metadata({"zoo_behaviour_return": evaluation["mean_return"],
                                     "zoo_replay_mean_return": float(np.mean(returns))})
    return record_command(dataset, dataset_id, steps, seed)


def _recipe(name: str, env_id: str, level: str, steps: int) -> DatasetRecipe:
    def make(dataset_id: str, steps: int, seed: int) -> minari.MinariDataset:
        return make_locomotion_dataset(dataset_id, env_id, level, steps, seed)

    policies = " + ".join(f"zoo/policies/{name}-{part}" for part in policy_levels(level))
    return DatasetRecipe(
        description=f"{env_id}, {level} SB3 behaviour policy ({policies})",
        default_steps=steps, make=make)


LOCOMOTION_DATASETS: dict[str, DatasetRecipe] = {
    f"hdt/{name}/{level}-v0": _recipe(name, env_id, level, steps * len(policy_levels(level)))
    for name, (env_id, steps) in BEHAVIOUR_ENVS.items()
    for level in DATASET_LEVELS
    # Only levels whose policies are committed: the others cannot be made.
    if all(policy_stem(env_id, part).with_suffix(".json").exists()
           for part in policy_levels(level))
}


def _replay_recipe(env_id: str) -> DatasetRecipe:
    budget = int(load_config(env_id)["timesteps"])

    def make(dataset_id: str, steps: int, seed: int) -> minari.MinariDataset:
        return make_replay_dataset(dataset_id, env_id, steps, seed)

    return DatasetRecipe(
        description=f"{env_id}, the behaviour PPO's training roll-outs up to the medium "
                    f"return (retrained; --steps: its budget, {budget:,})",
        default_steps=budget, make=make)


LOCOMOTION_DATASETS.update({f"hdt/{name}/medium-replay-v0": _replay_recipe(env_id)
                            for name, env_id in LOCOMOTION_ENVS.items()})
