"""DT and BC (and HDT's variants) share HDT's verbs: train, save, load, evaluate."""

import gymnasium as gym
import numpy as np
import pytest
from hdt_agent.zoo.agents import BCAgent, DTAgent
from stable_baselines3.common.evaluation import evaluate_policy
from stable_baselines3.common.vec_env import DummyVecEnv

from hdt_agent import HDTAgent, TrajectoryDataset
from hdt_agent.returns import resolve_target_return

FAST = dict(batch_size=16, context_length=5, embed_dim=32, n_layers=1, dropout=0.0,
            learning_rate=1e-3, warmup_steps=10)
VARIANTS = [
    (HDTAgent, FAST),
    (HDTAgent, {**FAST, "use_returns": True, "target_return": "half"}),
    (HDTAgent, {**FAST, "subgoal_method": "fixed_horizon", "subgoal_options": {"horizon": 5}}),
    (DTAgent, FAST),
    (DTAgent, {**FAST, "use_returns": False}),
    (BCAgent, {"hidden_size": 32, "learning_rate": 1e-3}),
]


@pytest.mark.parametrize("agent_class,hyperparameters", VARIANTS)
def test_trains_saves_loads_and_evaluates(umaze_dataset, tmp_path, agent_class, hyperparameters):
    agent = agent_class(umaze_dataset, seed=0, **hyperparameters)
    agent.learn(5)
    loaded = agent_class.load(agent.save(tmp_path / "agent"), env=agent.get_env())
    results = []
    for a in (agent, loaded):
        env = a.get_env()
        env.seed(7)
        results.append(evaluate_policy(a, env, n_eval_episodes=1, return_episode_rewards=True))
    assert results[0] == results[1]


def pendulum_dataset(n_episodes=3, seed=0):
    env = gym.make("Pendulum-v1", max_episode_steps=30)
    rng = np.random.default_rng(seed)
    episodes = []
    for index in range(n_episodes):
        obs, _ = env.reset(seed=seed + index)
        observations, actions, rewards, done = [obs], [], [], False
        while not done:
            action = rng.uniform(-2, 2, 1).astype(np.float32)
            obs, reward, terminated, truncated, _ = env.step(action)
            observations += [obs]
            actions += [action]
            rewards += [reward]
            done = terminated or truncated
        episodes.append({"observations": np.array(observations), "actions": np.array(actions),
                         "rewards": np.array(rewards), "truncations": [False] * 29 + [True]})
    return TrajectoryDataset.from_episodes(episodes, env.observation_space, env.action_space)


def test_returns_to_go_count_down_inside_evaluate_policy():
    data = pendulum_dataset()
    agent = DTAgent(data, env=gym.make("Pendulum-v1", max_episode_steps=30), seed=0, **FAST)
    seen = []

    def record(local_vars, _):
        seen.append((local_vars["rewards"][0], local_vars["states"].fields["rtg"][0, -1].item()))

    env = agent.get_env()
    env.seed(0)
    evaluate_policy(agent, env, n_eval_episodes=1, callback=record)
    scale, target = agent.data_stats.rtg_scale, agent.data_stats.target_return
    assert seen[0][1] == pytest.approx(target / scale)
    for (reward, rtg), (_, next_rtg) in zip(seen[:-1], seen[1:], strict=True):
        assert next_rtg == pytest.approx(rtg - reward / scale, rel=1e-5, abs=1e-6)
    # The same countdown in a plain loop with predict(obs, reward=r).
    plain = gym.make("Pendulum-v1", max_episode_steps=30)
    obs, _ = plain.reset(seed=0)
    agent.reset()
    reward, rtgs = None, []
    for _ in range(5):
        action, context = agent.predict(obs, reward=reward)
        rtgs.append(context.fields["rtg"][0, -1].item())
        obs, reward, *_ = plain.step(action)
    assert rtgs == pytest.approx([rtg for _, rtg in seen[:5]], rel=1e-5)


def test_unknown_rewards_warn_once():
    agent = DTAgent(pendulum_dataset(1), seed=0, **FAST)
    env = DummyVecEnv([lambda: gym.make("Pendulum-v1", max_episode_steps=30)])
    with pytest.warns(UserWarning, match="returns-to-go cannot be updated"):
        evaluate_policy(agent, env, n_eval_episodes=1)


