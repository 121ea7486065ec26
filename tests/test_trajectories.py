"""The trajectory container: every source, the flattening, and errors on bad input."""

import os
from pathlib import Path

import numpy as np
import pytest
from gymnasium import spaces
from minari.storage.datasets_root_dir import get_dataset_path

from hdt_agent.data import TrajectoryDataset, load_minari_dataset
from hdt_agent.spaces import batch_size_of, flatten_batch, space_from_json, space_to_json

BOX = spaces.Box(-1.0, 1.0, (2,), np.float32)


def random_episode(rng, T, obs_dim=3):
    return {
        "observations": rng.normal(size=(T + 1, obs_dim)),
        "actions": rng.uniform(-1, 1, size=(T, 2)),
        "rewards": rng.normal(size=T),
    }


def test_from_minari_matches_the_episodes(umaze_dataset):
    data = TrajectoryDataset.from_minari(umaze_dataset)
    episodes = list(umaze_dataset.iterate_episodes())
    assert data.num_episodes == len(episodes)
    assert len(data) == sum(len(ep.rewards) for ep in episodes)
    space = umaze_dataset.observation_space
    for index in (0, len(episodes) - 1):
        ep, view = episodes[index], data.episode(index)
        flat = np.stack([spaces.flatten(space, {k: v[t] for k, v in ep.observations.items()})
                         for t in range(len(ep.rewards) + 1)])
        np.testing.assert_allclose(view.observations, flat, rtol=1e-6)
        np.testing.assert_allclose(view.actions, ep.actions)
        np.testing.assert_allclose(view.rewards, ep.rewards)
        np.testing.assert_array_equal(view.terminations, ep.terminations)
    # Loading by id gives the same data.
    by_id = TrajectoryDataset.from_minari("test/pointmaze/umaze-v0")
    np.testing.assert_array_equal(by_id.observations, data.observations)


def test_missing_minari_id_says_what_to_do():
    with pytest.raises(FileNotFoundError) as error:
        load_minari_dataset("D4RL/pointmaze/medium-v2")
    message = str(error.value)
    assert "D4RL/pointmaze/medium-v2" in message
    assert "never downloads" in message
    # Where it looked and how Minari finds its root; the zoo adds its own command, not the core.
    assert str(get_dataset_path()) in message and "MINARI_DATASETS_PATH" in message
    assert "hdt_agent.zoo" not in message


def test_nested_dict_flattening_matches_gymnasium():
    space = spaces.Dict({
        "b": spaces.Box(-1, 1, (2, 2)),
        "a": spaces.Dict({"x": spaces.Box(-1, 1, (3,)), "y": spaces.Box(0, 1, (1,))}),
    })
    samples = [space.sample() for _ in range(4)]
    batch = {"b": np.stack([s["b"] for s in samples]),
             "a": {k: np.stack([s["a"][k] for s in samples]) for k in ("x", "y")}}
    expected = np.stack([spaces.flatten(space, s) for s in samples])
    np.testing.assert_allclose(flatten_batch(space, batch), expected)
    assert batch_size_of(space, batch) == 4
    assert batch_size_of(space, samples[0]) is None
    assert space_from_json(space_to_json(space)) == space


def test_from_trajectories_imitation_style():
    rng = np.random.default_rng(0)
    trajs = [{"obs": e["observations"], "acts": e["actions"], "rews": e["rewards"],
              "terminal": True} for e in (random_episode(rng, 4), random_episode(rng, 1))]
    data = TrajectoryDataset.from_trajectories(trajs)
    assert data.num_episodes == 2 and len(data) == 5
    assert data.terminations.tolist() == [False, False, False, True, True]
    np.testing.assert_allclose(data.episode(1).observations, trajs[1]["obs"], rtol=1e-6)


def test_from_arrays_splits_episodes_and_keeps_final_observation():
    obs = np.arange(5, dtype=np.float32)[:, None]
    next_obs = obs + 10
    data = TrajectoryDataset.from_arrays(
        obs, np.zeros((5, 2)), np.ones(5), terminations=[0, 1, 0, 0, 0],
        truncations=[0, 0, 0, 1, 0], next_observations=next_obs,
    )
    assert data.episode_lengths.tolist() == [2, 2, 1]
    assert data.episode(0).observations[:, 0].tolist() == [0, 1, 11]
    assert data.episode(1).observations[:, 0].tolist() == [2, 3, 13]
    assert data.episode(2).observations[:, 0].tolist() == [4, 14]
    # Without next observations the last one is repeated.
    repeated = TrajectoryDataset.from_arrays(obs, np.zeros((5, 2)), np.ones(5), [0, 1, 0, 0, 0])
    assert repeated.episode(0).observations[:, 0].tolist() == [0, 1, 1]


def test_returns_to_go_and_normalisation_by_hand():
    data = TrajectoryDataset.from_arrays(
        np.array([[0.0], [2.0], [4.0]]), np.zeros((3, 1)), [1.0, 2.0, 3.0], [0, 1, 0])
    assert data.returns_to_go().tolist() == [3.0, 2.0, 3.0]
    assert data.episode_returns().tolist() == [3.0, 3.0]
    # Observations: [0, 2, 2, 4, 4] (finals repeated) -> mean 2.4.
    assert data.state_mean[0] == pytest.approx(2.4)
    assert data.state_std[0] == pytest.approx(np.std([0, 2, 2, 4, 4]), rel=1e-5)


