"""What the transformer agents (HDT's two levels, the decision transformer) share.

:class:`SequenceConfig` holds the trunk's hyper-parameters, the options that decide which
inputs a policy can lean on and the returns-to-go settings; :class:`SequenceAgent` builds the
returns-to-go statistics, counts them down at test time (:mod:`hdt_agent.returns`), and turns a
sampled :class:`Batch` into each network's :class:`LevelBatch` (inputs, timesteps, target,
mask), so that training and :func:`hdt_agent.diagnostics.input_reliance` read the very same
tensors. HDT and DT are short subclasses that name their tokens and targets.

**Past actions.** A policy that sees its own previous actions can copy them instead of reading
the state and the sub-goal, above all where actions change slowly from step to step (measured
in ``zoo/results/hierarchy/``). ``past_actions="remove"`` drops the action tokens, so the state
and the sub-goal (or return) must explain the action; ``action_dropout=p`` keeps them but
zeroes each past action with probability p in training.

**Timesteps.** ``timestep_mode="episode"`` (the original DT's) embeds the step index within
the episode, clamped to the longest training episode: an evaluation episode longer than all
of the data reuses the last trained embedding instead of embeddings training never touched.
``"window"`` embeds the steps since the context's first step (0 to K-1), the same in training
and acting whatever the episode's length; right for data cut from one continuing run (D4RL's
maze2d), where the step index within an "episode" means nothing.
"""

from __future__ import annotations

import contextlib
import dataclasses
import warnings
import weakref
from collections.abc import Callable, Iterator
from typing import Any, NamedTuple, TypeVar

import gymnasium as gym
import numpy as np
import torch
from stable_baselines3.common.vec_env import VecEnv

from hdt_agent.base import OfflineAgent
from hdt_agent.config import DataStats, OfflineConfig
from hdt_agent.data import Batch, TrajectoryDataset, WindowSampler
from hdt_agent.models import TokenSequenceModel, TrunkConfig, masked_mse
from hdt_agent.returns import RewardMemory, return_stats
from hdt_agent.rollout import RolloutContext

__all__ = ["LevelBatch", "SequenceAgent", "SequenceConfig", "SequenceConfigT"]

PAST_ACTIONS = ("keep", "remove")
TIMESTEP_MODES = ("episode", "window")


@dataclasses.dataclass
class SequenceConfig(OfflineConfig):
    """Hyper-parameters of a transformer agent; defaults are the original DT's."""

    embed_dim: int = 128  # token width
    n_layers: int = 3  # transformer blocks
    n_heads: int = 1  # attention heads
    dropout: float = 0.1  # embeddings, attention and residuals
    past_actions: str = "keep"  # "keep" or "remove" the policy's action tokens
    action_dropout: float = 0.0  # with "keep": chance each past action is zeroed in training
    timestep_mode: str = "episode"  # "episode" (clamped to the data) or "window"
    # Returns-to-go tokens (DT; the paper's "HDT with desired returns", Table 2).
    use_returns: bool = False
    target_return: float | str = "max"  # with use_returns: a number, "max" or "half"
    rtg_scale: float | None = None  # returns-to-go divisor; None: the dataset's best return

    def __post_init__(self) -> None:
        problems = []
        if self.past_actions not in PAST_ACTIONS:
            problems.append(f"past_actions must be one of {PAST_ACTIONS}, got "
                            f"{self.past_actions!r}")
        if not 0 <= self.action_dropout < 1:
            problems.append(f"action_dropout must be in [0, 1), got {self.action_dropout!r}")
        if self.action_dropout and self.past_actions == "remove":
            problems.append("action_dropout needs past_actions='keep'")
        if self.timestep_mode not in TIMESTEP_MODES:
            problems.append(f"timestep_mode must be one of {TIMESTEP_MODES}, got "
                            f"{self.timestep_mode!r}")
        if problems:
            raise ValueError(f"bad hyper-parameters for {type(self).__name__}: "
                             + "; ".join(problems))
        super().__post_init__()


SequenceConfigT = TypeVar("SequenceConfigT", bound=SequenceConfig)


class LevelBatch(NamedTuple):
    """What one network trains on: its token inputs, timesteps, target and loss mask."""

    inputs: dict[str, torch.Tensor]  # per token family, (B, K, width)
    timesteps: torch.Tensor  # (B, K) int64, as the network embeds them
    target: torch.Tensor  # (B, K, out_dim)
    mask: torch.Tensor  # (B, K) bool, the steps the loss counts
    padding: torch.Tensor  # (B, K) bool, True on real steps (what attention may see)


