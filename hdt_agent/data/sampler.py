"""K-step training windows, gathered with vectorised numpy indexing.

A window is drawn by its *last* step: every window is exactly a context the agent sees at test
time (the current step last, up to K-1 steps of history before it), and early steps of an
episode give short windows. Short windows are padded on the left, for every field alike:
states, actions, sub-goals, returns-to-go and timesteps are zero there and ``mask`` is False.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, NamedTuple

import numpy as np
import torch

from hdt_agent.data.trajectories import TrajectoryDataset

__all__ = ["Batch", "WindowSampler"]


class Batch(NamedTuple):
    """A batch of left-padded windows. Shapes use B = batch size, K = context length."""

    states: torch.Tensor  # (B, K, obs_dim) float32, normalised
    actions: torch.Tensor  # (B, K, act_dim) float32
    subgoals: torch.Tensor  # (B, K, obs_dim) float32, normalised like states (zeros if unlabelled)
    returns_to_go: torch.Tensor  # (B, K, 1) float32, divided by rtg_scale
    timesteps: torch.Tensor  # (B, K) int64, step index within the episode
    mask: torch.Tensor  # (B, K) bool, True on real steps
    goals: torch.Tensor  # (B, K, obs_dim) float32, normalised like states (zeros if unlabelled)
    episode_returns: torch.Tensor  # (B,) float32, the undiscounted return of each window's episode


class WindowSampler:
    """Samples batches of K-step windows from a :class:`TrajectoryDataset`.

    :param dataset: the trajectories.
    :param context_length: K, the number of steps per window.
    :param subgoal_indices: per step, the row in ``dataset.observations`` of its sub-goal (from
        :meth:`TrajectoryDataset.subgoal_indices`); ``None`` leaves sub-goals at zero.
    :param rtg_scale: returns-to-go are divided by this (the original DT's ``scale``).
    :param sampling: ``"length"`` picks episodes in proportion to their length (every step
        equally likely to end a window, as the original DT); ``"uniform"`` picks episodes
        uniformly, then a step within.
    :param seed: seed of the sampler's own generator, for reproducible batches.
    :param device: where the batch tensors go.
    """

    def __init__(
        self,
        dataset: TrajectoryDataset,
        context_length: int = 20,
        subgoal_indices: np.ndarray | None = None,
        goal_indices: np.ndarray | None = None,
        rtg_scale: float = 1.0,
        sampling: str = "length",
        seed: int | None = None,
        device: torch.device | str = "cpu",
    ) -> None:
        if context_length < 1:
            raise ValueError(f"context_length must be >= 1, got {context_length}")
        if sampling not in ("length", "uniform"):
            raise ValueError(f"sampling must be 'length' or 'uniform', got {sampling!r}")
        for name, rows in (("subgoal_indices", subgoal_indices), ("goal_indices", goal_indices)):
            if rows is not None and np.shape(rows) != (len(dataset),):
                raise ValueError(f"{name} has shape {np.shape(rows)}, want ({len(dataset)},)")
        self.dataset = dataset
        self.sampling = sampling
        self.device = torch.device(device)
        self.rng = np.random.default_rng(seed)
        self._episode_of_step = dataset.episode_of_step()
        self._state_rows = dataset.observation_rows()
        self._timesteps = np.arange(len(dataset)) - dataset.step_starts[self._episode_of_step]
        self._subgoal_rows = subgoal_indices
        self._goal_rows = goal_indices
        self._rtg = dataset.returns_to_go() / rtg_scale
        self._episode_returns = dataset.episode_returns()
        self._offsets = np.arange(-context_length + 1, 1)

    def _last_steps(self, n: int) -> np.ndarray:
        if self.sampling == "length":
            return self.rng.integers(0, len(self.dataset), size=n)
        episodes = self.rng.integers(0, self.dataset.num_episodes, size=n)
        within = (self.rng.random(n) * self.dataset.episode_lengths[episodes]).astype(np.int64)
        return self.dataset.step_starts[episodes] + within

    def windows(self, last_steps: np.ndarray) -> Batch:
        """The windows ending at the given global step indices, as a :class:`Batch`."""
        data = self.dataset
        first = data.step_starts[self._episode_of_step[last_steps]]
        steps = last_steps[:, None] + self._offsets  # (B, K)
        mask = steps >= first[:, None]
        steps = np.where(mask, steps, first[:, None])
        real = mask[..., None]

        states = data.normalize(data.observations[self._state_rows[steps]]) * real

        def gather(rows: np.ndarray | None) -> np.ndarray:
            if rows is None:
                return np.zeros_like(states)
            return data.normalize(data.observations[rows[steps]]) * real

        subgoals, goals = gather(self._subgoal_rows), gather(self._goal_rows)
        actions = data.actions[steps] * real
        rtg = (self._rtg[steps] * mask)[..., None]
        timesteps = self._timesteps[steps] * mask

        def tensor(array: np.ndarray, dtype: torch.dtype) -> torch.Tensor:
            return torch.from_numpy(np.ascontiguousarray(array)).to(self.device, dtype)

        return Batch(
            states=tensor(states, torch.float32),
            actions=tensor(actions, torch.float32),
            subgoals=tensor(subgoals, torch.float32),
            returns_to_go=tensor(rtg, torch.float32),
            timesteps=tensor(timesteps, torch.int64),
            mask=tensor(mask, torch.bool),
            goals=tensor(goals, torch.float32),
            episode_returns=tensor(self._episode_returns[self._episode_of_step[last_steps]],
                                   torch.float32),
        )

    def sample(self, batch_size: int = 64) -> Batch:
        """A batch of ``batch_size`` random windows."""
        return self.windows(self._last_steps(batch_size))

    def get_rng_state(self) -> dict[str, Any]:
        """The state of the sampler's generator, as plain JSON data (to resume training)."""
        return dict(self.rng.bit_generator.state)  # a fresh dict (numpy types it a Mapping)

    @staticmethod
    def check_rng_state(state: Any) -> None:
        """Check that ``state`` is a generator state :meth:`set_rng_state` accepts.

        :param state: a value returned by :meth:`get_rng_state`, perhaps read from a file.
        :raises ValueError: if it is not.
        """
        _set_generator_state(np.random.default_rng(), state)

    def set_rng_state(self, state: Mapping[str, Any]) -> None:
        """Continue from a state returned by :meth:`get_rng_state`.

        :param state: numpy's ``bit_generator.state`` of a generator of the sampler's kind.
        :raises ValueError: if ``state`` is not such a state.
        """
        _set_generator_state(self.rng, state)


def _set_generator_state(generator: np.random.Generator, state: Any) -> None:
    kind = type(generator.bit_generator).__name__
    if not isinstance(state, Mapping) or state.get("bit_generator") != kind:
        raise ValueError(f"not a {kind} generator state: {state!r:.200}")
    try:
        generator.bit_generator.state = dict(state)
    except (TypeError, KeyError, OverflowError) as error:
        raise ValueError(f"malformed {kind} state ({type(error).__name__}: {error})") from None
