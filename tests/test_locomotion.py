"""Stored behaviour policies, the behaviour trainer and the locomotion dataset makers."""

import json

import gymnasium as gym
import minari
import numpy as np
import pytest
import torch
import yaml
from hdt_agent.zoo import behaviour
from hdt_agent.zoo.behaviour import train
from hdt_agent.zoo.datasets import make_dataset
from hdt_agent.zoo.datasets.locomotion import HELD_OUT_LEVELS, LOCOMOTION_DATASETS
from hdt_agent.zoo.policies import StoredPolicy, export_policy, policy_stem
from hdt_agent.zoo.policies.rollout import run_episodes
from stable_baselines3 import PPO, SAC
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.logger import Logger
from stable_baselines3.common.vec_env import VecNormalize


def _observations(env_id: str, n: int = 64) -> np.ndarray:
    env = gym.make(env_id)
    env.action_space.seed(0)
    obs, _ = env.reset(seed=0)
    batch = []
    for _ in range(n):
        batch.append(obs)
        obs, _, terminated, truncated, _ = env.step(env.action_space.sample())
        if terminated or truncated:
            obs, _ = env.reset()
    return np.stack(batch)


@pytest.mark.parametrize("algorithm", ["PPO", "SAC"])
def test_stored_policy_acts_as_sb3(tmp_path, algorithm):
    venv = make_vec_env("Pendulum-v1", n_envs=1, seed=0)
    if algorithm == "PPO":
        venv = VecNormalize(venv)
        model = PPO("MlpPolicy", venv, n_steps=64, batch_size=32, n_epochs=2, seed=0,
                    policy_kwargs={"net_arch": [32, 32], "activation_fn": torch.nn.ReLU})
    else:
        model = SAC("MlpPolicy", venv, learning_starts=50, batch_size=32, seed=0,
                    policy_kwargs={"net_arch": [32, 32]})
    model.set_logger(Logger(None, []))  # SB3's default logger leaves a folder in the temp root
    model.learn(192)
    export_policy(model, tmp_path / "pendulum", "Pendulum-v1",
                  venv if algorithm == "PPO" else None)
    stored = StoredPolicy.load(tmp_path / "pendulum", seed=0)

    obs = _observations("Pendulum-v1")
    seen = venv.normalize_obs(obs) if algorithm == "PPO" else obs
    expected, _ = model.predict(seen, deterministic=True)
    np.testing.assert_allclose(stored(obs), expected, rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(stored(obs[0]), expected[0], rtol=1e-5, atol=1e-6)
    sampled = stored(obs, deterministic=False)
    assert sampled.shape == expected.shape and not np.allclose(sampled, expected)
    assert np.all(np.abs(sampled) <= 2.0)


def test_stored_categorical_policy_acts_and_samples_as_sb3(tmp_path):
    venv = make_vec_env("CartPole-v1", n_envs=2, seed=0)
    model = PPO("MlpPolicy", venv, n_steps=64, batch_size=64, n_epochs=2, seed=0,
                policy_kwargs={"net_arch": [16, 16]})
    model.set_logger(Logger(None, []))  # SB3's default logger leaves a folder in the temp root
    model.learn(256)
    with torch.no_grad():  # a policy this young is near even: make it prefer action 1
        model.policy.action_net.bias += torch.tensor([0.0, 1.0])
    export_policy(model, tmp_path / "cartpole", "CartPole-v1")
    stored = StoredPolicy.load(tmp_path / "cartpole", seed=0)
    assert stored.spec["architecture"]["kind"] == "categorical"

    obs = _observations("CartPole-v1")
    expected, _ = model.predict(obs, deterministic=True)
    np.testing.assert_array_equal(stored(obs), expected)
    assert stored(obs[0]) == expected[0] and stored(obs).dtype == np.int64
    # Sampling: each action as often as SB3's categorical gives it, on the observation whose
    # actions are the least even.
    with torch.no_grad():
        distribution = model.policy.get_distribution(model.policy.obs_to_tensor(obs)[0])
    probabilities = distribution.distribution.probs[:, 1].numpy()
    row = int(np.argmax(np.abs(probabilities - 0.5)))
    assert abs(probabilities[row] - 0.5) > 0.05
    draws = stored(np.repeat(obs[row:row + 1], 20_000, axis=0), deterministic=False)
    assert abs(draws.mean() - probabilities[row]) < 0.01


def test_run_episodes_exact_budget_and_seeds():
    def zero(obs):
        return np.zeros((len(obs), 3), dtype=np.float32)

    episodes = run_episodes(zero, "Hopper-v5", seed=5, max_steps=333, n_envs=4)
    assert sum(e.length for e in episodes) == 333
    assert [e.seed for e in episodes] == [5 + e.index for e in episodes]
    for e in episodes:
        assert len(e.observations) == e.length + 1
        assert e.terminations[-1] or e.truncations[-1]
    whole = run_episodes(zero, "Hopper-v5", seed=5, n_episodes=3, n_envs=2)
    assert [e.index for e in whole] == [0, 1, 2]


def _tiny_behaviour_config(tmp_path, timesteps):
    """The behaviour config with a PPO run of ``timesteps`` steps, a snapshot every 512."""
    config = yaml.safe_load(open("zoo/configs/behaviour.yml"))
    config["default"].update(timesteps=timesteps, n_envs=2, eval_freq=512, eval_episodes=2,
                             final_eval_episodes=2, hyperparams={"n_steps": 256,
                                                                 "batch_size": 64})
    path = tmp_path / "behaviour.yml"
    path.write_text(yaml.safe_dump(config))
    return path


@pytest.mark.parametrize("suffix, seed", [(None, None), ("b", 3)])
def test_train_stores_snapshot_policies(tmp_path, suffix, seed):
    path = _tiny_behaviour_config(tmp_path, timesteps=1024)
    published = train("Hopper-v5", "expert", path, tmp_path / "policies", tmp_path / "run",
                      command="pytest", seed=seed, suffix=suffix)
    assert set(published) == {"expert"}  # an untrained Hopper is nowhere near medium
    level = "expert" if suffix is None else "expert-b"  # a second policy beside the first
    assert published["expert"] == policy_stem("Hopper-v5", level, tmp_path / "policies"
                                              ).with_suffix(".json")
    spec = json.loads(published["expert"].read_text())
    assert spec["env_id"] == "Hopper-v5" and spec["algorithm"] == "PPO"
    assert spec["training"]["command"] == "pytest" and spec["evaluation"]["episodes"] == 2
    assert spec["training"]["seed"] == (0 if seed is None else seed) and spec["level"] == level
    assert len(json.loads((tmp_path / "run" / "snapshots.json").read_text())) == 2
    policy = StoredPolicy.load(policy_stem("Hopper-v5", level, tmp_path / "policies"))
    assert policy(np.zeros(11)).shape == (3,)


def test_an_expert_run_keeps_the_stored_medium_policy(tmp_path, monkeypatch):
    # Any snapshot counts as near the medium return, so only the stored file stops the export.
    monkeypatch.setattr(behaviour, "MEDIUM_TOLERANCE", float("inf"))
    path = _tiny_behaviour_config(tmp_path, timesteps=512)
    medium = policy_stem("Hopper-v5", "medium", tmp_path / "policies").with_suffix(".json")
    medium.parent.mkdir(parents=True)
    medium.write_text('{"level": "medium", "committed": true}')
    published = train("Hopper-v5", "expert", path, tmp_path / "policies", tmp_path / "run")
    assert set(published) == {"expert"}
    assert json.loads(medium.read_text()) == {"level": "medium", "committed": True}
    medium.unlink()
    published = train("Hopper-v5", "expert", path, tmp_path / "policies", tmp_path / "run")
    assert set(published) == {"medium", "expert"}  # with none stored, the run provides it


def test_committed_policies_are_small():
    stems = [policy_stem(env, level) for env in ("Hopper-v5", "HalfCheetah-v5", "Walker2d-v5",
                                                 "Ant-v5")
             for level in ("medium", *HELD_OUT_LEVELS, "expert")]
    present = [s for s in stems if s.with_suffix(".json").exists()]
    assert present, "no behaviour policy committed"
    for stem in present:
        assert stem.with_suffix(".safetensors").stat().st_size < 1_000_000
        spec = json.loads(stem.with_suffix(".json").read_text())
        assert spec["evaluation"]["episodes"] >= 100 and "mean_return" in spec["evaluation"]


def test_a_committed_medium_policy_is_below_its_expert():
    # Otherwise the expert's return, the datasets' ref_max_score, would normalise the medium
    # data above 1 (a remade medium Walker2d once beat the committed Walker2d expert).
    for env in ("Hopper-v5", "HalfCheetah-v5", "Walker2d-v5", "Ant-v5"):
        for medium_level in ("medium", *HELD_OUT_LEVELS):
            paths = [policy_stem(env, level).with_suffix(".json")
                     for level in (medium_level, "expert")]
            if all(path.exists() for path in paths):
                medium, expert = (json.loads(p.read_text())["evaluation"]["mean_return"]
                                  for p in paths)
                assert medium < expert, (env, medium_level)


def test_hopper_medium_dataset_tiny():
    dataset_id = "hdt/hopper/medium-v0"
    assert dataset_id in LOCOMOTION_DATASETS
    make_dataset(dataset_id, steps=500, seed=0)
    dataset = minari.load_dataset(dataset_id)
    assert dataset.total_steps == 500
    env = dataset.recover_environment(eval_env=True)
    assert env.spec.id == "Hopper-v5"
    assert dataset.observation_space == env.observation_space
    assert dataset.action_space == env.action_space
    episode = next(dataset.iterate_episodes())
    assert episode.observations.shape[1:] == (11,) and episode.actions.shape[1:] == (3,)
    env.reset(seed=0)
    env.step(episode.actions[0])
    meta = dataset.storage.metadata
    assert meta["ref_min_score"] < meta["ref_max_score"]
    command = "python -m hdt_agent.zoo datasets make hdt/hopper/medium-v0 --steps 500 --seed 0"
    assert meta["zoo_command"] == command and command in meta["description"]
    assert meta["zoo_behaviour_policy"] == "zoo/policies/hopper-medium"
    score = minari.get_normalized_score(dataset, np.array(meta["ref_max_score"]))
    assert score == pytest.approx(1.0)


def test_hopper_medium_expert_joins_the_two_policies_rollouts():
    from hdt_agent.zoo.datasets.locomotion import PART_SEED_OFFSET

    make_dataset("hopper-medium-expert", steps=1001, seed=3, force=True)
    dataset = minari.load_dataset("hdt/hopper/medium-expert-v0")
    assert dataset.total_steps == 1001
    meta = dataset.storage.metadata
    assert meta["zoo_behaviour_policy"] == ("zoo/policies/hopper-medium + "
                                            "zoo/policies/hopper-expert")
    assert "501 transitions of the behaviour PPO policy hopper-medium" in meta["description"]
    assert "then 500 transitions of the behaviour PPO policy hopper-expert" in meta["description"]
    episodes = list(dataset.iterate_episodes())
    ends = np.cumsum([len(e.actions) for e in episodes])
    # The medium part's episodes hold its 501 transitions exactly; the expert's follow, the
    # first of them reset from seed 3 + PART_SEED_OFFSET.
    first_expert = int(np.flatnonzero(ends == 501)[0]) + 1
    env = gym.make("Hopper-v5")
    np.testing.assert_allclose(episodes[0].observations[0], env.reset(seed=3)[0])
    np.testing.assert_allclose(episodes[first_expert].observations[0],
                               env.reset(seed=3 + PART_SEED_OFFSET)[0])


def test_the_lookahead_oracle_plays_the_stored_policy_from_the_observed_state():
    import gymnasium as gym
    from hdt_agent.zoo.diagnose import locomotion_oracles
    from hdt_agent.zoo.policies import load_policy

    oracles = locomotion_oracles("Hopper-v5", horizon=3)
    assert set(oracles) == {"medium-lookahead-3", "expert-lookahead-3"}
    # The same 3 steps played in a real env from a reset (whose x position the observation
    # skips, and the dynamics ignore) reach the state the oracle proposes.
    env, policy = gym.make("Hopper-v5"), load_policy("Hopper-v5", "medium")
    obs, _ = env.reset(seed=4)
    start = obs
    for _ in range(3):
        obs, *_ = env.step(policy(obs))
    np.testing.assert_allclose(oracles["medium-lookahead-3"](start), obs, atol=1e-6)
    assert not np.allclose(oracles["expert-lookahead-3"](start), obs, atol=1e-3)


def test_medium_replay_holds_every_transition_the_behaviour_run_stepped(tmp_path):
    from hdt_agent.zoo.datasets.locomotion import LOCOMOTION_DATASETS, make_replay_dataset

    assert "hdt/hopper/medium-replay-v0" in LOCOMOTION_DATASETS
    path = _tiny_behaviour_config(tmp_path, timesteps=1024)
    dataset = make_replay_dataset("test/hopper/medium-replay-v0", "Hopper-v5", 1024, seed=7,
                                  config_path=path)
    # An untrained Hopper never reaches the medium return: the whole budget, 2 envs x 512.
    assert dataset.total_steps == 1024
    episodes = list(dataset.iterate_episodes())
    assert all(e.terminations[-1] or e.truncations[-1] for e in episodes)
    assert not any(e.terminations[:-1].any() or e.truncations[:-1].any() for e in episodes)
    # Each env's first episode reset from PPO's seed (7, 8): its recorded actions, played
    # again from that reset, give back its recorded observations and rewards.
    metadata = dataset.storage.get_episode_metadata(range(len(episodes)))
    firsts = {int(m["seed"]): e for m, e in zip(metadata, episodes, strict=True) if "seed" in m}
    assert set(firsts) == {7, 8}
    env = gym.make("Hopper-v5")
    for seed, episode in firsts.items():
        obs, _ = env.reset(seed=seed)
        np.testing.assert_allclose(episode.observations[0], obs)
        for t, action in enumerate(episode.actions):
            assert np.all(np.abs(action) <= 1.0)  # PPO's clipped action, what the env ran
            obs, reward, *_ = env.step(action)
            np.testing.assert_allclose(episode.observations[t + 1], obs, atol=1e-6)
            assert reward == pytest.approx(episode.rewards[t])
    meta = dataset.storage.metadata
    assert meta["zoo_command"] == ("python -m hdt_agent.zoo datasets make "
                                   "test/hopper/medium-replay-v0 --steps 1024 --seed 7")
    assert "medium-replay" in meta["description"] and "seed 7" in meta["description"]


def test_hopper_medium_b_is_the_second_policys_rollouts():
    make_dataset("hopper-medium-b", steps=300, seed=0, force=True)
    dataset = minari.load_dataset("hdt/hopper/medium-b-v0")
    meta = dataset.storage.metadata
    assert dataset.total_steps == 300
    assert meta["zoo_behaviour_policy"] == "zoo/policies/hopper-medium-b"
    assert "policy hopper-medium-b" in meta["description"] and "seed 1," in meta["description"]
    # A policy of its own: its mean actions on the data's states are not hopper-medium's.
    from hdt_agent.zoo.policies import load_policy

    states = next(dataset.iterate_episodes()).observations[:20]
    second, first = (load_policy("Hopper-v5", level) for level in ("medium-b", "medium"))
    assert np.abs(second(states) - first(states)).mean() > 0.1
