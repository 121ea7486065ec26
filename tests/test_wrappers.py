"""SubGoalObservationWrapper and friends with real SB3, real envs and a small real HDT agent."""

import functools
import pickle

import gymnasium as gym
import numpy as np
import pytest
from gymnasium import spaces
from hdt_agent.wrappers import SubGoalEnvFactory, SubGoalObservationWrapper, SubGoalVecEnvWrapper
from hdt_agent.zoo.datasets.pointmaze import make_env
from stable_baselines3 import PPO, SAC, HerReplayBuffer
from stable_baselines3.common.env_checker import check_env
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.logger import Logger
from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

from hdt_agent import HDTAgent, TrajectoryDataset

FAST = dict(batch_size=32, context_length=10, embed_dim=64, n_layers=2, dropout=0.0,
            learning_rate=1e-3, warmup_steps=50)
# Short episodes, so a short run crosses several resets and terminal observations.
SHORT = 40
umaze = functools.partial(make_env, "umaze", continuing_task=False, max_episode_steps=SHORT)


@pytest.fixture(scope="module")
def agent(umaze_dataset):
    """A small HDT agent; its quality does not matter here, only that it is a real one."""
    return HDTAgent(umaze_dataset, seed=0, **FAST).learn(50)


@pytest.fixture(scope="module")
def agent_path(agent, tmp_path_factory):
    return agent.save(tmp_path_factory.mktemp("agents") / "hdt_umaze")


@pytest.fixture(scope="module")
def pendulum_agent(record_episodes):
    """An HDT agent trained a few steps on random Pendulum rollouts (a Box observation env)."""
    env = gym.make("Pendulum-v1")
    data = TrajectoryDataset.from_trajectories(record_episodes(env, 3), env.observation_space,
                                               env.action_space)
    return HDTAgent(data, seed=0, **FAST).learn(10)


def rollout(env, n_steps, seed):
    """Random actions in a gymnasium env, resetting at episode ends.

    :return: the observations acted from (so after an episode's end, the next one's first),
        whether each began an episode, and each step's reward and info.
    """
    env.action_space.seed(seed)
    obs, _ = env.reset(seed=seed)
    observations, starts, rewards, infos = [obs], [True], [], []
    for _ in range(n_steps):
        obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
        rewards.append(reward)
        infos.append(info)
        if terminated or truncated:
            obs, _ = env.reset()
        observations.append(obs)
        starts.append(terminated or truncated)
    return observations, starts, rewards, infos


@pytest.mark.parametrize("mode", ["dict", "concat"])
def test_check_env_passes_on_wrapped_pointmaze_and_pendulum(agent, pendulum_agent, mode):
    maze = SubGoalObservationWrapper(umaze(), agent, mode=mode, bonus_scale=0.1)
    check_env(maze)
    assert set(maze.observation_space.spaces) >= {"observation", "achieved_goal",
                                                   "desired_goal"}
    pendulum = SubGoalObservationWrapper(gym.make("Pendulum-v1"), pendulum_agent, mode=mode)
    check_env(pendulum)
    if mode == "dict":
        assert list(pendulum.observation_space.spaces) == ["observation", "subgoal"]
        assert maze.observation_space["subgoal"] == spaces.Box(-np.inf, np.inf, (8,),
                                                               np.float32)
    else:
        assert pendulum.observation_space.shape == (6,)
        assert maze.observation_space["observation"].shape == (4 + 8,)