def test_subgoal_indices_point_into_the_same_episode():
    rng = np.random.default_rng(1)
    data = TrajectoryDataset.from_episodes(
        [random_episode(rng, T) for T in (1, 5, 3)], spaces.Box(-np.inf, np.inf, (3,)), BOX)
    labels = data.subgoal_indices("fixed_horizon", horizon=2)
    # Observation rows: episode 0 -> 0..1, episode 1 -> 2..7, episode 2 -> 8..11.
    assert labels.tolist() == [1, 4, 5, 6, 7, 7, 10, 11, 11]


def test_future_subgoals_are_drawn_per_episode():
    # Ten identical reward-free episodes: one seed per episode gives each its own draws.
    data = TrajectoryDataset.from_arrays(np.zeros((200, 2)), np.zeros((200, 1)), np.zeros(200),
                                         np.arange(200) % 20 == 19)
    options = {"fallback": "future"}
    labels = data.subgoal_indices("reward_rate_hindsight", **options).reshape(10, 20)
    local = labels - data.obs_starts[:10, None]
    assert len({tuple(row) for row in local}) == 10
    np.testing.assert_array_equal(labels.ravel(),
                                  data.subgoal_indices("reward_rate_hindsight", **options))
    assert options == {"fallback": "future"}
    other = data.subgoal_indices("reward_rate_hindsight", fallback="future", seed=1)
    assert not np.array_equal(other, labels.ravel())


def test_length_one_episodes_work():
    data = TrajectoryDataset.from_arrays(np.zeros((3, 2)), np.zeros((3, 1)), np.ones(3),
                                         [1, 1, 1])
    assert data.episode_lengths.tolist() == [1, 1, 1]
    assert data.subgoal_indices().tolist() == [1, 3, 5]


@pytest.mark.parametrize("field,expected", [
    ("observations", "observations contain NaN or inf: episode 1, step 2"),
    ("actions", "actions contain NaN or inf: episode 1, step 2"),
    ("rewards", "rewards contain NaN or inf: episode 1, step 2"),
])
def test_non_finite_values_name_episode_and_step(field, expected):
    rng = np.random.default_rng(0)
    episodes = [random_episode(rng, 3), random_episode(rng, 4)]
    episodes[1][field][2] = np.nan if field != "actions" else np.inf
    with pytest.raises(ValueError, match=expected):
        TrajectoryDataset.from_episodes(episodes, spaces.Box(-np.inf, np.inf, (3,)), BOX)


def test_bad_datasets_are_rejected_clearly():
    obs_space = spaces.Box(-np.inf, np.inf, (3,))
    rng = np.random.default_rng(0)
    with pytest.raises(ValueError, match="empty"):
        TrajectoryDataset.from_episodes([], obs_space, BOX)
    with pytest.raises(ValueError, match="empty"):
        TrajectoryDataset.from_arrays(np.zeros((0, 3)), np.zeros((0, 2)), [], [])
    bad = random_episode(rng, 3)
    bad["observations"] = bad["observations"][:-1]
    with pytest.raises(ValueError, match="episode 0 has 3 observations, 3 actions and 3 rewards"):
        TrajectoryDataset.from_episodes([bad], obs_space, BOX)
    with pytest.raises(ValueError, match="rewards has 2 rows, observations has 3"):
        TrajectoryDataset.from_arrays(np.zeros((3, 1)), np.zeros((3, 1)), [0, 0], [0, 0, 1])
    with pytest.raises(ValueError, match=r"episode 0: 3 actions of Discrete\(3\) must be 3 "
                                         r"integers, got an array of shape \(3, 2\)"):
        TrajectoryDataset.from_episodes([random_episode(rng, 3)], obs_space, spaces.Discrete(3))
    with pytest.raises(TypeError, match="MultiBinary"):
        TrajectoryDataset.from_episodes([random_episode(rng, 3)], obs_space, spaces.MultiBinary(2))
    with pytest.raises(TypeError, match="Box or Dict-of-Box"):
        TrajectoryDataset.from_episodes([random_episode(rng, 3)], spaces.Discrete(4), BOX)


def test_from_minari_reads_its_cache_back_identically_and_never_a_stale_one(
        umaze_dataset, dataset_cache, monkeypatch):
    from hdt_agent.data.cache import cache_folder

    monkeypatch.setenv("HDT_AGENT_CACHE", "off")
    reference = TrajectoryDataset.from_minari(umaze_dataset)
    monkeypatch.setenv("HDT_AGENT_CACHE", str(dataset_cache / "case"))
    first = TrajectoryDataset.from_minari(umaze_dataset)  # reads Minari, writes the cache
    folder = cache_folder(umaze_dataset)
    assert (folder / "complete").exists()
    cached = TrajectoryDataset.from_minari("test/pointmaze/umaze-v0")  # reads the cache
    for data in (first, cached):
        for name in ("observations", "actions", "rewards", "terminations", "truncations",
                     "episode_lengths", "state_mean", "state_std"):
            got, want = getattr(data, name), getattr(reference, name)
            assert got.dtype == want.dtype and np.array_equal(got, want), name
        assert data.observation_space == reference.observation_space
        assert data.source is not None
    # A changed data file (here only its modification time) gets a new copy; the old goes.
    data_file = Path(umaze_dataset.storage.data_path) / "main_data.hdf5"
    stat = data_file.stat()
    os.utime(data_file, ns=(stat.st_atime_ns, stat.st_mtime_ns + 1_000_000_000))
    assert cache_folder(umaze_dataset) != folder
    TrajectoryDataset.from_minari(umaze_dataset)
    assert (cache_folder(umaze_dataset) / "complete").exists() and not folder.exists()
