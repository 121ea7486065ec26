"""The offline RL peers (d3rlpy's IQL, TD3+BC, ReBRAC, CQL as zoo agents): their transitions
against hand-computed ones, save -> load -> the same actions, resuming bit for bit, a policy
that learns, and runs through the benchmark command."""

import dataclasses
import json

import numpy as np
import pytest
import torch
from gymnasium import spaces

pytest.importorskip("d3rlpy")

from hdt_agent.zoo.__main__ import main as zoo_main  # noqa: E402
from hdt_agent.zoo.peers import (  # noqa: E402
    CQLAgent,
    IQLAgent,
    ReBRACAgent,
    TD3BCAgent,
    TransitionSampler,
)
from hdt_agent.zoo.runs import run_dir  # noqa: E402
from hdt_agent.zoo.variants import ALGOS  # noqa: E402

from hdt_agent import TrajectoryDataset  # noqa: E402

DATASET = "test/pointmaze/umaze-v0"
SMALL = {"batch_size": 8, "hidden_sizes": [16]}
PEERS = [IQLAgent, TD3BCAgent, ReBRACAgent, CQLAgent]


def two_episodes(action_space=None):
    """Episode 0: 3 steps, truncated; episode 1: 2 steps, terminated. Observations are
    (10 * episode + row, -row), actions lie in [0, 2]; rewards 1, 2, 3 and 3, 6."""
    episodes = [{"observations": np.array([[10.0 * e + i, -i] for i in range(n + 1)]),
                 "actions": np.array([[0.5 * i] for i in range(n)]),
                 "rewards": np.arange(1.0, n + 1.0) * (2 * e + 1),
                 "terminations": np.arange(n) == n - 1 if e else np.zeros(n, bool),
                 "truncations": np.zeros(n, bool) if e else np.arange(n) == n - 1}
                for e, n in ((0, 3), (1, 2))]
    box = spaces.Box(-np.inf, np.inf, (2,), np.float32)
    return TrajectoryDataset.from_episodes(
        episodes, box, action_space or spaces.Box(0.0, 2.0, (1,), np.float32))


def test_transitions_match_the_hand_computed_ones():
    data = two_episodes()
    sampler = TransitionSampler(data, reward_scale=2.0, reward_shift=-1.0,
                                action_low=np.array([0.0]), action_high=np.array([2.0]))
    batch = sampler.transitions_at(np.arange(5))
    raw = np.array([[0, 0], [1, -1], [2, -2], [10, 0], [11, -1]], dtype=np.float32)
    after = np.array([[1, -1], [2, -2], [3, -3], [11, -1], [12, -2]], dtype=np.float32)
    mean, std = data.state_mean, data.state_std
    np.testing.assert_allclose(batch.observations.numpy(), (raw - mean) / std, rtol=1e-6)
    # The truncated episode's last step keeps its real next observation ([3, -3]).
    np.testing.assert_allclose(batch.next_observations.numpy(), (after - mean) / std, rtol=1e-6)
    # Actions 0, 0.5, 1 of [0, 2] are -1, -0.5, 0 of [-1, 1]; the next action is 0 after an
    # episode's last step.
    np.testing.assert_allclose(batch.actions.numpy()[:, 0], [-1, -0.5, 0, -1, -0.5])
    np.testing.assert_allclose(batch.next_actions.numpy()[:, 0], [-0.5, 0, 0, -0.5, 0])
    # Rewards 1, 2, 3 and 3, 6, times 2 minus 1; only episode 1's last step terminates.
    np.testing.assert_allclose(batch.rewards.numpy()[:, 0], [1, 3, 5, 5, 11])
    np.testing.assert_array_equal(batch.terminals.numpy()[:, 0], [0, 0, 0, 0, 1])
    assert batch.rewards.shape == batch.intervals.shape == (5, 1)


def test_returns_normalisation_is_iqls():
    # Episode returns 6 and 9: rewards times 1000 / 3, then the shift.
    agent = IQLAgent(two_episodes(), seed=0, reward_normalisation="returns", reward_shift=-1.0,
                     **SMALL)
    np.testing.assert_allclose(agent.transitions.rewards,
                               np.array([1, 2, 3, 3, 6]) * 1000 / 3 - 1.0, rtol=1e-6)