def test_subgoal_in_observation_is_predict_subgoal_on_the_same_history(agent):
    env = SubGoalObservationWrapper(umaze(), agent)
    concat = SubGoalObservationWrapper(umaze(), agent, mode="concat")
    observations, starts, _, infos = rollout(env, 100, seed=1)
    concat_observations = rollout(concat, 100, seed=1)[0]
    assert sum(starts) >= 3  # the run crosses episode boundaries
    agent.reset()
    for obs, start, concat_obs in zip(observations, starts, concat_observations, strict=True):
        raw = {k: obs[k] for k in ("achieved_goal", "desired_goal", "observation")}
        # The agent's own context, alongside the wrapper's: they must not share history.
        expected, _ = agent.predict_subgoal(raw, episode_start=np.array([start]))
        np.testing.assert_allclose(obs["subgoal"], expected, rtol=0, atol=1e-6)
        np.testing.assert_allclose(concat_obs["observation"][4:], expected, rtol=0, atol=1e-6)
    for k, info in enumerate(infos, start=1):
        # A step's info names the sub-goal its action pursued: the previous observation's.
        np.testing.assert_array_equal(info["subgoal"], observations[k - 1]["subgoal"])
        if not starts[k]:  # (after an episode's end the new state is the terminal one)
            # The default distance is over achieved_goal, the first two flat entries.
            assert info["subgoal_distance"] == pytest.approx(np.linalg.norm(
                observations[k]["achieved_goal"] - info["subgoal"][:2]), abs=1e-5)


def test_bonus_is_a_separate_term_and_compute_reward_keeps_it_batched(agent):
    _, _, raw_rewards, _ = rollout(umaze(), 60, seed=2)
    _, _, rewards, infos = rollout(SubGoalObservationWrapper(umaze(), agent), 60, seed=2)
    assert rewards == raw_rewards  # off by default
    distances = np.array([i["subgoal_distance"] for i in infos])
    threshold = float(np.median(distances))  # so that some sub-goals count as reached
    env = SubGoalObservationWrapper(umaze(), agent, bonus_scale=0.25, bonus_threshold=threshold)
    _, _, rewards, steps = rollout(env, 60, seed=2)
    bonuses = np.array([i["subgoal_bonus"] for i in steps])
    np.testing.assert_array_equal(bonuses, np.where(distances <= threshold, 0.25, 0.0))
    assert 0 < bonuses.sum() < 0.25 * len(bonuses)
    np.testing.assert_allclose(rewards, np.array(raw_rewards) + bonuses)

    goals = np.random.default_rng(0).uniform(-1, 1, (len(steps), 2, 2))
    expected = env.unwrapped.compute_reward(goals[:, 0], goals[:, 1], {}) + bonuses
    np.testing.assert_allclose(env.compute_reward(goals[:, 0], goals[:, 1], steps), expected)
    venv = SubGoalVecEnvWrapper(DummyVecEnv([umaze]), agent, bonus_scale=0.25)
    her_style = venv.env_method("compute_reward", goals[:, 0], goals[:, 1], np.array(steps),
                                indices=[0])
    np.testing.assert_allclose(her_style[0], expected)
    # HER without copy_info_dict passes empty infos: the env's reward alone.
    np.testing.assert_allclose(env.compute_reward(goals[:, 0], goals[:, 1], [{}] * len(steps)),
                               expected - bonuses)


def test_vec_env_wrapper_calls_the_high_level_once_per_step_and_matches_per_env(agent):
    calls = []

    def high_level(observations, state, episode_start):
        calls.append(len(episode_start))
        return agent.predict_subgoal(observations, state, episode_start)

    n_envs, n_steps = 3, 90
    per_env = DummyVecEnv([lambda: SubGoalObservationWrapper(umaze(), agent, bonus_scale=0.5)]
                          * n_envs)
    batched = SubGoalVecEnvWrapper(DummyVecEnv([umaze] * n_envs), high_level, bonus_scale=0.5)
    assert batched.observation_space == per_env.observation_space
    actions = np.random.default_rng(3).uniform(-1, 1, (n_steps, n_envs, 2)).astype(np.float32)
    results = []
    for venv in (per_env, batched):
        venv.seed(3)
        steps = [(venv.reset(), None, None, None)]
        steps += [venv.step(a) for a in actions]
        results.append(steps)
    n_ended = 0
    for per_env_step, batched_step in zip(*results, strict=True):
        (obs_a, rew_a, done_a, info_a), (obs_b, rew_b, done_b, info_b) = per_env_step, batched_step
        for key in obs_a:
            np.testing.assert_allclose(obs_a[key], obs_b[key], atol=1e-5)
        if rew_a is None:
            continue
        np.testing.assert_allclose(rew_a, rew_b, atol=1e-6)
        np.testing.assert_array_equal(done_a, done_b)
        for a, b in zip(info_a, info_b, strict=True):
            np.testing.assert_allclose(a["subgoal"], b["subgoal"], atol=1e-5)
            assert a["subgoal_distance"] == pytest.approx(b["subgoal_distance"], abs=1e-5)
            assert a["subgoal_bonus"] == b["subgoal_bonus"]
            if "terminal_observation" in a:
                n_ended += 1
                np.testing.assert_allclose(a["terminal_observation"]["subgoal"],
                                           b["terminal_observation"]["subgoal"], atol=1e-5)
    assert n_ended >= 2 * n_envs
    # One batched call per reset/step, plus one per step in which an episode ended.
    assert set(calls) == {n_envs}
    assert len(calls) == 1 + n_steps + sum(bool(step[2].any()) for step in results[1][1:])


