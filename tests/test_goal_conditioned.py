"""HDT's goal-conditioned high level (``goal_dims``): the goal it trains and acts with."""

import numpy as np
import pytest
import torch
from gymnasium import spaces

from hdt_agent import AgentFileError, HDTAgent, TrajectoryDataset
from hdt_agent.data import WindowSampler
from hdt_agent.hdt import rewarded_goal
from hdt_agent.metadata import _data_stats

# ema_decay 0: the trained weights act, so the tests can compare them with what acting did.
SMALL = dict(context_length=4, embed_dim=16, n_layers=1, dropout=0.0, warmup_steps=2,
             past_actions="remove", timestep_mode="window", ema_decay=0.0)


def sparse_data(seed=0, n=60, period=20):
    """Three 20-step episodes of a 4-D state, reward 1 on steps 5, 17 and 45."""
    rng = np.random.default_rng(seed)
    rewards = np.zeros(n)
    rewards[[5, 17, 45]] = 1.0
    return TrajectoryDataset.from_arrays(
        rng.normal(size=(n, 4)), rng.uniform(-1, 1, (n, 2)), rewards,
        terminations=np.arange(n) % period == period - 1, action_space=spaces.Box(-1, 1, (2,)))


def test_the_goal_is_where_the_data_earned_its_reward_or_the_one_given():
    data = sparse_data()
    # The state each rewarded step reached, by hand: step t of episode e is row t + e.
    reached = data.observations[[5 + 0 + 1, 17 + 0 + 1, 45 + 2 + 1]]
    np.testing.assert_allclose(rewarded_goal(data, [0, 1]), reached[:, :2].mean(axis=0))
    agent = HDTAgent(data, goal_dims=[1, 3], **SMALL)
    np.testing.assert_allclose(agent.data_stats.goal, reached[:, [1, 3]].mean(axis=0),
                               rtol=1e-6)
    assert HDTAgent(data, goal_dims=[0, 1], goal=[2.5, -1.0], **SMALL).data_stats.goal == (
        2.5, -1.0)
    assert HDTAgent(data, **SMALL).data_stats.goal is None
    unrewarded = TrajectoryDataset.from_arrays(
        data.observations[:20], data.actions[:20], np.zeros(20),
        terminations=np.arange(20) == 19, action_space=spaces.Box(-1, 1, (2,)))
    with pytest.raises(ValueError, match="pass goal="):
        HDTAgent(unrewarded, goal_dims=[0, 1], **SMALL)
    with pytest.raises(ValueError, match="needs goal_dims of its length"):
        HDTAgent(data, goal=[1.0, 2.0], **SMALL)
    with pytest.raises(ValueError, match="needs goal_dims of its length"):
        HDTAgent(data, goal_dims=[0], goal=[1.0, 2.0], **SMALL)
    with pytest.raises(ValueError, match="beyond the 4-wide flat observation"):
        HDTAgent(data, goal_dims=[0, 4], **SMALL)


def test_training_windows_hold_each_episodes_final_state_as_the_goal():
    data = sparse_data()
    sampler = WindowSampler(data, 4, goal_indices=data.subgoal_indices("final"), seed=0)
    last = np.array([0, 2, 19, 20, 33, 59])
    batch = sampler.windows(last)
    for row, step in enumerate(last):
        episode = step // 20
        final = data.normalize(data.observations[episode * 21 + 20])
        for k in range(4):
            t = step - 3 + k
            if t < episode * 20:  # padding before the episode's first step
                assert not batch.mask[row, k] and not batch.goals[row, k].any()
            else:
                np.testing.assert_allclose(batch.goals[row, k], final, rtol=1e-6)
    agent = HDTAgent(data, seed=0, goal_dims=[0, 1], high_level_steps="all", **SMALL)
    high = agent._level_batches(batch)["high_level"]
    expected = (batch.goals[..., :2] - batch.states[..., :2]) * batch.mask[..., None]
    torch.testing.assert_close(high.inputs["goal"], expected)
    torch.testing.assert_close(high.mask, batch.mask)
    assert agent.networks["high_level"].token_names == ["goal", "state", "subgoal"]
    assert "goal" not in agent.networks["low_level"].token_names
    alone = HDTAgent(data, seed=0, goal_dims=[0, 1], past_subgoals="remove", **SMALL)
    assert alone.networks["high_level"].token_names == ["goal", "state"]
    assert set(alone._level_batches(batch)["high_level"].inputs) == {"goal", "state"}
    with pytest.raises(ValueError, match="past_subgoals must be one of"):
        HDTAgent(data, past_subgoals="drop", **SMALL)


