"""Discrete actions (issue 47): one-hot rows in the data, a logit per action out, cross-entropy
in training, integer actions in SB3's shapes out of ``predict``.

Hand-computed encodings and sampling frequencies, a state-dependent action learned to 100% by
each agent, save -> load -> identical actions, and real CartPole envs through SB3's
``evaluate_policy``, a VecEnv, the sub-goal wrapper and PPO.
"""

import gymnasium as gym
import numpy as np
import pytest
import torch
from gymnasium import spaces
from hdt_agent.wrappers import SubGoalObservationWrapper
from hdt_agent.zoo.agents import BCAgent, DTAgent
from stable_baselines3 import PPO
from stable_baselines3.common.env_checker import check_env
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.evaluation import evaluate_policy
from stable_baselines3.common.logger import Logger

from hdt_agent import HDTAgent, TrajectoryDataset
from hdt_agent.diagnostics import input_reliance
from hdt_agent.spaces import (
    decode_actions,
    encode_actions,
    infer_action_space,
    space_from_json,
    space_to_json,
)

SMALL = dict(batch_size=32, context_length=4, embed_dim=32, n_layers=1, dropout=0.0,
             learning_rate=1e-3, warmup_steps=20)
CENTRES = np.array([-0.8, 0.0, 0.8])


def test_discrete_actions_encode_to_one_hot_rows_and_decode_back():
    space = spaces.Discrete(3, start=-1)
    rows = encode_actions(space, np.array([-1, 1, 0]), 3)
    np.testing.assert_array_equal(rows, [[1, 0, 0], [0, 0, 1], [0, 1, 0]])
    assert rows.dtype == np.float32
    np.testing.assert_array_equal(decode_actions(space, rows, 3), [-1, 1, 0])
    # Logits decode to their most likely action.
    np.testing.assert_array_equal(decode_actions(space, np.array([[0.1, 2.0, -1.0]]), 1), [0])
    # Integral floats are integers; anything else names its step.
    np.testing.assert_array_equal(encode_actions(space, [1.0], 1), [[0, 0, 1]])
    with pytest.raises(ValueError, match=r"action 0.5 at step 1 is not one of Discrete\(3, "
                                         r"start=-1\)'s actions \(-1 to 1\)"):
        encode_actions(space, [0, 0.5], 2)
    with pytest.raises(ValueError, match="action 2 at step 0 is not one of"):
        encode_actions(space, [2], 1)


def test_integer_actions_infer_a_discrete_space_and_other_kinds_are_refused():
    assert infer_action_space(np.array([0, 3, 1])) == spaces.Discrete(4)
    assert infer_action_space(np.array([[2], [1]])) == spaces.Discrete(3)
    assert infer_action_space(np.array([-2, 1])) == spaces.Discrete(4, start=-2)
    assert infer_action_space(np.array([[0.5], [-1.0]])) == spaces.Box(-1, 1, (1,), np.float32)
    with pytest.raises(TypeError, match=r"int64 arrays of shape \(2,\) per step: .*"
                                        "MultiDiscrete, MultiBinary and composite actions are "
                                        "not supported"):
        infer_action_space(np.zeros((5, 2), np.int64))
    with pytest.raises(TypeError, match="bool arrays"):
        infer_action_space(np.zeros(5, bool))


def test_a_discrete_space_round_trips_through_json():
    space = spaces.Discrete(5, start=2)
    assert space_to_json(space) == {"type": "Discrete", "n": 5, "start": 2}
    assert space_from_json(space_to_json(space)) == space
    with pytest.raises(ValueError, match="n must be an integer >= 1"):
        space_from_json({"type": "Discrete", "n": 2.5, "start": 0})


def clustered_episodes(n_episodes=40, T=20, seed=0):
    """States in three clusters along x (y is noise); the right action is the cluster's index,
    so it depends on the state alone."""
    rng = np.random.default_rng(seed)
    episodes = []
    for _ in range(n_episodes):
        actions = rng.integers(0, 3, T + 1)
        obs = np.stack([CENTRES[actions] + rng.normal(0, 0.05, T + 1),
                        rng.uniform(-1, 1, T + 1)], axis=1).astype(np.float32)
        episodes.append({"obs": obs, "acts": actions[:-1], "rews": np.ones(T),
                         "terminal": True})
    return episodes


def fresh_states(n=300, seed=1):
    rng = np.random.default_rng(seed)
    right = rng.integers(0, 3, n)
    states = np.stack([CENTRES[right] + rng.normal(0, 0.05, n), rng.uniform(-1, 1, n)], axis=1)
    return states.astype(np.float32), right


@pytest.mark.parametrize("cls", [BCAgent, DTAgent, HDTAgent])
def test_each_agent_learns_a_state_dependent_discrete_action_to_100_percent(cls):
    options = dict(learning_rate=1e-3) if cls is BCAgent else SMALL
    agent = cls(clustered_episodes(), seed=0, **options)
    assert agent.action_space == spaces.Discrete(3)
    before, _ = agent.predict(fresh_states()[0], reward=np.zeros(300)) if cls is DTAgent else (
        agent.predict(fresh_states()[0]))
    agent.learn(300)
    states, right = fresh_states()
    kwargs = {"reward": np.zeros(len(states))} if cls is DTAgent else {}
    actions, _ = agent.predict(states, **kwargs)
    assert actions.shape == (300,) and actions.dtype == np.int64
    assert np.mean(before == right) < 0.7  # untrained, it does not know the rule
    np.testing.assert_array_equal(actions, right)


