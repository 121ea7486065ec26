"""HDTAgent: the Hierarchical Decision Transformer (Correia & Alexandre), SB3-style.

Training (the paper's Algorithm 1): label every step with its sub-goal offline, then on each
sampled batch update the high level (predict the sub-goal from the states so far) and the low
level (predict the action from sub-goals and states so far), each with its own AdamW. At test
time the high level predicts a sub-goal every step from its own past predictions, and the low
level acts on them; no reward or target return is needed.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np
import torch

from hdt_agent.base import OfflineAgent, OfflineConfig, RolloutContext
from hdt_agent.data import Batch, TrajectoryDataset, WindowSampler
from hdt_agent.models import TokenSequenceModel, TrunkConfig
from hdt_agent.returns import ReturnConditionedMixin

__all__ = ["HDTConfig", "HDTAgent", "masked_mse"]


@dataclasses.dataclass
class HDTConfig(OfflineConfig):
    """HDT's hyper-parameters; defaults are the original DT's and the HDT authors'."""

    embed_dim: int = 128  # token width of both transformers
    n_layers: int = 3  # blocks per transformer
    n_heads: int = 1  # attention heads
    dropout: float = 0.1  # embeddings, attention and residuals
    subgoal_method: str = "reward_rate"  # selector name, see hdt_agent.subgoals.SELECTORS
    subgoal_options: dict[str, Any] = dataclasses.field(default_factory=dict)  # e.g. hold=False
    # The paper's "HDT with desired returns" (Table 2): a returns-to-go token in the low level.
    use_returns: bool = False
    target_return: float | str = "max"  # with use_returns: a number, "max" or "half"
    rtg_scale: float | None = None  # returns-to-go divisor; None: the dataset's best return