@pytest.mark.parametrize("agent_class", PEERS)
def test_save_load_acts_the_same_and_resumes_bit_for_bit(umaze_dataset, tmp_path, agent_class):
    straight = agent_class(umaze_dataset, seed=3, **SMALL).learn(6)
    first = agent_class(umaze_dataset, seed=3, **SMALL).learn(3)
    resumed = agent_class.load(first.save(tmp_path / "half"), dataset=umaze_dataset)
    resumed.learn(3, reset_num_timesteps=False)
    rng = np.random.default_rng(0)
    observations = {key: rng.normal(size=(7, *box.shape))
                    for key, box in straight.observation_space.spaces.items()}
    loaded = agent_class.load(straight.save(tmp_path / "agent"))
    actions = [agent.predict(observations)[0] for agent in (straight, loaded, resumed)]
    np.testing.assert_array_equal(actions[0], actions[1])
    np.testing.assert_array_equal(actions[0], actions[2])
    for name, net in straight.networks.items():
        for key, value in net.state_dict().items():
            assert torch.equal(value, resumed.networks[name].state_dict()[key]), (name, key)
    assert resumed.num_timesteps == 6 and actions[0].shape == (7, 2)
    assert np.all(np.abs(actions[0]) <= 1.0)


def test_actions_come_back_in_the_action_spaces_bounds():
    agent = TD3BCAgent(two_episodes(), seed=0, **SMALL).learn(2)
    actions, _ = agent.predict(np.random.default_rng(1).normal(size=(50, 2)) * 5)
    assert actions.min() >= 0.0 and actions.max() <= 2.0


def test_an_unbounded_action_space_is_refused():
    data = two_episodes(spaces.Box(-np.inf, np.inf, (1,), np.float32))
    with pytest.raises(ValueError, match="bounded action space"):
        IQLAgent(data, **SMALL)


@pytest.mark.parametrize("bad,message", [({"context_length": 4}, "context_length must be 1"),
                                         ({"warmup_steps": 10}, "warmup_steps must be 0"),
                                         ({"reward_normalisation": "max"}, "one of"),
                                         ({"hidden_sizes": []}, "hidden_sizes")])
def test_options_d3rlpy_does_not_have_are_refused(bad, message):
    with pytest.raises(ValueError, match=message):
        IQLAgent(two_episodes(), **bad)


@pytest.mark.parametrize("agent_class", [TD3BCAgent, IQLAgent])
def test_a_peer_learns_a_state_dependent_action(agent_class):
    # One-step episodes whose action is 0.8 times the sign of the state, each rewarded 1: the
    # Q-function is flat on the data, so TD3+BC's BC term and IQL's equal weights teach it.
    states = np.random.default_rng(0).uniform(-1, 1, size=200)
    episodes = [{"observations": np.array([[s], [s]]), "actions": np.array([[0.8 * np.sign(s)]]),
                 "rewards": np.array([1.0]), "terminations": np.array([True])} for s in states]
    box = spaces.Box(-1, 1, (1,), np.float32)
    agent = agent_class(TrajectoryDataset.from_episodes(episodes, box, box), seed=0,
                        batch_size=64).learn(300)
    actions, _ = agent.predict(np.array([[-0.8], [-0.4], [0.4], [0.8]], dtype=np.float32))
    np.testing.assert_allclose(actions[:, 0], [-0.8, -0.8, 0.8, 0.8], atol=0.25)


def test_each_peer_runs_through_the_benchmark(umaze_dataset, tmp_path, monkeypatch):
    peers = ["iql", "td3bc", "rebrac", "cql"]
    for name in peers:
        monkeypatch.setitem(ALGOS, name, dataclasses.replace(ALGOS[name], overrides=SMALL))
    zoo_main(["benchmark", "--algos", *peers, "--datasets", DATASET, "--steps", "4",
              "--jobs", "1", "--eval-freq", "2", "--eval-episodes", "2",
              "--root", str(tmp_path / "runs"), "--results", str(tmp_path / "results")])
    table = (tmp_path / "results" / "RESULTS.md").read_text()
    for name in peers:
        folder = run_dir(tmp_path / "runs", name, DATASET, 0)
        result = json.loads((folder / "result.json").read_text())
        assert result["steps"] == 4 and [step for step, _ in result["curve"]] == [2, 4]
        evaluations = [json.loads(line) for line in
                       (folder / "evaluations.jsonl").read_text().splitlines()]
        assert [len(e["returns"]) for e in evaluations] == [2, 2]
        named = json.loads((folder / "config.json").read_text())["hyperparameters"]
        assert {key: named[key] for key in SMALL} == SMALL
        seconds = json.loads((folder / "timings.json").read_text())["train"]
        assert f"| {DATASET} | {name} | 1 | 4 | {seconds:.0f} |" in table
    assert "| seeds | steps | train s | best return |" in table
    # Their records copy and remake the same rows without the runs.
    zoo_main(["summarize", str(tmp_path / "runs"), "--records", str(tmp_path / "records"),
              "--results", str(tmp_path / "again")])
    again = (tmp_path / "again" / "RESULTS.md").read_text()
    assert all(row in again for row in table.splitlines() if row.startswith(f"| {DATASET} |"))
