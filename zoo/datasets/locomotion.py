"""D4RL-style datasets rolled out from the committed behaviour policies: MuJoCo locomotion and
CartPole.

``hdt/<env>/<level>-v0`` (``hopper``, ``halfcheetah``, ``walker2d``, ``ant``, ``cartpole``;
``medium`` and ``expert``) holds ``steps`` transitions of the env collected by the policy stored
in ``zoo/policies/<env>-<level>`` (trained by ``python -m hdt_agent.zoo.behaviour``). Actions are
sampled from the policy's own distribution (its Gaussian, as D4RL sampled its SAC behaviour
policies; CartPole's categorical); episodes still running when the step budget is spent end
there, marked truncated. Sixteen envs are stepped
side by side with one batched policy call per step, so 1M transitions take minutes.

``ref_min_score`` is the mean return of uniform random actions and ``ref_max_score`` that of
the expert policy (acting as in its dataset), each over 100 episodes of the eval env (the
expert's is measured when it is stored and kept in its JSON). Without a stored expert the
dataset falls back to D4RL's reference expert return and says so in its description.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import gymnasium as gym
import minari
import numpy as np
from hdt_agent.zoo.behaviour import EVAL_SEED, load_config
from hdt_agent.zoo.datasets.recipe import DatasetRecipe, make_command
from hdt_agent.zoo.policies import POLICY_DIR, StoredPolicy, load_policy, policy_stem
from hdt_agent.zoo.policies.rollout import Episode, evaluate, random_policy, run_episodes
from hdt_agent.zoo.progress import progress
from minari.data_collector import EpisodeBuffer

__all__ = ["BEHAVIOUR_ENVS", "LOCOMOTION_DATASETS", "LOCOMOTION_ENVS", "REF_EPISODES",
           "make_locomotion_dataset", "reference_scores"]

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
    :param level: which stored policy acts (``medium`` or ``expert``), or several joined by
        ``-`` (``medium-expert``): each gives an equal share of the transitions (the first
        the remainder), one after another, as D4RL's medium-expert joins its medium and expert
        sets; part ``i``'s episodes reset from ``seed + i * PART_SEED_OFFSET``.
    :param steps: transitions to collect.
    :param seed: episode ``k`` resets with ``seed + k``; also seeds the action noise.
    :param policy_dir: folder of the stored policies.
    """
    levels = level.split("-")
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
        author="hdt-agent zoo", author_email="zoo@hdt-agent.invalid",
        code_permalink="zoo/datasets/locomotion.py",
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


def _recipe(name: str, env_id: str, level: str, steps: int) -> DatasetRecipe:
    def make(dataset_id: str, steps: int, seed: int) -> minari.MinariDataset:
        return make_locomotion_dataset(dataset_id, env_id, level, steps, seed)

    policies = " + ".join(f"zoo/policies/{name}-{part}" for part in level.split("-"))
    return DatasetRecipe(
        description=f"{env_id}, {level} SB3 behaviour policy ({policies})",
        default_steps=steps, make=make)


LOCOMOTION_DATASETS: dict[str, DatasetRecipe] = {
    f"hdt/{name}/{level}-v0": _recipe(name, env_id, level, steps * len(level.split("-")))
    for name, (env_id, steps) in BEHAVIOUR_ENVS.items()
    for level in ("medium", "expert", "medium-expert")
    # Only levels whose policies are committed: the others cannot be made.
    if all(policy_stem(env_id, part).with_suffix(".json").exists()
           for part in level.split("-"))
}