class SequenceAgent(OfflineAgent[SequenceConfigT]):
    """An :class:`OfflineAgent` made of :class:`~hdt_agent.models.TokenSequenceModel` networks.

    Subclasses implement :meth:`_level_batches` (and :meth:`_subgoal_labels` when they learn
    sub-goals); training, diagnostics and acting then share the timestep mode, the
    past-action options and the returns-to-go.
    """

    config_class = SequenceConfig

    def _setup(self, *args: Any, **kwargs: Any) -> None:
        super()._setup(*args, **kwargs)
        # The envs this agent wrapped, whose rewards predict() can find (see hdt_agent.returns).
        self._reward_memories: weakref.WeakSet[RewardMemory] = weakref.WeakSet()
        self._pending_rewards: np.ndarray | None = None  # the rewards of the current predict()
        self._warned_no_reward = False

    @property
    def uses_returns(self) -> bool:
        """Whether the policy is conditioned on returns-to-go (``config.use_returns``)."""
        return self.config.use_returns

    def _data_stats(self, data: TrajectoryDataset, config: SequenceConfigT,
                    env: Any) -> DataStats:
        stats = super()._data_stats(data, config, env)
        return dataclasses.replace(stats, **return_stats(config.target_return, config.rtg_scale,
                                                         stats.max_return))

    def _subgoal_labels(self, data: TrajectoryDataset) -> np.ndarray | None:
        """Each step's sub-goal row in ``data.observations`` (``None``: no sub-goals)."""
        return None

    def _goal_labels(self, data: TrajectoryDataset) -> np.ndarray | None:
        """Each step's goal row in ``data.observations`` (``None``: no goals)."""
        return None

    def _make_sampler(self, data: TrajectoryDataset, **labels: Any) -> WindowSampler:
        """Windows with the agent's sub-goal and goal labels, and returns-to-go scaled by the
        data statistics' ``rtg_scale``."""
        return super()._make_sampler(data, subgoal_indices=self._subgoal_labels(data),
                                     goal_indices=self._goal_labels(data),
                                     rtg_scale=self.data_stats.rtg_scale or 1.0, **labels)

    def wrap_env(self, env: gym.Env | VecEnv) -> VecEnv:
        """As :meth:`OfflineAgent.wrap_env`; the VecEnv also keeps its last rewards for
        :meth:`predict`."""
        wrapped = super().wrap_env(env)
        if not isinstance(wrapped, RewardMemory):
            wrapped = RewardMemory(wrapped)
        self._reward_memories.add(wrapped)
        return wrapped

    def predict(self, observation: Any, state: RolloutContext | None = None,
                episode_start: np.ndarray | None = None, deterministic: bool = True,
                reward: float | np.ndarray | None = None) -> tuple[np.ndarray, RolloutContext]:
        """As :meth:`OfflineAgent.predict`; ``reward`` is what the previous action earned (per
        env when batched). Inside SB3's loop on a wrapped env it is found automatically."""
        if reward is None and self.uses_returns:
            for memory in self._reward_memories:
                if memory.last_observation is observation:
                    reward = memory.last_rewards
                    break
        with self._given_rewards(reward):
            return super().predict(observation, state, episode_start, deterministic)

    @contextlib.contextmanager
    def _given_rewards(self, reward: float | np.ndarray | None) -> Iterator[None]:
        """What the previous step earned (per env), for the returns-to-go of this call only."""
        self._pending_rewards = None if reward is None else np.atleast_1d(
            np.asarray(reward, dtype=np.float32))
        try:
            yield
        finally:
            self._pending_rewards = None

    def _next_returns_to_go(self, context: RolloutContext) -> torch.Tensor:
        """(n, 1) scaled returns-to-go for the step about to be pushed into ``context``."""
        target_return, scale = self.data_stats.target_return, self.data_stats.rtg_scale
        if target_return is None or scale is None:  # set for every SequenceAgent's data
            raise RuntimeError("returns-to-go need data_stats.target_return and rtg_scale")
        target = target_return / scale
        previous = context.fields["rtg"][:, -1]
        fresh = ~context.mask.any(dim=1, keepdim=True)
        if self._pending_rewards is None:
            if not fresh.all() and not self._warned_no_reward:
                warnings.warn(
                    "returns-to-go cannot be updated: predict() got no reward. Evaluate on "
                    "agent.get_env() or agent.wrap_env(env), or pass predict(obs, reward=r).",
                    stacklevel=4)
                self._warned_no_reward = True
            earned = torch.zeros_like(previous)
        else:
            earned = torch.as_tensor(self._pending_rewards, device=previous.device).reshape(-1, 1)
            earned = earned / scale
        return torch.where(fresh, torch.full_like(previous, target), previous - earned)

    def _trunk_config(self) -> TrunkConfig:
        c = self.config
        return TrunkConfig(embed_dim=c.embed_dim, n_layers=c.n_layers, n_heads=c.n_heads,
                           dropout=c.dropout, max_timestep=self.data_stats.max_timestep)

    def _policy_tokens(self, tokens: dict[str, int]) -> dict[str, int]:
        """A policy's ``{token: width}`` without the action tokens when they are removed."""
        if self.config.past_actions == "remove":
            return {k: v for k, v in tokens.items() if k != "action"}
        return tokens

    def _model_timesteps(self, timesteps: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        """Episode timesteps (B, K) as the networks embed them (see the module's notes)."""
        if self.config.timestep_mode == "window":
            first = torch.where(mask, timesteps, timesteps.new_tensor(2**62)).min(dim=1).values
            return (timesteps - first[:, None]) * mask
        return timesteps.clamp(max=self.data_stats.max_episode_length - 1)

    def _past_actions(self, actions: torch.Tensor, training: bool) -> torch.Tensor:
        """The action tokens a policy sees: with ``action_dropout`` in training, each step's
        action zeroed with that probability."""
        p = self.config.action_dropout
        if not training or not p:
            return actions
        keep = torch.rand(actions.shape[:2], device=actions.device) >= p
        return actions * keep[..., None]

    def _level_batches(self, batch: Batch, training: bool = True) -> dict[str, LevelBatch]:
        """Per network, what it learns from ``batch`` (``training``: with training-only
        corruption such as action dropout)."""
        raise NotImplementedError

    def _loss_function(self, name: str) -> Callable[[torch.Tensor, torch.Tensor, torch.Tensor],
                                                    torch.Tensor]:
        """Network ``name``'s loss ``(prediction, target, mask) -> loss``: an action network's
        follows the action space (:meth:`~hdt_agent.base.OfflineAgent._action_loss`), any other
        (HDT's high level) is the masked mean squared error."""
        return self._action_loss if name in self.action_networks else masked_mse

    def _level_loss(self, name: str, level: LevelBatch,
                    network: torch.nn.Module | None = None) -> torch.Tensor:
        """Network ``name``'s masked loss on ``level`` (``network``: another module in its
        place, e.g. its weight average)."""
        network = self.networks[name] if network is None else network
        prediction = network(level.inputs, level.timesteps, level.padding)
        return self._loss_function(name)(prediction, level.target, level.mask)

    def _train_step(self, batch: Batch) -> dict[str, torch.Tensor]:
        logs = {}
        for name, level in self._level_batches(batch).items():
            with self.autocast():
                loss = self._level_loss(name, level)
            logs[f"{name}_loss"] = loss.detach()
            logs[f"{name}_grad_norm"] = self._update(name, loss)
        return logs

    def _token_model(self, name: str, acting: bool = False) -> TokenSequenceModel:
        """Network ``name`` (with ``acting``: as it acts, see :meth:`_acting_network`), which in
        a sequence agent is a :class:`~hdt_agent.models.TokenSequenceModel`."""
        net = self._acting_network(name) if acting else self.networks[name]
        if not isinstance(net, TokenSequenceModel):
            raise TypeError(f"{type(self).__name__}'s network {name!r} is a "
                            f"{type(net).__name__}, not a TokenSequenceModel")
        return net

    def _predict_current(self, name: str, context: RolloutContext,
                         inputs: dict[str, torch.Tensor]) -> torch.Tensor:
        net = self._token_model(name, acting=True)
        if name not in context.caches:
            context.caches[name] = net.new_cache(context.n_envs, context.mask.shape[1])
        inputs = {k: inputs[k] for k in net.token_names}
        return net.act(inputs, self._model_timesteps(context.timesteps, context.mask),
                       context.mask, context.fresh, context.caches[name])
