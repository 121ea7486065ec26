"""hdt_agent.diagnostics on data built so that the right answer is known."""

import numpy as np
import pytest
import torch
from gymnasium import spaces

from hdt_agent import HDTAgent, TrajectoryDataset
from hdt_agent.diagnostics import (
    OracleSubgoalPolicy,
    input_reliance,
    label_statistics,
    reward_ahead,
    timestep_coverage,
)

# The trained weights act (no average), sub-goals absolute, and past actions as each test says.
TINY = dict(batch_size=64, context_length=4, embed_dim=32, n_layers=1, dropout=0.0,
            learning_rate=3e-3, warmup_steps=20, subgoal_method="final", ema_decay=0.0,
            relative_subgoal=False)


def dataset(actions_of, n_episodes=60, length=12, seed=0):
    """Episodes of random 2-D states whose final observation is the sub-goal ("final"), with
    actions from ``actions_of(states, goal, rng)``."""
    rng = np.random.default_rng(seed)
    observations, actions = [], []
    for _ in range(n_episodes):
        states = rng.uniform(-1, 1, (length + 1, 2))
        observations.append(states)
        actions.append(actions_of(states[:-1], states[-1], rng))
    steps = n_episodes * length
    return TrajectoryDataset.from_arrays(
        np.concatenate([o[:-1] for o in observations]), np.concatenate(actions),
        np.zeros(steps), terminations=np.zeros(steps, bool),
        truncations=np.arange(steps) % length == length - 1,
        next_observations=np.concatenate([o[1:] for o in observations]),
        action_space=spaces.Box(-1, 1, (2,)))


def toward_goal(states, goal, rng):
    return np.clip(0.5 * (goal - states), -1, 1)


def random_walk(states, goal, rng):
    return np.clip(np.cumsum(rng.normal(0, 0.05, states.shape), axis=0)
                   + rng.uniform(-0.5, 0.5, 2), -1, 1)


def test_reliance_shows_a_low_level_that_follows_its_subgoal():
    agent = HDTAgent(dataset(toward_goal), seed=0, past_actions="remove", **TINY)
    agent.learn(400)
    low = input_reliance(agent, n_windows=512)["low_level"]
    assert set(low) >= {"loss", "shuffled:subgoal", "shuffled:state", "shuffled:timesteps",
                        "copycat", "loss_with_previous"}
    assert "shuffled:action" not in low  # removed tokens are not there to shuffle
    assert low["shuffled:subgoal"] > 3 * low["loss"]
    assert low["shuffled:state"] > 3 * low["loss"]
    assert low["copycat"] > 3 * low["loss_with_previous"]


def test_reliance_reports_a_copycat():
    agent = HDTAgent(dataset(random_walk), seed=0, past_actions="keep", **TINY)
    agent.learn(400)
    low = input_reliance(agent, n_windows=512)["low_level"]
    # The actions drift slowly and depend on nothing else: repeating the last one is almost
    # exact, the policy learns to do that, and only shuffling past actions hurts it.
    assert low["copycat"] < 0.05
    assert low["loss_with_previous"] < 3 * low["copycat"]
    assert low["shuffled:action"] > 3 * low["loss"]
    assert low["shuffled:subgoal"] < 1.5 * low["loss"]


def test_reliance_is_repeatable_and_leaves_training_mode_alone():
    agent = HDTAgent(dataset(toward_goal), seed=0, **TINY)
    agent.learn(5)
    first, second = input_reliance(agent, seed=3), input_reliance(agent, seed=3)
    assert first == second
    assert set(first) == {"high_level", "low_level"}
    assert set(first["high_level"]) == {"loss", "shuffled:state", "shuffled:subgoal",
                                        "shuffled:timesteps", "label_changes"}


@pytest.mark.parametrize("mode, largest", [("episode", 11), ("window", 3)])
def test_timestep_coverage_of_an_episode_longer_than_the_data(mode, largest):
    agent = HDTAgent(dataset(toward_goal, n_episodes=3), seed=0, timestep_mode=mode, **TINY)
    coverage = timestep_coverage(agent, 48)
    assert coverage["longest_training_episode"] == 12
    assert coverage["fraction_beyond"] == pytest.approx(36 / 48)
    assert coverage["largest_embedded"] == largest  # never an untrained embedding


def test_oracle_policy_feeds_the_given_subgoal_to_the_low_level():
    agent = HDTAgent(dataset(toward_goal, n_episodes=3), seed=0, past_actions="remove", **TINY)
    goal = np.array([0.3, -0.2])
    oracle = OracleSubgoalPolicy(agent, lambda obs: goal)
    obs = np.array([0.5, 0.1])
    action, context = oracle.predict(obs, episode_start=np.array([True]))

    def norm(x):
        return (torch.as_tensor(x, dtype=torch.float32) - agent.state_mean) / agent.state_std

    with torch.no_grad():
        expected = agent.networks["low_level"](
            {"subgoal": norm(goal)[None, None], "state": norm(obs)[None, None]},
            torch.zeros(1, 1, dtype=torch.long), torch.ones(1, 1, dtype=torch.bool))[0, -1]
    np.testing.assert_allclose(action, expected.numpy(), atol=1e-5)
    with pytest.raises(ValueError, match="must return a vector of 2 numbers"):
        OracleSubgoalPolicy(agent, lambda obs: np.zeros(3)).predict(obs)


