"""Every bad input gets a clear, specific error, raised where the mistake is made (not as an
index or shape error from deep inside torch)."""

import gymnasium as gym
import minari
import numpy as np
import pytest
from gymnasium import spaces
from minari.data_collector import EpisodeBuffer
from stable_baselines3.common.vec_env import DummyVecEnv

from hdt_agent import HDTAgent, RolloutContext, TrajectoryDataset

TINY = dict(batch_size=8, context_length=4, embed_dim=16, n_layers=1, dropout=0.0,
            warmup_steps=5)
BOX = spaces.Box(-1, 1, (2,), np.float32)
DICT = spaces.Dict({"observation": spaces.Box(-np.inf, np.inf, (4,), np.float64),
                    "achieved_goal": spaces.Box(-np.inf, np.inf, (2,), np.float64),
                    "desired_goal": spaces.Box(-np.inf, np.inf, (2,), np.float64)})


def box_episodes(lengths=(5, 8), seed=0):
    rng = np.random.default_rng(seed)
    return [{"observations": rng.normal(size=(T + 1, 4)), "actions": rng.uniform(-1, 1, (T, 2)),
             "rewards": rng.normal(size=T)} for T in lengths]


def dict_episodes(lengths=(5, 8), seed=0):
    rng = np.random.default_rng(seed)
    return [{"observations": {k: rng.normal(size=(T + 1, *s.shape)) for k, s in DICT.items()},
             "actions": rng.uniform(-1, 1, (T, 2)), "rewards": rng.normal(size=T)}
            for T in lengths]


def box_data(lengths=(5, 8)):
    return TrajectoryDataset.from_episodes(box_episodes(lengths),
                                           spaces.Box(-np.inf, np.inf, (4,)), BOX)


@pytest.fixture(scope="module")
def box_agent():
    return HDTAgent(box_data(), seed=0, **TINY)


@pytest.fixture(scope="module")
def dict_agent():
    return HDTAgent(TrajectoryDataset.from_episodes(dict_episodes(), DICT, BOX), seed=0, **TINY)


# ---------------------------------------------------------------- datasets


def with_value(episodes, field, value, key=None):
    target = episodes[1][field] if key is None else episodes[1][field][key]
    target[2] = value
    return episodes


@pytest.mark.parametrize("field,key,value,expected", [
    ("observations", None, np.inf, "observations contain NaN or inf: episode 1, step 2"),
    ("observations", "achieved_goal", np.nan,
     r"observations\['achieved_goal'\] contain NaN or inf: episode 1, step 2"),
    ("observations", "desired_goal", -np.inf,
     r"observations\['desired_goal'\] contain NaN or inf: episode 1, step 2"),
    ("actions", None, np.nan, "actions contain NaN or inf: episode 1, step 2"),
    ("rewards", None, np.inf, "rewards contain NaN or inf: episode 1, step 2"),
])
def test_non_finite_values_in_every_field(field, key, value, expected):
    if key is None and field == "observations":
        episodes, space = box_episodes(), spaces.Box(-np.inf, np.inf, (4,))
    else:
        episodes, space = dict_episodes(), DICT
    with pytest.raises(ValueError, match=expected):
        HDTAgent(TrajectoryDataset.from_episodes(with_value(episodes, field, value, key),
                                                 space, BOX), **TINY)


def test_nan_flags_and_nan_in_other_sources():
    episodes = box_episodes()
    episodes[0]["terminations"] = np.array([0, 0, 0, 0, np.nan])
    with pytest.raises(ValueError, match=r"episode 0: terminations must be booleans \(or 0/1\)"):
        TrajectoryDataset.from_episodes(episodes, spaces.Box(-np.inf, np.inf, (4,)), BOX)
    obs = np.zeros((6, 2))
    with pytest.raises(ValueError, match="truncations must be booleans"):
        TrajectoryDataset.from_arrays(obs, np.zeros((6, 1)), np.zeros(6), np.zeros(6),
                                      truncations=np.full(6, 0.5))
    next_obs = obs.copy()
    next_obs[5, 1] = np.nan  # only the final observation of the last episode
    with pytest.raises(ValueError, match="observations contain NaN or inf: episode 0, step 6"):
        TrajectoryDataset.from_arrays(obs, np.zeros((6, 1)), np.zeros(6), np.zeros(6),
                                      next_observations=next_obs)
    trajectory = {"obs": np.zeros((4, 2)), "acts": np.zeros((3, 1)),
                  "rews": np.array([0.0, np.nan, 0.0]), "terminal": True}
    with pytest.raises(ValueError, match="rewards contain NaN or inf: episode 0, step 1"):
        HDTAgent([trajectory], **TINY)


