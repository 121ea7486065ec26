"""The comparison agents: the decision transformer and behavioural cloning.

Both are small subclasses of :class:`hdt_agent.OfflineAgent`, so they share HDT's data loading,
window sampler, training loop, logging, callbacks, ``predict`` contract and save format.
``DTAgent`` is HDT's trunk with return tokens instead of sub-goals; ``BCAgent`` is the paper's
MLP with two hidden layers.
"""

from __future__ import annotations

import dataclasses

import torch
from torch import nn

from hdt_agent.base import OfflineAgent
from hdt_agent.config import OfflineConfig
from hdt_agent.data import Batch
from hdt_agent.models import TokenSequenceModel, register_bounds, squash_to_bounds
from hdt_agent.rollout import RolloutContext
from hdt_agent.sequence import LevelBatch, SequenceAgent, SequenceConfig
from hdt_agent.spaces import action_bounds, action_width

__all__ = ["DTConfig", "DTAgent", "BCConfig", "BCAgent"]


@dataclasses.dataclass
class DTConfig(SequenceConfig):
    """Decision transformer hyper-parameters (the original DT's defaults)."""

    use_returns: bool = True  # False: the paper's "DT without desired returns" (Table 1)


class DTAgent(SequenceAgent):
    """Decision transformer: tokens (R_t, s_t, a_t), action read from the s_t token.

    Returns-to-go start at ``target_return`` and count down with the rewards earned; inside
    ``evaluate_policy`` they are read from the env the agent wrapped (see
    :mod:`hdt_agent.returns`), in a plain loop pass ``predict(obs, reward=r)``.

    :param dataset: demonstrations (as for :class:`~hdt_agent.HDTAgent`).
    :param config: a :class:`DTConfig`, whose fields the keyword hyper-parameters override.
    :param hyperparameters: fields of :class:`DTConfig`.

    Example::

        agent = DTAgent.from_minari("hdt/pointmaze/umaze-goal-v0", target_return="half")
        agent.learn(2_000)
        evaluate_policy(agent, agent.get_env(), n_eval_episodes=10)
    """

    config_class = DTConfig
    default_log_name = "DT"

    def _context_widths(self) -> dict[str, int]:
        widths = {"rtg": 1, "state": int(self.state_mean.shape[0]),
                  "action": action_width(self.action_space)}
        if not self.uses_returns:
            del widths["rtg"]
        return widths

    def _build_networks(self) -> dict[str, nn.Module]:
        widths = self._context_widths()
        return {"policy": TokenSequenceModel(self._policy_tokens(widths), "state",
                                             widths["action"], self._trunk_config(),
                                             **action_bounds(self.action_space))}

    def _level_batches(self, batch: Batch, training: bool = True) -> dict[str, LevelBatch]:
        inputs = {"rtg": batch.returns_to_go, "state": batch.states,
                  "action": self._past_actions(batch.actions, training)}
        names = self.networks["policy"].token_names
        return {"policy": LevelBatch({k: inputs[k] for k in names},
                                     self._model_timesteps(batch.timesteps, batch.mask),
                                     batch.actions, batch.mask, batch.mask)}

    def _act(self, context: RolloutContext, states: torch.Tensor) -> torch.Tensor:
        if self.uses_returns:
            context.push(state=states, rtg=self._next_returns_to_go(context))
        else:
            context.push(state=states)
        actions = self._chosen_actions(self._predict_current("policy", context,
                                                             context.fields))
        context.set_last("action", actions)
        return actions


@dataclasses.dataclass
class BCConfig(OfflineConfig):
    """Behavioural cloning: an MLP from the current state to the action."""

    context_length: int = 1  # BC sees only the current state
    hidden_size: int = 256  # width of both hidden layers
    dropout: float = 0.1
    learning_rate: float = 1e-4
    warmup_steps: int = 0  # no warm-up: an MLP trains stably from the first step


class BCPolicy(nn.Module):
    """MLP with two hidden layers; tanh to the action bounds when they are finite (logits for
    Discrete actions)."""

    def __init__(self, obs_dim: int, act_dim: int, hidden: int, dropout: float,
                 out_low: torch.Tensor | None, out_high: torch.Tensor | None) -> None:
        super().__init__()
        self.net = nn.Sequential(
            nn.Linear(obs_dim, hidden), nn.ReLU(), nn.Dropout(dropout),
            nn.Linear(hidden, hidden), nn.ReLU(), nn.Dropout(dropout),
            nn.Linear(hidden, act_dim))
        register_bounds(self, out_low, out_high)

    def forward(self, states: torch.Tensor) -> torch.Tensor:
        return squash_to_bounds(self, self.net(states))


class BCAgent(OfflineAgent):
    """Behavioural cloning (the paper's BC baseline) with the same verbs as HDTAgent.

    :param dataset: demonstrations (as for :class:`~hdt_agent.HDTAgent`).
    :param config: a :class:`BCConfig`, whose fields the keyword hyper-parameters override.
    :param hyperparameters: fields of :class:`BCConfig`.
    """

    config_class = BCConfig
    default_log_name = "BC"

    def _context_widths(self) -> dict[str, int]:
        return {"state": int(self.state_mean.shape[0])}

    def _build_networks(self) -> dict[str, nn.Module]:
        return {"policy": BCPolicy(int(self.state_mean.shape[0]),
                                   action_width(self.action_space),
                                   self.config.hidden_size, self.config.dropout,
                                   **action_bounds(self.action_space))}

    def _train_step(self, batch: Batch) -> dict[str, torch.Tensor]:
        with self.autocast():
            loss = self._action_loss(self.networks["policy"](batch.states), batch.actions,
                                     batch.mask)
        return {"policy_loss": loss.detach(), "policy_grad_norm": self._update("policy", loss)}

    def _act(self, context: RolloutContext, states: torch.Tensor) -> torch.Tensor:
        context.push(state=states)
        return self._chosen_actions(self._acting_network("policy")(states))