def masked_mse(prediction: torch.Tensor, target: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """Mean squared error over the real (unpadded) steps of a batch of windows."""
    squared = ((prediction - target) ** 2).mean(dim=-1)  # (B, K)
    return (squared * mask).sum() / mask.sum()


class HDTAgent(ReturnConditionedMixin, OfflineAgent):
    """Hierarchical Decision Transformer with Stable-Baselines3's verbs.

    :param dataset: demonstrations (Minari id or dataset, :class:`TrajectoryDataset`, or
        imitation-style trajectories); rewards are used only to label sub-goals.
    :param env: evaluation env; ``None`` recovers the Minari dataset's eval env.
    :param seed: random seed.
    :param device: ``"auto"``, ``"cpu"`` or ``"cuda"``.
    :param verbose: 1 prints training logs.
    :param tensorboard_log: TensorBoard folder.
    :param hyperparameters: fields of :class:`HDTConfig` (``batch_size``, ``context_length``,
        ``learning_rate``, ``warmup_steps``, ``embed_dim``, ``subgoal_method``, ...).

    Example::

        agent = HDTAgent.from_minari("hdt/pointmaze/umaze-v0", seed=0, warmup_steps=500)
        agent.learn(5_000, progress_bar=True)
        mean, std = evaluate_policy(agent, agent.get_env(), n_eval_episodes=20)
    """

    config_class = HDTConfig
    default_log_name = "HDT"

    def _low_level_inputs(self, fields: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
        names = ("rtg", "subgoal", "state", "action") if self.uses_returns else (
            "subgoal", "state", "action")
        return {name: fields[name] for name in names}

    def _trunk_config(self) -> TrunkConfig:
        c = self.config
        return TrunkConfig(embed_dim=c.embed_dim, n_layers=c.n_layers, n_heads=c.n_heads,
                           dropout=c.dropout, max_timestep=self.data_stats["max_timestep"])

    def _build_networks(self) -> dict[str, torch.nn.Module]:
        obs_dim = int(self.state_mean.shape[0])
        act_dim = int(np.prod(self.action_space.shape))
        low, high = self.action_space.low.reshape(-1), self.action_space.high.reshape(-1)
        bounded = bool(np.all(np.isfinite(low)) and np.all(np.isfinite(high)))
        trunk = self._trunk_config()
        low_tokens = self._context_widths()
        if not self.uses_returns:
            del low_tokens["rtg"]
        return {
            "high_level": TokenSequenceModel(
                {"state": obs_dim, "subgoal": obs_dim}, "state", obs_dim, trunk),
            "low_level": TokenSequenceModel(
                low_tokens, "state", act_dim, trunk,
                out_low=torch.as_tensor(low, dtype=torch.float32) if bounded else None,
                out_high=torch.as_tensor(high, dtype=torch.float32) if bounded else None),
        }

    def _make_sampler(self, data: TrajectoryDataset) -> WindowSampler:
        labels = data.subgoal_indices(self.config.subgoal_method, **self.config.subgoal_options)
        return WindowSampler(data, self.config.context_length, subgoal_indices=labels,
                             rtg_scale=self.data_stats["rtg_scale"],
                             sampling=self.config.sampling, seed=self.seed, device=self.device)

    def _train_step(self, batch: Batch) -> dict[str, float]:
        high, low = self.networks["high_level"], self.networks["low_level"]
        predicted_subgoals = high({"state": batch.states, "subgoal": batch.subgoals},
                                  batch.timesteps, batch.mask)
        high_loss = masked_mse(predicted_subgoals, batch.subgoals, batch.mask)
        high_norm = self._update("high_level", high_loss)
        # Teacher forcing: the low level learns from the labelled sub-goals, not predictions.
        predicted_actions = low(self._low_level_inputs(
            {"rtg": batch.returns_to_go, "subgoal": batch.subgoals, "state": batch.states,
             "action": batch.actions}), batch.timesteps, batch.mask)
        low_loss = masked_mse(predicted_actions, batch.actions, batch.mask)
        low_norm = self._update("low_level", low_loss)
        return {"high_level_loss": high_loss.item(), "low_level_loss": low_loss.item(),
                "high_level_grad_norm": high_norm, "low_level_grad_norm": low_norm}

    def _context_widths(self) -> dict[str, int]:
        obs_dim = int(self.state_mean.shape[0])
        return {"rtg": 1, "subgoal": obs_dim, "state": obs_dim,
                "action": int(np.prod(self.action_space.shape))}

    def _propose_subgoal(self, context: RolloutContext, states: torch.Tensor) -> torch.Tensor:
        """Push the new states and let the high level fill in their sub-goals."""
        if self.uses_returns:
            context.push(state=states, rtg=self._next_returns_to_go(context))
        else:
            context.push(state=states)
        f = context.fields
        subgoal = self._predict_current("high_level", context,
                                        {"state": f["state"], "subgoal": f["subgoal"]})
        context.set_last("subgoal", subgoal)
        return subgoal

    def _act(self, context: RolloutContext, states: torch.Tensor) -> torch.Tensor:
        self._propose_subgoal(context, states)
        actions = self._predict_current("low_level", context,
                                        self._low_level_inputs(context.fields))
        context.set_last("action", actions)
        return actions

    def predict_subgoal(
        self,
        observation: Any,
        state: RolloutContext | None = None,
        episode_start: np.ndarray | None = None,
    ) -> tuple[np.ndarray, RolloutContext]:
        """The high level's sub-goal for ``observation``, as a flat observation vector.

        Only the high level runs (sub-goals never depend on actions), so this costs about half
        of :meth:`predict`. The context's actions stay empty: advance one context with either
        ``predict`` or ``predict_subgoal``, not both.

        :param observation: one observation or a batch, as for :meth:`predict`.
        :param state: the context from the previous call (``None``: the agent's own).
        :param episode_start: per env, True where a new episode begins.
        :return: ``(subgoals, state)``: in the dataset's units (de-normalised), flattened like
            the observation space; (obs_dim,) unbatched, (n, obs_dim) batched.
        """
        subgoal, context, batched = self._advance(observation, state, episode_start,
                                                  self._propose_subgoal)
        subgoal = (subgoal * self.state_std + self.state_mean).cpu().numpy()
        return (subgoal if batched else subgoal[0]), context