def test_string_observations_in_a_dataset():
    episodes = box_episodes()
    episodes[0]["observations"] = episodes[0]["observations"].astype(str)
    with pytest.raises(ValueError, match="episode 0: observation has dtype <U"):
        TrajectoryDataset.from_episodes(episodes, spaces.Box(-np.inf, np.inf, (4,)), BOX)


def test_empty_datasets():
    with pytest.raises(ValueError, match="the dataset is empty: it needs at least one trajectory"):
        HDTAgent([], **TINY)
    with pytest.raises(ValueError, match="the dataset is empty: it needs at least one episode"):
        TrajectoryDataset.from_episodes([], DICT, BOX)


def test_episodes_of_length_one_train_and_act():
    agent = HDTAgent(box_data(lengths=(1, 1, 1)), seed=0, **TINY)
    batch = agent.sampler.sample(8)
    # One real step per window, the last; everything before it is padding.
    assert batch.mask.sum(dim=1).tolist() == [1] * 8 and batch.mask[:, -1].all()
    assert (batch.timesteps == 0).all()
    agent.learn(3)
    action, _ = agent.predict(np.zeros(4))
    assert action.shape == (2,) and np.isfinite(action).all()


def test_an_episode_without_steps():
    episodes = box_episodes()
    episodes[1] = {"observations": np.zeros((1, 4)), "actions": np.zeros((0, 2)),
                   "rewards": np.zeros(0)}
    with pytest.raises(ValueError, match="episode 1 has 1 observations, 0 actions and 0 rewards; "
                                         "expected T.1 observations .* with T >= 1"):
        TrajectoryDataset.from_episodes(episodes, spaces.Box(-np.inf, np.inf, (4,)), BOX)


def test_episodes_longer_than_the_timestep_embedding(tmp_path):
    with pytest.raises(ValueError, match=r"episode 1 of the dataset has 8 steps, but the timestep "
                                         r"embedding covers only 6 \(max_timestep=6\): set "
                                         r"max_timestep >= 8"):
        HDTAgent(box_data(), **TINY, max_timestep=6)
    # Exactly the longest episode is enough: its timesteps run 0..7.
    agent = HDTAgent(box_data(), seed=0, **TINY, max_timestep=8)
    agent.learn(2)
    # A loaded agent refuses data with longer episodes than its embedding covers.
    path = agent.save(tmp_path / "short")
    with pytest.raises(ValueError, match="episode 0 of the dataset has 9 steps, but the timestep"):
        HDTAgent.load(path, dataset=box_data(lengths=(9, 3)))


@pytest.mark.parametrize("hyperparameters,error,expected", [
    ({"batch_size": "32"}, TypeError, r"batch_size='32' \(want int\)"),
    ({"learning_rate": -1.0}, ValueError, "learning_rate must be > 0, got -1.0"),
    ({"context_length": 0}, ValueError, "context_length must be > 0"),
    ({"max_timestep": 0}, ValueError, "max_timestep must be >= 1 or None"),
    ({"sampling": "random"}, ValueError, "sampling must be 'length' or 'uniform'"),
    ({"dropout": "0.1"}, TypeError, r"dropout='0.1' \(want float\)"),
    ({"seed": "0"}, TypeError, r"seed must be an integer in \[0, 4294967295\] or None, got '0'"),
    ({"seed": -1}, TypeError, r"seed must be an integer in \[0, 4294967295\] or None, got -1"),
])
def test_hyperparameters_of_the_wrong_type_or_range(hyperparameters, error, expected):
    with pytest.raises(error, match=expected):
        HDTAgent(box_data(), **{**TINY, **hyperparameters})


def test_numpy_hyperparameters_become_plain_numbers(tmp_path):
    agent = HDTAgent(box_data(), seed=np.int64(0), **{**TINY, "batch_size": np.int64(4),
                                                      "learning_rate": np.float32(1e-3)})
    assert type(agent.config.batch_size) is int and agent.seed == 0
    HDTAgent.load(agent.save(tmp_path / "numpy"))  # JSON-serialisable


def test_bad_learn_arguments(box_agent):
    for steps in (-1, 1.5, "10", float("nan")):
        with pytest.raises(ValueError, match="total_timesteps .* must be an integer >= 0"):
            box_agent.learn(steps)
    box_agent.learn(2e0)  # a whole float is fine, as in SB3
    assert box_agent.num_timesteps == 2


