"""No lost work: a run saved at step N and resumed equals one uninterrupted run, bit for bit on
CPU; the same seed and data give the same weights and the same evaluation returns."""

import json
import zipfile

import pytest
import torch
from hdt_agent.zoo.datasets.pointmaze import make_env
from stable_baselines3.common.callbacks import CheckpointCallback
from stable_baselines3.common.evaluation import evaluate_policy
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env import DummyVecEnv

from hdt_agent import HDTAgent, WindowSampler

# Dropout on, and the warm-up still running at the checkpoint: every piece of training state
# (weights, AdamW moments, warm-up position, sampler RNG, torch RNG) changes the result.
TINY = dict(batch_size=16, context_length=5, embed_dim=32, n_layers=1, dropout=0.1,
            learning_rate=1e-3, warmup_steps=50)
N = 15



def assert_same_training_state(a, b):
    assert (a.num_timesteps, a._n_updates) == (b.num_timesteps, b._n_updates)
    for name in a.networks:
        for key, value in a.networks[name].state_dict().items():
            assert torch.equal(value, b.networks[name].state_dict()[key]), (name, key)
        state_a, state_b = a.optimizers[name].state_dict(), b.optimizers[name].state_dict()
        for index, values in state_a["state"].items():
            for key, value in values.items():
                assert torch.equal(value, state_b["state"][index][key]), (name, index, key)


def weights_equal(a, b):
    return all(torch.equal(value, b.networks[name].state_dict()[key])
               for name in a.networks for key, value in a.networks[name].state_dict().items())


@pytest.fixture(scope="module")
def uninterrupted(tmp_path_factory, random_dataset):
    """One run of 2N steps that leaves a checkpoint at step N on the way."""
    folder = tmp_path_factory.mktemp("checkpoints")
    agent = HDTAgent(random_dataset(), seed=0, **TINY)
    agent.learn(2 * N, callback=CheckpointCallback(save_freq=N, save_path=str(folder)))
    return agent, folder / f"rl_model_{N}_steps.zip"


def test_resumed_run_is_bit_identical(uninterrupted, tmp_path, random_dataset):
    full, checkpoint = uninterrupted
    resumed = HDTAgent.load(checkpoint, dataset=random_dataset(), device="cpu")
    assert (resumed.num_timesteps, resumed._n_updates) == (N, N)
    # Other work between loading and training must not matter: the RNG streams resume in learn.
    HDTAgent(random_dataset(), seed=123, **TINY).learn(2)
    resumed.learn(N, reset_num_timesteps=False)
    assert_same_training_state(full, resumed)

    # Saving a loaded agent before it trains keeps the saved RNG states, and set_random_dataset()
    # after loading works like load(dataset=...).
    again = HDTAgent.load(HDTAgent.load(checkpoint).save(tmp_path / "resaved"), device="cpu")
    again.set_dataset(random_dataset())
    again.learn(N, reset_num_timesteps=False)
    assert_same_training_state(full, again)


def test_without_the_rng_state_the_run_differs(uninterrupted, tmp_path, random_dataset):
    """What the saved RNG states buy: a file without them resumes, but not exactly."""
    full, checkpoint = uninterrupted
    with zipfile.ZipFile(checkpoint) as archive:
        content = {name: archive.read(name) for name in archive.namelist()}
    meta = json.loads(content["metadata.json"])
    del meta["rng"]
    content["metadata.json"] = json.dumps(meta).encode()
    old_style = tmp_path / "no_rng.zip"
    with zipfile.ZipFile(old_style, "w") as archive:
        for name, data in content.items():
            archive.writestr(name, data)
    resumed = HDTAgent.load(old_style, dataset=random_dataset(), device="cpu")
    resumed.learn(N, reset_num_timesteps=False)
    assert resumed._n_updates == full._n_updates
    assert not weights_equal(full, resumed)


def test_same_seed_same_weights_and_same_evaluation_returns(umaze_dataset):
    def run(seed):
        agent = HDTAgent(umaze_dataset, seed=seed, **TINY)
        agent.learn(N)
        env = DummyVecEnv([lambda: Monitor(make_env("umaze", continuing_task=False))])
        env.seed(7)
        returns, lengths = evaluate_policy(agent, env, n_eval_episodes=2,
                                           return_episode_rewards=True)
        return agent, returns, lengths

    a, returns_a, lengths_a = run(3)
    b, returns_b, lengths_b = run(3)
    assert weights_equal(a, b)
    assert (returns_a, lengths_a) == (returns_b, lengths_b)
    c = HDTAgent(umaze_dataset, seed=4, **TINY)
    assert not weights_equal(a, c)


def test_sampler_rng_state_is_json_and_continues_the_stream(random_dataset):
    data = random_dataset()
    sampler = WindowSampler(data, 5, seed=0)
    sampler.sample(8)
    state = json.loads(json.dumps(sampler.get_rng_state()))
    expected = sampler.sample(8)
    other = WindowSampler(data, 5, seed=99)
    other.set_rng_state(state)
    for x, y in zip(expected, other.sample(8), strict=True):
        assert torch.equal(x, y)
    with pytest.raises(ValueError, match="not a PCG64 generator state"):
        other.set_rng_state({"bit_generator": "MT19937", "state": {}})
    with pytest.raises(ValueError, match="malformed PCG64 state"):
        other.set_rng_state({**state, "state": {"state": "x", "inc": 1}})