def test_subproc_vec_env_gives_the_same_subgoals_as_dummy(agent_path):
    factory = SubGoalEnvFactory(umaze, agent_path, wrapper_kwargs={"mode": "concat"})
    # Plain pickle, not only SB3's cloudpickle: any start method and any launcher can ship it.
    restored = pickle.loads(pickle.dumps(factory))
    assert restored().observation_space == factory().observation_space
    actions = np.random.default_rng(4).uniform(-1, 1, (60, 2, 2)).astype(np.float32)
    subgoals = []
    for venv in (SubprocVecEnv([factory] * 2, start_method="forkserver"),
                 DummyVecEnv([factory] * 2),
                 make_vec_env(umaze, n_envs=2, wrapper_class=SubGoalObservationWrapper,
                              wrapper_kwargs={"high_level": str(agent_path), "mode": "concat"})):
        venv.seed(4)
        seen = [venv.reset()["observation"][:, 4:]]
        seen += [venv.step(a)[0]["observation"][:, 4:] for a in actions]
        venv.close()
        subgoals.append(np.array(seen))
    np.testing.assert_allclose(subgoals[0], subgoals[1], atol=1e-6)
    np.testing.assert_allclose(subgoals[2], subgoals[1], atol=1e-6)


def test_ppo_multi_input_policy_learns_on_the_wrapped_vec_env(agent):
    env = SubGoalVecEnvWrapper(make_vec_env(umaze, n_envs=4, seed=0), agent, bonus_scale=0.01)
    model = PPO("MultiInputPolicy", env, n_steps=256, batch_size=256, n_epochs=2, seed=0,
                policy_kwargs=dict(net_arch=[32, 32]))
    model.set_logger(Logger(None, []))  # SB3's default logger leaves a folder in the temp root
    model.learn(2048)
    assert model.num_timesteps == 2048
    assert "subgoal" in model.policy.observation_space.spaces
    obs = env.reset()
    actions, _ = model.predict(obs, deterministic=True)
    assert actions.shape == (4, 2)


def test_sac_with_her_learns_on_the_wrapped_goal_env(agent):
    env = SubGoalVecEnvWrapper(make_vec_env(umaze, n_envs=4, seed=0), agent, bonus_scale=0.01)
    model = SAC("MultiInputPolicy", env, replay_buffer_class=HerReplayBuffer,
                replay_buffer_kwargs=dict(n_sampled_goal=4, goal_selection_strategy="future",
                                          copy_info_dict=True),
                learning_starts=200, batch_size=64, seed=0, policy_kwargs=dict(net_arch=[32, 32]))
    model.set_logger(Logger(None, []))
    model.learn(2000)
    assert model.num_timesteps == 2000
    batch = model.replay_buffer.sample(64, env=None)
    assert batch.observations["subgoal"].shape == (64, 8)