def test_a_discrete_action_space_in_a_minari_dataset():
    env = gym.make("CartPole-v1")
    rng = np.random.default_rng(0)
    buffers = [EpisodeBuffer(id=i, observations=rng.normal(size=(6, 4)).astype(np.float32),
                             actions=rng.integers(0, 2, 5), rewards=np.ones(5),
                             terminations=[False] * 4 + [True], truncations=[False] * 5,
                             infos={}) for i in range(2)]
    dataset = minari.create_dataset_from_buffers(
        "test/cartpole/random-v0", buffers, env=env.spec, eval_env=env.spec,
        algorithm_name="random",
        author="hdt-agent tests", author_email="tests@hdt-agent.invalid",
        code_permalink="tests/test_bad_inputs.py", description="random CartPole",
        data_format="hdf5")
    # Discrete actions are supported: the dataset's own space, one-hot rows, integer actions.
    agent = HDTAgent(dataset, **TINY)
    assert agent.action_space == spaces.Discrete(2)
    np.testing.assert_array_equal(agent.dataset.actions.sum(axis=1), 1)
    np.testing.assert_array_equal(agent.dataset.actions.argmax(axis=1),
                                  np.concatenate([b.actions for b in buffers]))
    action, _ = HDTAgent.from_minari("test/cartpole/random-v0", **TINY).predict(
        np.zeros(4, np.float32))
    assert action.shape == () and action.dtype == np.int64 and int(action) in (0, 1)
    # An env of another Discrete space does not fit the data.
    with pytest.raises(ValueError, match=r"the env's action space Discrete\(3\) is not the "
                                         r"data's Discrete\(2\)"):
        HDTAgent(dataset, env=_SpacesEnv(spaces.Box(-np.inf, np.inf, (4,)), spaces.Discrete(3)),
                 **TINY)
    with pytest.raises(ValueError, match=r"episode 0: action 2 at step 1 is not one of "
                                         r"Discrete\(2\)'s actions \(0 to 1\)"):
        TrajectoryDataset.from_episodes(
            [{"observations": np.zeros((4, 4)), "actions": [0, 2, 1], "rewards": np.zeros(3)}],
            env.observation_space, env.action_space)


# ---------------------------------------------------------------- envs


def test_envs_that_do_not_match(box_agent, tmp_path):
    path = box_agent.save(tmp_path / "box")
    box_obs = spaces.Box(-np.inf, np.inf, (4,))
    # Narrower bounds than the agent's: some of its actions would be invalid there.
    wrong_actions = _SpacesEnv(box_obs, spaces.Box(-0.5, 0.5, (2,), np.float32))
    with pytest.raises(ValueError, match=r"the env does not match the agent: action space "
                                         r"Box\(-0.5, 0.5, \(2,\), float32\) does not hold the "
                                         r"agent's"):
        HDTAgent.load(path, env=wrong_actions)
    # Wider bounds and float64 observations hold everything the agent does.
    HDTAgent.load(path, env=_SpacesEnv(spaces.Box(-np.inf, np.inf, (4,), np.float64),
                                       spaces.Box(-2, 2, (2,), np.float32)))
    with pytest.raises(ValueError, match=r"the env does not match the agent: action space "
                                         r"Discrete\(2\) does not hold"):
        box_agent.set_env(DummyVecEnv([lambda: gym.make("CartPole-v1")]))
    with pytest.raises(ValueError, match="the env does not match the agent: observation space"):
        box_agent.set_env(DummyVecEnv([lambda: gym.make("Pendulum-v1")]))
    with pytest.raises(ValueError, match=r"the env's action space Discrete\(2\) is not the "
                                         r"data's Box"):
        HDTAgent(box_data(), env=_SpacesEnv(box_obs, spaces.Discrete(2)), **TINY)
    with pytest.raises(TypeError, match=r"the env's action space is MultiDiscrete\(\[2 3\]\): "
                                        ".*MultiDiscrete, MultiBinary and composite actions are "
                                        "not supported"):
        HDTAgent(box_data(), env=_SpacesEnv(box_obs, spaces.MultiDiscrete([2, 3])), **TINY)
    with pytest.raises(TypeError, match=r"env must be a gymnasium.Env or a Stable-Baselines3 "
                                        r"VecEnv, got str: use gymnasium.make\('Pendulum-v1'\)"):
        box_agent.set_env("Pendulum-v1")
    with pytest.raises(ValueError, match="the dataset does not match the agent: observation"):
        box_agent.set_dataset(TrajectoryDataset.from_episodes(dict_episodes(), DICT, BOX))
    HDTAgent.load(path, env=_SpacesEnv(box_obs, BOX))  # the right spaces load fine


class _SpacesEnv(gym.Env):
    """An env with the given spaces (only the spaces are looked at)."""

    def __init__(self, observation_space, action_space):
        self.observation_space, self.action_space = observation_space, action_space


# ---------------------------------------------------------------- predict


