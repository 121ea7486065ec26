"""An env given beside recorded trajectories: its spaces are the agent's (issue 32).

Real envs and real recorders only: Hopper-v5 (float64 observations), goal-observed PointMaze
(Dict observations), imitation's own ``rollout.generate_trajectories`` on an SB3 VecEnv, and
CartPole's integer actions.
"""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium import spaces
from hdt_agent.zoo.datasets.pointmaze import make_env
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.evaluation import evaluate_policy

from hdt_agent import HDTAgent, TrajectoryDataset

TINY = dict(batch_size=8, context_length=4, embed_dim=16, n_layers=1, warmup_steps=1)


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_hopper_trajectories_train_and_evaluate_on_the_env_given(dtype, record_episodes):
    env = gym.make("Hopper-v5")
    agent = HDTAgent(record_episodes(env, 5, dtype=dtype, max_steps=40), env=env, seed=0,
                     **TINY)
    # The env's spaces, not ones inferred from five random episodes.
    assert agent.observation_space == env.observation_space
    assert agent.action_space == env.action_space
    agent.learn(5)
    mean, _ = evaluate_policy(agent, agent.get_env(), n_eval_episodes=2)
    assert np.isfinite(mean)


def test_an_action_outside_the_envs_bounds_names_its_episode_and_step(record_episodes):
    env = gym.make("Hopper-v5")
    trajectories = record_episodes(env, 3, max_steps=40)
    trajectories[1]["acts"][4] = [0.0, 1.5, 0.0]
    with pytest.raises(ValueError, match=r"action \[0.0, 1.5, 0.0\] at episode 1, step 4 lies "
                                         r"outside the env's action space"):
        HDTAgent(trajectories, env=env, **TINY)


def test_dict_observations_from_pointmaze_take_the_envs_spaces(record_episodes):
    env = make_env("umaze", continuing_task=False)
    agent = HDTAgent(record_episodes(env, 3, max_steps=20), env=env, seed=0, **TINY)
    assert agent.observation_space == env.observation_space
    obs, _ = env.reset(seed=0)
    action, _ = agent.predict(obs)
    assert env.action_space.contains(action)


def test_imitations_own_rollouts_on_a_vec_env():
    from imitation.data import rollout
    from imitation.data.wrappers import RolloutInfoWrapper

    venv = make_vec_env("Hopper-v5", n_envs=2, seed=0,
                        wrapper_class=RolloutInfoWrapper)
    rng = np.random.default_rng(0)

    def random_policy(observations, states, episode_starts):
        return rng.uniform(-1, 1, (len(observations), 3)).astype(np.float32), None

    trajectories = rollout.generate_trajectories(
        random_policy, venv, sample_until=rollout.make_min_episodes(4), rng=rng)
    assert type(trajectories[0]).__module__.startswith("imitation")
    agent = HDTAgent(list(trajectories), env=venv, seed=0, **TINY)
    assert agent.action_space == venv.action_space
    agent.learn(5)
    mean, _ = evaluate_policy(agent, agent.get_env(), n_eval_episodes=2)
    assert np.isfinite(mean)


def test_integer_actions_are_a_discrete_space_with_or_without_the_env(record_episodes):
    trajectories = record_episodes(gym.make("CartPole-v1"), 3)
    assert trajectories[0]["acts"].dtype.kind == "i"
    inferred = HDTAgent(trajectories, **TINY)
    assert inferred.action_space == spaces.Discrete(2)
    agent = HDTAgent(trajectories, env=gym.make("CartPole-v1"), seed=0, **TINY)
    assert agent.action_space == spaces.Discrete(2)
    agent.learn(5)
    mean, _ = evaluate_policy(agent, agent.get_env(), n_eval_episodes=2)
    assert mean >= 1
    several = [{**t, "acts": np.stack([t["acts"], t["acts"]], axis=1)} for t in trajectories]
    with pytest.raises(TypeError, match=r"the actions are int64 arrays of shape \(2,\) per step: "
                                        ".*MultiDiscrete.*not supported; give one integer per "
                                        "step for a Discrete space"):
        HDTAgent(several, **TINY)


def test_action_bounds_inferred_without_an_env():
    rng = np.random.default_rng(0)
    inside = [{"obs": rng.normal(size=(6, 3)), "acts": rng.uniform(-0.5, 0.7, (5, 2)),
               "rews": np.zeros(5), "terminal": True}]
    # Within [-1, 1]: the usual bound, not the data's narrower range.
    assert TrajectoryDataset.from_trajectories(inside).action_space == spaces.Box(-1, 1, (2,))
    outside = [{**inside[0], "acts": rng.uniform(-3, 2, (5, 2))}]
    space = TrajectoryDataset.from_trajectories(outside).action_space
    np.testing.assert_allclose(space.low, outside[0]["acts"].min(axis=0))