def test_the_oracle_drives_a_return_free_low_level_whatever_the_high_level_reads():
    data = dataset(toward_goal, n_episodes=3)
    with pytest.raises(ValueError, match="without returns-to-go tokens"):
        OracleSubgoalPolicy(HDTAgent(data, seed=0, use_returns=True, **TINY), lambda o: o)
    agent = HDTAgent(data, seed=0, high_level_returns=True, **TINY)
    action, _ = OracleSubgoalPolicy(agent, lambda obs: np.zeros(2)).predict(np.zeros(2))
    assert action.shape == (2,) and np.all(np.abs(action) <= 1)


def test_label_changes_are_counted_and_measured_apart():
    data = dataset(toward_goal, n_episodes=20)
    # "final": one label per episode, so no step changes it and there is nothing to measure.
    held = input_reliance(HDTAgent(data, seed=0, **TINY), n_windows=256)["high_level"]
    assert held["label_changes"] == 0.0 and "changed" not in held
    # The next state as label: every step with a previous one in its window changes it.
    moving = HDTAgent(data, seed=0, **{**TINY, "subgoal_method": "fixed_horizon",
                                       "subgoal_options": {"horizon": 1}})
    high = input_reliance(moving, n_windows=256)["high_level"]
    assert high["label_changes"] == 1.0
    assert set(high["changed"]) == {"loss", "shuffled:state", "shuffled:subgoal",
                                    "shuffled:timesteps"}


def test_label_statistics_by_hand():
    # Two episodes of 4 steps, rewards [0, 1, 0, 0] and [0, 0, 0, 1]: the paper's labels are
    # [2, 2, 3, 4] (from s_2 no reward lies ahead: the tie goes to the nearest state) and
    # [4, 4, 4, 4] (local indices), so 2, 1, 1, 1 and 4, 3, 2, 1 steps ahead.
    rng = np.random.default_rng(0)
    data = TrajectoryDataset.from_arrays(
        rng.normal(size=(8, 2)), rng.uniform(-1, 1, (8, 2)), [0, 1, 0, 0, 0, 0, 0, 1.0],
        terminations=np.arange(8) % 4 == 3, action_space=spaces.Box(-1, 1, (2,)))
    agent = HDTAgent(data, seed=0, **{**TINY, "subgoal_method": "reward_rate"})
    stats = label_statistics(agent)
    assert stats["mean_ahead"] == pytest.approx(15 / 8)
    assert stats["next_state"] == pytest.approx(4 / 8)
    assert stats["changes"] == pytest.approx(2 / 6)  # 2 changes in 6 steps with a previous one
    assert stats["mean_segment"] == pytest.approx(8 / 4)


def test_a_given_dataset_is_read_as_the_agent_reads_its_own(umaze_dataset):
    """The documented ``dataset=`` path: the agent's own training data given again, as the
    Minari dataset, its id or a TrajectoryDataset, gives exactly the default's numbers."""
    agent = HDTAgent(umaze_dataset, seed=0, **{**TINY, "subgoal_method": "reward_rate"})
    agent.learn(5)
    reliance, labels = input_reliance(agent, n_windows=128), label_statistics(agent)
    assert labels["next_state"] > 0  # the paper's labels on sparse data: something to count
    for given in (umaze_dataset, "test/pointmaze/umaze-v0",
                  TrajectoryDataset.from_any(umaze_dataset)):
        assert input_reliance(agent, dataset=given, n_windows=128) == reliance
        assert label_statistics(agent, dataset=given) == labels


def test_a_given_dataset_must_fit_the_agent_and_a_loaded_agent_needs_one(tmp_path):
    data = dataset(toward_goal, n_episodes=5)
    agent = HDTAgent(data, seed=0, **TINY)
    agent.learn(5)
    held_out = dataset(toward_goal, n_episodes=5, seed=1)
    assert set(input_reliance(agent, dataset=held_out, n_windows=64)) == {"high_level",
                                                                         "low_level"}
    # "final" labels of 12-step episodes lie 12 - t steps ahead: 6.5 on average.
    assert label_statistics(agent, dataset=held_out)["mean_ahead"] == pytest.approx(6.5)
    wider = TrajectoryDataset.from_arrays(np.zeros((24, 3)), np.zeros((24, 2)), np.zeros(24),
                                          terminations=np.arange(24) % 12 == 11,
                                          action_space=spaces.Box(-1, 1, (2,)))
    with pytest.raises(ValueError, match="the dataset does not match the agent"):
        input_reliance(agent, dataset=wider)
    loaded = HDTAgent.load(agent.save(tmp_path / "agent"))
    for diagnosis in (input_reliance, label_statistics):
        with pytest.raises(ValueError, match="pass dataset="):
            diagnosis(loaded)
    assert input_reliance(loaded, dataset=data, n_windows=64) == input_reliance(agent,
                                                                                n_windows=64)


def test_reward_ahead_by_hand():
    """Two episodes, rewards [0 1 0 0 | 0 0 1]: by hand, 5 of 7 steps have reward ahead in their
    episode; in the stream the next reward lies 1, 0, 4, 3, 2, 1, 0 steps on."""
    rewards = np.array([0, 1, 0, 0, 0, 0, 1.0])
    data = TrajectoryDataset.from_arrays(np.zeros((7, 2)), np.zeros((7, 1)), rewards,
                                         terminations=[0, 0, 0, 1, 0, 0, 1])
    assert reward_ahead(data, horizons=(2, 4)) == pytest.approx(
        {"rewarded": 2 / 7, "in_episode": 5 / 7, "within_2": 4 / 7, "within_4": 6 / 7})