def constant_logit_agent(logits):
    """A BC agent whose policy outputs ``logits`` whatever the state."""
    agent = BCAgent(clustered_episodes(n_episodes=2), seed=0)
    last = agent.networks["policy"].net[-1]
    with torch.no_grad():
        last.weight.zero_()
        last.bias.copy_(torch.as_tensor(logits))
    return agent


def test_sampled_actions_follow_the_softmax_and_deterministic_ones_its_argmax():
    agent = constant_logit_agent(np.log([0.1, 0.3, 0.6]))
    states = np.zeros((6000, 2), np.float32)
    torch.manual_seed(0)
    sampled, _ = agent.predict(states, deterministic=False)
    np.testing.assert_allclose(np.bincount(sampled, minlength=3) / len(states), [0.1, 0.3, 0.6],
                               atol=0.02)
    greedy, _ = agent.predict(states, deterministic=True)
    np.testing.assert_array_equal(greedy, 2)
    torch.manual_seed(0)
    again, _ = agent.predict(states, deterministic=False)
    np.testing.assert_array_equal(again, sampled)


def test_discrete_agents_save_and_load_to_identical_actions(tmp_path):
    agent = HDTAgent(clustered_episodes(), seed=0, **SMALL).learn(30)
    loaded = HDTAgent.load(agent.save(tmp_path / "hdt"))
    assert loaded.action_space == spaces.Discrete(3)
    states, _ = fresh_states(n=8)
    first, second = None, None
    for step in range(6):  # a growing context: the past actions are one-hot rows
        obs = states + 0.01 * step
        a, first = agent.predict(obs, first, episode_start=np.full(8, step == 0))
        b, second = loaded.predict(obs, second, episode_start=np.full(8, step == 0))
        np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(first.fields["action"], second.fields["action"])
    assert set(first.fields["action"].sum(-1)[first.mask].tolist()) == {1.0}


def heuristic_cartpole_episodes(n_episodes, seed=0):
    """CartPole driven by pushing toward where the pole falls (returns 200 and more)."""
    env = gym.make("CartPole-v1")
    episodes = []
    for k in range(n_episodes):
        obs, _ = env.reset(seed=seed + k)
        observations, actions, done = [obs], [], False
        while not done:
            action = int(obs[2] + 0.5 * obs[3] > 0)
            obs, _, terminated, truncated, _ = env.step(action)
            observations.append(obs)
            actions.append(action)
            done = terminated or truncated
        episodes.append({"obs": np.asarray(observations), "acts": np.asarray(actions),
                         "rews": np.ones(len(actions)), "terminal": terminated})
    return episodes


@pytest.fixture(scope="module")
def cartpole_episodes():
    return heuristic_cartpole_episodes(6)


def test_bc_learns_cartpole_and_acts_through_evaluate_policy_on_a_vec_env(cartpole_episodes):
    returns = [len(e["acts"]) for e in cartpole_episodes]
    assert min(returns) >= 150
    venv = make_vec_env("CartPole-v1", n_envs=2, seed=0)
    agent = BCAgent(cartpole_episodes, env=venv, seed=0, learning_rate=1e-3).learn(500)
    actions, _ = agent.predict(venv.reset())
    assert actions.shape == (2,) and actions.dtype == venv.action_space.dtype
    mean, _ = evaluate_policy(agent, agent.get_env(), n_eval_episodes=4)
    assert mean >= 100  # a random policy gets about 22


def test_hdt_on_cartpole_checks_its_envs_and_feeds_the_wrapper_and_ppo(cartpole_episodes):
    agent = HDTAgent(cartpole_episodes, env=gym.make("CartPole-v1"), seed=0, **SMALL).learn(20)
    mean, _ = evaluate_policy(agent, agent.get_env(), n_eval_episodes=2)
    assert mean >= 8  # CartPole's shortest episodes
    for env in (gym.make("Acrobot-v1"), gym.make("MountainCarContinuous-v0")):
        with pytest.raises(ValueError, match="the env does not match the agent"):
            agent.set_env(env)
    wrapped = SubGoalObservationWrapper(gym.make("CartPole-v1"), agent)
    check_env(wrapped)
    assert wrapped.action_space == spaces.Discrete(2)
    ppo = PPO("MultiInputPolicy", wrapped, n_steps=32, batch_size=16, n_epochs=1, seed=0)
    ppo.set_logger(Logger(None, []))  # SB3's default logger leaves a folder in the temp root
    ppo.learn(64)
    action, _ = ppo.predict(wrapped.reset(seed=0)[0])
    assert wrapped.action_space.contains(int(action))


def test_the_action_networks_train_with_cross_entropy_and_diagnose():
    data = TrajectoryDataset.from_trajectories(clustered_episodes(n_episodes=4))
    agent = HDTAgent(data, seed=0, **SMALL)
    report = input_reliance(agent, n_windows=16)
    # An untrained low level's cross-entropy is near log(3), whatever the state.
    assert abs(report["low_level"]["loss"] - np.log(3)) < 0.5
    assert "copycat" not in report["low_level"]


def test_the_peers_refuse_discrete_actions():
    pytest.importorskip("d3rlpy")
    from hdt_agent.zoo.peers import IQLAgent

    with pytest.raises(TypeError, match=r"IQLAgent is d3rlpy's continuous-action algorithm and "
                                        r"needs a Box action space, got Discrete\(3\)"):
        IQLAgent(clustered_episodes(n_episodes=2))