def test_high_level_trained_on_another_space_fails_clearly(agent, agent_path):
    message = (r"trained on observation space Dict\('achieved_goal'.*but the env's observation "
               r"space is Box\(")
    with pytest.raises(ValueError, match=message):
        SubGoalObservationWrapper(gym.make("Pendulum-v1"), agent)
    with pytest.raises(ValueError, match=message):
        SubGoalObservationWrapper(gym.make("Pendulum-v1"), agent_path)
    with pytest.raises(ValueError, match=message):
        SubGoalVecEnvWrapper(DummyVecEnv([lambda: gym.make("Pendulum-v1")]), agent)
    with pytest.raises(ValueError, match="already has a key 'observation'"):
        SubGoalObservationWrapper(umaze(), agent, subgoal_key="observation")
    with pytest.raises(ValueError, match="unknown mode 'flat'"):
        SubGoalObservationWrapper(umaze(), agent, mode="flat")
    with pytest.raises(ValueError, match=r"distance_indices \[8\] must lie in \[0, 8\)"):
        SubGoalObservationWrapper(umaze(), agent, distance_indices=[8])
    with pytest.raises(TypeError, match="must be an HDTAgent, a path"):
        SubGoalObservationWrapper(umaze(), 3)


def test_subgoals_of_some_state_entries_reach_the_observation_and_the_bonus(umaze_dataset):
    # Flat PointMaze observations start with achieved_goal (x, y): sub-goals of entries 0-1
    # are positions, and the bonus compares them with the achieved goal.
    agent = HDTAgent(umaze_dataset, seed=0, subgoal_dims=[0, 1], **FAST).learn(5)
    env = SubGoalObservationWrapper(umaze(), agent, bonus_scale=0.25, bonus_threshold=1.0)
    assert env.observation_space["subgoal"].shape == (2,)
    obs, _ = env.reset(seed=0)
    for _ in range(10):
        obs, _, _, _, info = env.step(env.action_space.sample())
        distance = np.linalg.norm(obs["achieved_goal"] - obs["subgoal"])
        assert info["subgoal_bonus"] == (0.25 if distance <= 1.0 else 0.0)
    with pytest.raises(ValueError, match=r"differ from the state entries \[0, 1\]"):
        SubGoalObservationWrapper(umaze(), agent, bonus_scale=0.25, distance_indices=[4, 5])


# ---------------------------------------------------------------- "goal" mode (issue 45)


def test_goal_mode_makes_the_pursued_subgoal_the_desired_goal_and_pays_for_reaching_it(agent):
    _, _, raw_rewards, _ = rollout(umaze(), 60, seed=5)
    _, _, _, plain = rollout(SubGoalObservationWrapper(umaze(), agent), 60, seed=5)
    threshold = float(np.median([i["subgoal_distance"] for i in plain]))  # both rewards occur
    env = SubGoalObservationWrapper(umaze(), agent, mode="goal", bonus_threshold=threshold)
    check_env(env)
    assert list(env.observation_space.spaces) == ["observation", "achieved_goal", "desired_goal"]
    assert env.observation_space["observation"] == umaze().observation_space["observation"]
    observations, starts, rewards, infos = rollout(env, 60, seed=5)
    assert [i["env_reward"] for i in infos] == raw_rewards
    for k, (reward, info) in enumerate(zip(rewards, infos, strict=True)):
        before, after = observations[k], observations[k + 1]
        # The goal shown is the sub-goal the step pursued, in achieved_goal's coordinates
        # (the first two entries of the flat goal-env observation).
        np.testing.assert_allclose(before["desired_goal"], info["subgoal"][:2], atol=1e-6)
        if starts[k + 1]:
            continue  # after an episode's end the next observation is a new episode's
        distance = np.linalg.norm(after["achieved_goal"] - before["desired_goal"])
        assert reward == (0.0 if distance <= threshold else -1.0)
        assert reward == env.compute_reward(after["achieved_goal"], before["desired_goal"], info)
    assert 0 < rewards.count(0.0) < len(rewards)
    batch = np.random.default_rng(0).uniform(-1, 1, (20, 2, 2))
    expected = np.where(np.linalg.norm(batch[:, 0] - batch[:, 1], axis=1) <= threshold, 0, -1)
    np.testing.assert_array_equal(env.compute_reward(batch[:, 0], batch[:, 1], [{}] * 20),
                                  expected)
    venv = SubGoalVecEnvWrapper(DummyVecEnv([umaze] * 2), agent, mode="goal",
                                bonus_threshold=threshold)
    assert venv.observation_space == env.observation_space
    np.testing.assert_array_equal(venv.env_method("compute_reward", batch[:, 0], batch[:, 1],
                                                  [{}] * 20, indices=[0])[0], expected)


