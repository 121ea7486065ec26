"""Acting with a moving average of the weights (ema_decay): the average against a hand-run
recurrence, training untouched by it, and files and resumed runs that keep it."""

import numpy as np
import pytest
import torch
from hdt_agent.zoo.agents import BCAgent, DTAgent
from stable_baselines3.common.callbacks import BaseCallback, CheckpointCallback

from hdt_agent import HDTAgent
from hdt_agent.averaging import average_rate

# ema_decay 0: the plain agent (HDT's default averages over ~100 steps).
TINY = dict(batch_size=16, context_length=5, embed_dim=32, n_layers=1, dropout=0.1,
            learning_rate=1e-3, warmup_steps=5, ema_decay=0.0)
N = 8



def observations():
    return np.random.default_rng(1).normal(size=(4, 3)).astype(np.float32)


def rollout(agent, steps=6):
    """Actions of 4 envs over a few steps, with the agent's own context."""
    agent.reset()
    obs, out = observations(), []
    for t in range(steps):
        actions, _ = agent.predict(obs + t, episode_start=np.full(4, t == 0))
        out.append(actions)
    return np.stack(out)


class RecordWeights(BaseCallback):
    """The trained weights after every gradient step, in float64."""

    def __init__(self):
        super().__init__()
        self.steps = []

    def _on_step(self) -> bool:
        self.steps.append({name: {k: v.double().clone() for k, v in net.state_dict().items()}
                           for name, net in self.model.networks.items()})
        return True


def test_average_rate_by_hand():
    assert average_rate(0.999, 1) == pytest.approx(2 / 11)
    assert average_rate(0.999, 1000) == pytest.approx(1001 / 1010)
    assert average_rate(0.999, 10**6) == 0.999
    assert average_rate(0.2, 3) == 0.2  # (1 + 3) / (10 + 3) is larger


def test_average_follows_the_recurrence_and_training_is_unchanged(random_dataset):
    plain = HDTAgent(random_dataset(), seed=0, **TINY)
    initial = {name: {k: v.double().clone() for k, v in net.state_dict().items()}
               for name, net in plain.networks.items()}
    plain.learn(N)
    averaged = HDTAgent(random_dataset(), seed=0, **{**TINY, "ema_decay": 0.9})
    record = RecordWeights()
    averaged.learn(N, callback=record)

    expected = initial
    for n, trained in enumerate(record.steps, start=1):
        d = average_rate(0.9, n)
        expected = {name: {k: d * expected[name][k] + (1 - d) * trained[name][k]
                           for k in trained[name]} for name in trained}
    for name, net in averaged.average.networks.items():
        for key, value in net.state_dict().items():
            torch.testing.assert_close(value.double(), expected[name][key], rtol=0, atol=1e-6)
        # The average is not the trained weights, and training did not see the average.
        assert not torch.equal(net.state_dict()["head.weight"],
                               averaged.networks[name].state_dict()["head.weight"])
        for key, value in averaged.networks[name].state_dict().items():
            assert torch.equal(value, plain.networks[name].state_dict()[key]), (name, key)

    # It acts with the average; with act_with_average off, exactly as the plain agent.
    with_average = rollout(averaged)
    averaged.act_with_average = False
    np.testing.assert_array_equal(rollout(averaged), rollout(plain))
    assert not np.allclose(with_average, rollout(plain))


@pytest.mark.filterwarnings("ignore:returns-to-go cannot be updated")
@pytest.mark.parametrize("agent_class", [HDTAgent, DTAgent, BCAgent])
def test_saved_average_acts_the_same_and_resumes_bit_identical(agent_class, tmp_path,
                                                                random_dataset):
    hyper = dict(ema_decay=0.8, batch_size=16, learning_rate=1e-3)
    if agent_class is not BCAgent:
        hyper.update(context_length=5, embed_dim=32, n_layers=1)
    full = agent_class(random_dataset(), seed=0, **hyper)
    full.learn(2 * N, callback=CheckpointCallback(save_freq=N, save_path=str(tmp_path)))
    loaded = agent_class.load(full.save(tmp_path / "full"), device="cpu")
    np.testing.assert_array_equal(rollout(loaded), rollout(full))

    resumed = agent_class.load(tmp_path / f"rl_model_{N}_steps.zip", dataset=random_dataset(),
                               device="cpu")
    resumed.learn(N, reset_num_timesteps=False)
    for name, net in full.average.networks.items():
        for key, value in net.state_dict().items():
            assert torch.equal(value, resumed.average.networks[name].state_dict()[key])
    np.testing.assert_array_equal(rollout(resumed), rollout(full))


def test_a_file_without_averages_has_none_and_bad_decays_are_refused(tmp_path, random_dataset):
    agent = HDTAgent(random_dataset(), seed=0, **TINY)
    assert agent.average is None
    assert set(HDTAgent.load(agent.save(tmp_path / "plain")).networks) == {"high_level",
                                                                          "low_level"}
    for bad in (1.0, -0.1):
        with pytest.raises(ValueError, match="ema_decay must be in"):
            HDTAgent(random_dataset(), **{**TINY, "ema_decay": bad})