@pytest.mark.parametrize("past_subgoals", ["keep", "remove"])
def test_acting_feeds_the_high_level_the_goals_offset_and_it_reads_it(past_subgoals):
    data = sparse_data(1)
    agent = HDTAgent(data, seed=0, goal_dims=[0, 2], past_subgoals=past_subgoals, **SMALL)
    agent.learn(20)
    rng = np.random.default_rng(3)
    observations = rng.normal(size=(6, 4)).astype(np.float32)
    mean, std = agent.state_mean.numpy(), agent.state_std.numpy()
    goal = (np.asarray(agent.data_stats.goal) - mean[[0, 2]]) / std[[0, 2]]
    proposals = []
    for t, obs in enumerate(observations):
        proposal, context = agent.predict_subgoal(obs, episode_start=np.array([t == 0]))
        proposals.append(proposal)
        np.testing.assert_allclose(context.fields["goal"][0, -1].numpy(),
                                   goal - ((obs - mean) / std)[[0, 2]], rtol=1e-5, atol=1e-6)
        with torch.no_grad():  # the cached proposal is the high level run on the context
            high = agent.networks["high_level"]
            full = high({k: context.fields[k] for k in high.token_names},
                        agent._model_timesteps(context.timesteps, context.mask),
                        context.mask, last_only=True)[0, -1]
        np.testing.assert_allclose(context.fields["subgoal"][0, -1], full, atol=1e-5)
    other = HDTAgent(data, seed=0, goal_dims=[0, 2], goal=[5.0, -5.0],
                     past_subgoals=past_subgoals, **SMALL)
    other.networks["high_level"].load_state_dict(agent.networks["high_level"].state_dict())
    moved = other.predict_subgoal(observations[0], episode_start=np.array([True]))[0]
    assert np.abs(moved - proposals[0]).max() > 1e-4


def test_save_load_keeps_the_goal_and_predictions(tmp_path):
    data = sparse_data(2)
    agent = HDTAgent(data, seed=0, goal_dims=[0, 1], relative_subgoal=True,
                     subgoal_method="fixed_horizon", subgoal_options={"horizon": 5}, **SMALL)
    agent.learn(10)
    loaded = HDTAgent.load(agent.save(tmp_path / "goal"))
    assert loaded.data_stats.goal == agent.data_stats.goal
    assert loaded.config.goal_dims == [0, 1]
    for t, obs in enumerate(np.random.default_rng(4).normal(size=(7, 4))):
        start = np.array([t == 0])
        np.testing.assert_array_equal(agent.predict(obs, episode_start=start)[0],
                                      loaded.predict(obs, episode_start=start)[0])
    stats = {"max_episode_length": 20, "max_timestep": 1000, "max_return": 1.0}
    assert _data_stats("f", {**stats, "goal": [1, 2.5]}).goal == (1.0, 2.5)
    for bad in ("north", [], [1.0, float("nan")], [True]):
        with pytest.raises(AgentFileError, match="data_stats.goal"):
            _data_stats("f", {**stats, "goal": bad})


def test_snap_to_goal_proposes_the_goal_wherever_it_is_nearer_than_the_proposal():
    data = sparse_data(3)
    agent = HDTAgent(data, seed=0, goal_dims=[0, 1], past_subgoals="remove", **SMALL)
    agent.learn(10)
    goal = np.asarray(agent.data_stats.goal)
    snapping = HDTAgent(data, seed=0, goal_dims=[0, 1], past_subgoals="remove",
                        snap_to_goal=True, **SMALL)
    snapping.networks["high_level"].load_state_dict(agent.networks["high_level"].state_dict())
    rng = np.random.default_rng(5)
    # Far from the goal, and at a tenth of the way from the goal: both cases occur.
    observations = np.concatenate([rng.normal(size=(20, 4)) * 3,
                                   np.c_[goal + rng.normal(size=(20, 2)) * 0.1,
                                         rng.normal(size=(20, 2))]]).astype(np.float32)
    plain, _ = agent.predict_subgoal(observations, episode_start=np.ones(40, bool))
    snapped, _ = snapping.predict_subgoal(observations, episode_start=np.ones(40, bool))
    nearer = (np.linalg.norm(goal - observations[:, :2], axis=1)
              < np.linalg.norm(plain[:, :2] - observations[:, :2], axis=1))
    assert 0 < nearer.sum() < 40
    np.testing.assert_allclose(snapped[nearer, :2], np.broadcast_to(goal, (nearer.sum(), 2)),
                               rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(snapped[~nearer], plain[~nearer], rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(snapped[:, 2:], plain[:, 2:], rtol=1e-5, atol=1e-6)
    with pytest.raises(ValueError, match="snap_to_goal needs goal_dims"):
        HDTAgent(data, snap_to_goal=True, **SMALL)
    with pytest.raises(ValueError, match="snap_to_goal needs goal_dims"):
        HDTAgent(data, snap_to_goal=True, goal_dims=[0, 1], subgoal_dims=[1, 2], **SMALL)