def test_goal_mode_on_a_vec_env_matches_the_per_env_wrapper(agent):
    per_env = DummyVecEnv([lambda: SubGoalObservationWrapper(umaze(), agent, mode="goal")] * 2)
    batched = SubGoalVecEnvWrapper(DummyVecEnv([umaze] * 2), agent, mode="goal")
    actions = np.random.default_rng(6).uniform(-1, 1, (50, 2, 2)).astype(np.float32)
    steps = []
    for venv in (per_env, batched):
        venv.seed(6)
        venv.reset()
        steps.append([venv.step(a) for a in actions])
    for (obs_a, rew_a, _, info_a), (obs_b, rew_b, _, info_b) in zip(*steps, strict=True):
        for key in obs_a:
            np.testing.assert_allclose(obs_a[key], obs_b[key], atol=1e-5)
        np.testing.assert_array_equal(rew_a, rew_b)
        assert [i["env_reward"] for i in info_a] == [i["env_reward"] for i in info_b]


def test_sac_with_her_relabels_goal_mode_with_its_reward_and_a_saved_sac_acts(agent, tmp_path):
    venv = SubGoalVecEnvWrapper(make_vec_env(umaze, n_envs=2, seed=0), agent, mode="goal")
    model = SAC("MultiInputPolicy", venv, replay_buffer_class=HerReplayBuffer,
                replay_buffer_kwargs=dict(n_sampled_goal=4, goal_selection_strategy="future"),
                learning_starts=100, batch_size=64, seed=0, policy_kwargs=dict(net_arch=[32, 32]))
    model.set_logger(Logger(None, []))
    model.learn(400)
    batch = model.replay_buffer.sample(256, env=None)
    # Relabelled or not, every sampled reward is goal mode's for the goal the batch holds.
    achieved = batch.next_observations["achieved_goal"].cpu().numpy()
    desired = batch.observations["desired_goal"].cpu().numpy()
    np.testing.assert_array_equal(batch.rewards.cpu().numpy()[:, 0],
                                  np.where(np.linalg.norm(achieved - desired, axis=1) <= 0.5,
                                           0.0, -1.0))
    model.save(tmp_path / "sac")
    loaded = SAC.load(tmp_path / "sac", env=venv)
    obs = venv.reset()
    np.testing.assert_allclose(loaded.predict(obs, deterministic=True)[0],
                               model.predict(obs, deterministic=True)[0], atol=1e-6)


def test_goal_mode_on_a_box_env_takes_the_goal_entries_it_is_given(pendulum_agent):
    env = SubGoalObservationWrapper(gym.make("Pendulum-v1"), pendulum_agent, mode="goal",
                                    distance_indices=[0, 1])
    check_env(env)
    obs, info = env.reset(seed=0)
    np.testing.assert_allclose(obs["achieved_goal"], obs["observation"][:2])
    np.testing.assert_allclose(obs["desired_goal"], info["subgoal"][:2])
    with pytest.raises(ValueError, match="'goal' mode needs the observation entries a goal "
                                         "holds"):
        SubGoalObservationWrapper(gym.make("Pendulum-v1"), pendulum_agent, mode="goal")
    with pytest.raises(ValueError, match="leave bonus_scale at 0"):
        SubGoalObservationWrapper(gym.make("Pendulum-v1"), pendulum_agent, mode="goal",
                                  distance_indices=[0, 1], bonus_scale=0.1)