def test_target_returns():
    assert resolve_target_return("max", 8.0) == 8.0
    assert resolve_target_return("half", 8.0) == 4.0
    assert resolve_target_return(10000, 8.0) == 10000.0
    with pytest.raises(ValueError, match="target_return must be"):
        resolve_target_return("most", 8.0)
    agent = DTAgent(pendulum_dataset(1), seed=0, target_return="half", rtg_scale=100, **FAST)
    best = float(agent.dataset.episode_returns().max())
    assert agent.data_stats.target_return == pytest.approx(best / 2)
    assert agent.data_stats.rtg_scale == 100


def test_our_bc_and_imitations_bc_both_learn_the_same_data(umaze_dataset):
    """The cross-check against imitation's BC: same transitions, steps, width, learning rate;
    on clean expert data both must beat the random policy by far, so neither is broken."""
    pytest.importorskip("imitation")
    from hdt_agent.zoo.imitation_check import compare_bc, imitation_transitions

    data = TrajectoryDataset.from_minari(umaze_dataset)
    transitions = imitation_transitions(data)
    assert len(transitions) == len(data)
    first = data.episode(0)
    np.testing.assert_array_equal(transitions.obs[: len(first.actions)], first.observations[:-1])
    np.testing.assert_array_equal(transitions.next_obs[len(first.actions) - 1],
                                  first.observations[-1])
    results = compare_bc("test/pointmaze/umaze-v0", steps=400, episodes=10, n_envs=5,
                         learning_rate=1e-3, dropout=0.0, batch_size=64, hidden_size=64)
    print(results)
    for name, (mean, _) in results.items():
        assert mean >= 0.6, (name, results)  # random actions: 0.15 to 0.4 success here


@pytest.mark.slow
def test_our_dt_and_d3rlpys_dt_both_learn_the_same_data(umaze_dataset):
    """The cross-check against d3rlpy's DT (``zoo dt-check``): the same episodes reach d3rlpy,
    and on clean expert data both learners beat the random policy (0.15 to 0.4 success)."""
    pytest.importorskip("d3rlpy")
    from hdt_agent.zoo.dt_check import compare_dt, d3rlpy_dataset

    data = TrajectoryDataset.from_minari(umaze_dataset)
    theirs = d3rlpy_dataset(data)
    assert [e.size() for e in theirs.episodes] == data.episode_lengths.tolist()
    first = data.episode(0)
    np.testing.assert_array_equal(theirs.episodes[0].observations, first.observations[:-1])
    np.testing.assert_array_equal(theirs.episodes[0].actions, first.actions)
    results = compare_dt("test/pointmaze/umaze-v0", steps=400, episodes=10,
                         learning_rate=1e-3, warmup_steps=50, dropout=0.0, batch_size=32,
                         embed_dim=32, n_layers=1, context_length=5)
    print(results)
    for name in ("ours", "d3rlpy"):
        assert len(results[name]) == 10 and np.mean(results[name]) >= 0.6, (name, results)


@pytest.mark.slow
def test_our_discrete_dt_and_d3rlpys_discrete_dt_both_learn_cartpole():
    """The cross-check on a Discrete action space: d3rlpy's DiscreteDecisionTransformer reads
    the one-hot actions as their integers, and on the zoo's CartPole expert data both learners
    far outlast the random policy (about 20 steps)."""
    pytest.importorskip("d3rlpy")
    from hdt_agent.zoo.datasets import make_dataset
    from hdt_agent.zoo.dt_check import compare_dt, d3rlpy_dataset

    make_dataset("cartpole-expert", steps=5000, force=True)
    data = TrajectoryDataset.from_minari("hdt/cartpole/expert-v0")
    theirs = d3rlpy_dataset(data)
    np.testing.assert_array_equal(theirs.episodes[0].actions.reshape(-1),
                                  data.episode(0).actions.argmax(axis=1))
    results = compare_dt("hdt/cartpole/expert-v0", steps=300, episodes=3, embed_dim=32,
                         n_layers=1, warmup_steps=50, timestep_mode="episode")
    print(results)
    for name in ("ours", "d3rlpy"):
        assert len(results[name]) == 3 and np.mean(results[name]) >= 100, (name, results)
