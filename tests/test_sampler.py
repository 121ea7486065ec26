"""Window sampler: every field of every window against a per-sample reference."""

import numpy as np
import pytest
import torch
from gymnasium import spaces
from hypothesis import given, settings
from hypothesis import strategies as st

from hdt_agent.data import TrajectoryDataset, WindowSampler


def make_dataset(lengths, seed=0):
    rng = np.random.default_rng(seed)
    episodes = [{"observations": rng.normal(size=(T + 1, 3)), "actions": rng.uniform(-1, 1, (T, 2)),
                 "rewards": rng.integers(0, 3, T).astype(float)} for T in lengths]
    return TrajectoryDataset.from_episodes(
        episodes, spaces.Box(-np.inf, np.inf, (3,)), spaces.Box(-1, 1, (2,)))


def reference_window(data, labels, last_step, K, rtg_scale):
    """One window built the slow, obvious way: walk back from the last step, pad on the left."""
    episode = int(np.searchsorted(data.step_starts, last_step, side="right") - 1)
    ep = data.episode(episode)
    t_last = last_step - data.step_starts[episode]
    first = max(0, t_last - K + 1)
    n_pad = K - (t_last - first + 1)
    rtg = [ep.rewards[t:].sum() / rtg_scale for t in range(first, t_last + 1)]
    goals = data.observations[labels[data.step_starts[episode] + np.arange(first, t_last + 1)]]
    pad = lambda x, width: np.concatenate([np.zeros((n_pad, width)), np.reshape(x, (-1, width))])  # noqa: E731
    return {
        "states": pad(data.normalize(ep.observations[first : t_last + 1]), 3),
        "actions": pad(ep.actions[first : t_last + 1], 2),
        "subgoals": pad(data.normalize(goals), 3),
        "returns_to_go": pad(rtg, 1),
        "timesteps": np.concatenate([np.zeros(n_pad), np.arange(first, t_last + 1)]),
        "mask": np.arange(K) >= n_pad,
    }


@settings(max_examples=40, deadline=None)
@given(st.lists(st.integers(1, 30), min_size=1, max_size=6), st.integers(1, 12),
       st.integers(0, 2**16))
def test_every_window_matches_the_reference(lengths, K, seed):
    data = make_dataset(lengths, seed)
    labels = data.subgoal_indices()
    sampler = WindowSampler(data, K, labels, rtg_scale=2.0, seed=seed)
    last_steps = np.arange(len(data))
    batch = sampler.windows(last_steps)
    for row, last in enumerate(last_steps):
        expected = reference_window(data, labels, last, K, 2.0)
        for name, value in expected.items():
            np.testing.assert_allclose(getattr(batch, name)[row].numpy().reshape(value.shape),
                                       value, rtol=1e-5, atol=1e-6, err_msg=name)


def test_batch_types_shapes_and_left_padding():
    data = make_dataset([3, 50])
    batch = WindowSampler(data, 20, data.subgoal_indices(), seed=0).sample(64)
    assert batch.states.shape == (64, 20, 3) and batch.states.dtype == torch.float32
    assert batch.actions.shape == (64, 20, 2)
    assert batch.returns_to_go.shape == (64, 20, 1)
    assert batch.timesteps.dtype == torch.int64 and batch.mask.dtype == torch.bool
    # The last token is always real; padding is a prefix.
    assert batch.mask[:, -1].all()
    assert (batch.mask.int().diff(dim=1) >= 0).all()


def test_seeded_batches_are_reproducible():
    data = make_dataset([10, 20, 30])
    a = WindowSampler(data, 5, seed=3).sample(16)
    b = WindowSampler(data, 5, seed=3).sample(16)
    for x, y in zip(a, b, strict=True):
        assert torch.equal(x, y)


def test_length_proportional_and_uniform_sampling():
    data = make_dataset([10, 90])
    n = 20_000
    long_share = {}
    for mode in ("length", "uniform"):
        sampler = WindowSampler(data, 1, sampling=mode, seed=0)
        last = sampler._last_steps(n)
        long_share[mode] = np.mean(last >= 10)
    assert long_share["length"] == pytest.approx(0.9, abs=0.02)
    assert long_share["uniform"] == pytest.approx(0.5, abs=0.02)


def test_bad_arguments():
    data = make_dataset([5])
    with pytest.raises(ValueError, match="context_length"):
        WindowSampler(data, 0)
    with pytest.raises(ValueError, match="sampling"):
        WindowSampler(data, 5, sampling="nope")
    with pytest.raises(ValueError, match="subgoal_indices has shape"):
        WindowSampler(data, 5, subgoal_indices=np.zeros(3, int))
