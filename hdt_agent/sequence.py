"""What the transformer agents (HDT's two levels, the decision transformer) share.

:class:`SequenceConfig` holds the trunk's hyper-parameters and the options that decide which
inputs a policy can lean on; :class:`SequenceAgent` turns a sampled :class:`Batch` into each
network's :class:`LevelBatch` (inputs, timesteps, target, mask), so that training and
:func:`hdt_agent.diagnostics.input_reliance` read the very same tensors.

**Past actions.** A policy that sees its own previous actions can copy them: on maze data whose
actions have lag-1 correlation 0.87, HDT's low level learnt to repeat its last action and
ignored the sub-goal (shuffling the sub-goal left its loss unchanged). ``past_actions="remove"``
drops the action tokens, so the state and the sub-goal (or return) must explain the action;
``action_dropout=p`` keeps them but zeroes each past action with probability p in training.

**Timesteps.** ``timestep_mode="episode"`` (the original DT's) embeds the step index within
the episode, clamped to the longest training episode: an evaluation episode longer than all
of the data reuses the last trained embedding instead of embeddings training never touched.
``"window"`` embeds the steps since the context's first step (0 to K-1), the same in training
and acting whatever the episode's length; right for data cut from one continuing run (D4RL's
maze2d), where the step index within an "episode" means nothing.
"""

from __future__ import annotations

import dataclasses
from typing import NamedTuple

import torch

from hdt_agent.base import OfflineAgent, OfflineConfig, RolloutContext
from hdt_agent.data import Batch
from hdt_agent.models import TrunkConfig

__all__ = ["LevelBatch", "SequenceAgent", "SequenceConfig", "masked_mse"]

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


class LevelBatch(NamedTuple):
    """What one network trains on: its token inputs, timesteps, target and loss mask."""

    inputs: dict[str, torch.Tensor]  # per token family, (B, K, width)
    timesteps: torch.Tensor  # (B, K) int64, as the network embeds them
    target: torch.Tensor  # (B, K, out_dim)
    mask: torch.Tensor  # (B, K) bool, the steps the loss counts
    padding: torch.Tensor  # (B, K) bool, True on real steps (what attention may see)


def masked_mse(prediction: torch.Tensor, target: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """Mean squared error over the masked steps of a batch of windows (0 when none is)."""
    squared = ((prediction - target) ** 2).mean(dim=-1)  # (B, K)
    return (squared * mask).sum() / mask.sum().clamp(min=1)


class SequenceAgent(OfflineAgent):
    """An :class:`OfflineAgent` made of :class:`~hdt_agent.models.TokenSequenceModel` networks.

    Subclasses implement :meth:`_level_batches`; training, diagnostics and acting then share
    the timestep mode and the past-action options.
    """

    config_class = SequenceConfig

    def _trunk_config(self) -> TrunkConfig:
        c = self.config
        return TrunkConfig(embed_dim=c.embed_dim, n_layers=c.n_layers, n_heads=c.n_heads,
                           dropout=c.dropout, max_timestep=self.data_stats["max_timestep"])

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
        return timesteps.clamp(max=self.data_stats["max_episode_length"] - 1)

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

    def _level_loss(self, name: str, level: LevelBatch) -> torch.Tensor:
        """Network ``name``'s masked mean squared error on ``level``."""
        prediction = self.networks[name](level.inputs, level.timesteps, level.padding)
        return masked_mse(prediction, level.target, level.mask)

    def _train_step(self, batch: Batch) -> dict[str, float]:
        logs = {}
        for name, level in self._level_batches(batch).items():
            loss = self._level_loss(name, level)
            logs[f"{name}_loss"] = loss.item()
            logs[f"{name}_grad_norm"] = self._update(name, loss)
        return logs

    def _predict_current(self, name: str, context: RolloutContext,
                         inputs: dict[str, torch.Tensor]) -> torch.Tensor:
        net = self.networks[name]
        if name not in context.caches:
            context.caches[name] = net.new_cache(context.n_envs, context.mask.shape[1])
        inputs = {k: inputs[k] for k in net.token_names}
        return net.act(inputs, self._model_timesteps(context.timesteps, context.mask),
                       context.mask, context.fresh, context.caches[name])