@pytest.mark.parametrize("observation,expected", [
    (np.array(["0.1", "0.2", "0.3", "0.4"]), "observation has dtype <U3; observations must be "
                                             "arrays of numbers"),
    (np.array([0.1, 0.2, 0.3, 0.4], dtype=object), "observation has dtype object"),
    (np.zeros(3), r"observation has shape \(3,\), which fits neither Box\(-inf, inf, \(4,\), "
                  r"float32\) nor a batch of it \(expected \(4,\) or \(n, \*\(4,\)\)\)"),
    (np.zeros((2, 3)), r"observation has shape \(2, 3\), which fits neither"),
    ([[0.0] * 4, [0.0] * 3], "observation is not a rectangular array of numbers"),
    (np.complex64([1, 2, 3, 4]), "observation has dtype complex64"),
    (np.array([0.0, np.nan, 0.0, 0.0]), "observation contains NaN or inf$"),
    (np.array([[0.0] * 4, [0.0, 0.0, np.inf, 0.0]]), r"observation contains NaN or inf \(env 1\)"),
    ({"observation": np.zeros(4)}, "observation has dtype object"),
])
def test_bad_observations(box_agent, observation, expected):
    with pytest.raises(ValueError, match=expected):
        box_agent.predict(observation)


def dict_obs(n=None, **changes):
    shape = () if n is None else (n,)
    obs = {k: np.zeros((*shape, *s.shape)) for k, s in DICT.items()}
    obs.update(changes)
    return {k: v for k, v in obs.items() if v is not None}


@pytest.mark.parametrize("observation,expected", [
    (dict_obs(desired_goal=None), r"observation is missing keys \['desired_goal'\] of "
                                  r"\['achieved_goal', 'desired_goal', 'observation'\]"),
    (dict_obs(observation=None), r"observation is missing keys \['observation'\]"),
    (np.zeros(8), "observation must be a dict with keys .* got ndarray"),
    (dict_obs(achieved_goal=np.zeros(3)), r"observation\['achieved_goal'\] has shape \(3,\), "
                                          "which fits neither"),
    (dict_obs(2, desired_goal=np.zeros((3, 2))), r"the parts of the observation disagree on the "
                                                 r"batch size \(.*'achieved_goal'\]: batch of 2, "
                                                 r"observation\['desired_goal'\]: batch of 3, "),
    (dict_obs(2, desired_goal=np.zeros(2)), r"'desired_goal'\]: unbatched"),
    (dict_obs(observation=np.array(["a"] * 4)), r"observation\['observation'\] has dtype <U1"),
])
def test_bad_dict_observations(dict_agent, observation, expected):
    with pytest.raises(ValueError, match=expected):
        dict_agent.predict(observation)


def test_extra_dict_keys_are_ignored(dict_agent):
    dict_agent.reset()
    plain, _ = dict_agent.predict(dict_obs())
    dict_agent.reset()
    extra, _ = dict_agent.predict({**dict_obs(), "subgoal": np.ones(8)})
    np.testing.assert_array_equal(plain, extra)


def test_bad_episode_start(box_agent):
    obs = np.zeros((2, 4))
    _, state = box_agent.predict(obs, episode_start=np.ones(2, bool))
    with pytest.raises(ValueError, match=r"episode_start has 3 entries \(shape \(3,\)\) but 2 "
                                         "observations came in: pass one flag per env"):
        box_agent.predict(obs, state=state, episode_start=np.ones(3, bool))
    with pytest.raises(ValueError, match="episode_start has 1 entries"):
        box_agent.predict(obs, state=state, episode_start=True)
    with pytest.raises(TypeError, match="episode_start must be booleans, one per env, got dtype"):
        box_agent.predict(obs, state=state, episode_start=["yes", "no"])
    # A single env may pass a scalar or a length-1 array, as SB3 does.
    box_agent.predict(np.zeros(4), episode_start=True)
    box_agent.predict(np.zeros(4), episode_start=np.array([False]))


def test_a_state_from_elsewhere(box_agent, dict_agent):
    _, foreign = dict_agent.predict(dict_obs(2))
    with pytest.raises(ValueError, match="state was made by another agent: it holds 4 steps of "
                                         r"\{.*'state': 8.*\}, this agent keeps 4 steps of "):
        box_agent.predict(np.zeros((2, 4)), state=foreign)
    with pytest.raises(TypeError, match="state must be the RolloutContext that predict"):
        box_agent.predict(np.zeros(4), state=(np.zeros(4), np.zeros(4)))
    context = RolloutContext(3, 4, box_agent._context_widths(), box_agent.device)
    with pytest.raises(ValueError, match="state holds 3 envs but 2 observations came in"):
        box_agent.predict(np.zeros((2, 4)), state=context)
