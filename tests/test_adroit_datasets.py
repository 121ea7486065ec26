"""Adroit human-like datasets: demonstrations that succeed, in D4RL human's layout, and a
dataset made end to end that an agent trains on and evaluates in its recovered eval env."""

import gymnasium as gym
import minari
import numpy as np
import pytest
from hdt_agent.zoo.datasets import adroit, make_dataset
from hdt_agent.zoo.datasets.adroit import ADROIT_TASKS, HumanStyle, demonstrations
from stable_baselines3.common.evaluation import evaluate_policy

from hdt_agent import HDTAgent

DOOR_HINGE = 28  # the door's hinge angle in AdroitHandDoor-v1's observation
DOOR_OPEN = 1.35  # the env's success: the hinge past this


def test_demonstrations_succeed_end_truncated_and_vary_in_pace():
    buffers, failed = demonstrations("door", steps=3 * 269, seed=1)
    assert len(buffers) == 3
    # Attempt k resets with seed 1 + k, and the last attempt is kept: the attempts number
    # the last seed, and the failed ones are those not kept.
    seeds = [buffer.seed for buffer in buffers]
    assert seeds == sorted(set(seeds)) and failed == seeds[-1] - len(buffers)
    lengths = [len(buffer.rewards) for buffer in buffers]
    assert len(set(lengths)) == 3  # drawn, not fixed
    style = ADROIT_TASKS["door"].style
    for buffer, length in zip(buffers, lengths, strict=True):
        assert buffer.observations.shape == (length + 1, 39)
        assert buffer.actions.shape == (length, 28) and buffer.actions.dtype == np.float32
        assert np.abs(buffer.actions).max() <= 1.0
        assert buffer.terminations == [False] * length
        assert buffer.truncations == [False] * (length - 1) + [True]
        assert (buffer.observations[1:, DOOR_HINGE] >= DOOR_OPEN).any()  # every one succeeds
        # Drawn around the paper's average, run on past it only until the success and hold.
        assert style.length[0] * 269 - 1 <= length <= 2 * style.length[1] * 269 + style.hold[1]
    # Pauses repeat the last action: some consecutive actions are equal.
    assert any((np.diff(buffer.actions, axis=0) == 0).all(axis=1).any() for buffer in buffers)


def test_a_demonstration_that_never_succeeds_is_replaced():
    # A pace far too slow to open the door within twice the episode's length.
    slow = HumanStyle(speed=(0.01, 0.01), length=(0.3, 0.3), pause_rate=0.0)
    with pytest.raises(RuntimeError, match="no demonstration of door succeeded"):
        demonstrations("door", steps=269, seed=0, style=slow, max_attempts=2)


def test_a_made_dataset_has_d4rl_humans_layout_and_trains_and_evaluates(monkeypatch):
    monkeypatch.setattr(adroit, "REFERENCE_EPISODES", 2)
    make_dataset("door-human", steps=2 * 269, seed=0, force=True)
    dataset = minari.load_dataset("hdt/door/human-v0")
    assert dataset.total_episodes == 2
    assert dataset.observation_space == gym.spaces.Box(-np.inf, np.inf, (39,), np.float64)
    assert dataset.action_space == gym.spaces.Box(-1.0, 1.0, (28,), np.float32)
    metadata = dataset.storage.metadata
    assert metadata["ref_max_score"] > metadata["ref_min_score"]
    assert metadata["zoo_command"].endswith("--steps 538 --seed 0")
    env = dataset.recover_environment(eval_env=True)
    assert env.spec.id == "AdroitHandDoor-v1" and env.spec.max_episode_steps == 200
    agent = HDTAgent.from_minari("hdt/door/human-v0", seed=0, batch_size=8, context_length=5,
                                 embed_dim=32, n_layers=1)
    agent.learn(2)
    agent.set_env(dataset.recover_environment(eval_env=True, max_episode_steps=20))
    _, lengths = evaluate_policy(agent, agent.get_env(), n_eval_episodes=1,
                                 return_episode_rewards=True)
    assert lengths == [20]
