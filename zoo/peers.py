"""The offline RL methods users would pick instead of HDT: d3rlpy's IQL, TD3+BC, ReBRAC and CQL
as zoo agents.

Each is a small :class:`~hdt_agent.OfflineAgent` subclass, so a peer trains through the zoo's
run folders, identities, checkpoints and grid workers and is evaluated by the zoo's own
evaluation code, exactly as HDT, DT and BC are. What is d3rlpy's is the method: its networks,
optimizers and one update (``impl.update``); the base class's loop draws the transitions
(:class:`TransitionSampler`, uniform over steps as d3rlpy's replay buffer, vectorised) and
saves d3rlpy's networks and optimizer states in the agent file (safetensors, no pickle).

The data reach d3rlpy as the zoo's other agents see them: states standardised with the data's
mean and std (TD3+BC's and ReBRAC's normalisation; d3rlpy's ``StandardObservationScaler``),
actions mapped from the action space's bounds to [-1, 1] (the tanh policies' range). Unlike
d3rlpy's own buffer, an episode's last step keeps its true next observation (a truncated
episode bootstraps from it). d3rlpy is an optional dependency (``EXTRAS=peers``).

    agent = IQLAgent.from_minari("hdt/hopper/medium-v0", reward_normalisation="returns")
    agent.learn(5_000)
    evaluate_policy(agent, agent.get_env(), n_eval_episodes=10)
"""

from __future__ import annotations

import abc
import dataclasses
import logging
import math
from typing import Any, TypeVar

import numpy as np
import torch
from gymnasium import spaces
from torch import nn

from hdt_agent.base import OfflineAgent
from hdt_agent.config import OfflineConfig
from hdt_agent.data import TrajectoryDataset, WindowSampler
from hdt_agent.rollout import RolloutContext

__all__ = ["d3rlpy_module", "PeerConfig", "PeerAgent", "TransitionSampler", "IQLConfig",
           "IQLAgent", "DelayedActorConfig", "TD3BCConfig", "TD3BCAgent", "ReBRACConfig",
           "ReBRACAgent", "CQLConfig", "CQLAgent"]


def d3rlpy_module(purpose: str) -> Any:
    """``import d3rlpy``, with its log lines quietened; an ImportError that says how to install
    it when it is missing.

    :param purpose: what needs it, for the message.
    """
    try:
        import d3rlpy
        import structlog
    except ImportError:
        raise ImportError(f"{purpose} needs d3rlpy: EXTRAS=peers scripts/install.sh (see "
                          "scripts/install.sh for the packages it goes in with)") from None
    structlog.configure(wrapper_class=structlog.make_filtering_bound_logger(logging.WARNING))
    return d3rlpy


REWARD_NORMALISATIONS = ("none", "returns")


@dataclasses.dataclass
class PeerConfig(OfflineConfig):
    """What the four peers share: d3rlpy's defaults where their papers agree.

    The fields of :class:`~hdt_agent.config.OfflineConfig` keep their meaning where d3rlpy has
    them (``batch_size``; ``learning_rate`` is the critic's; ``weight_decay`` and ``grad_clip``
    go to d3rlpy's Adam); a warm-up, a decay and a weight average are not the papers' and are
    refused.
    """

    context_length: int = 1  # one state: the policies are MLPs
    batch_size: int = 256
    learning_rate: float = 3e-4  # the critic's (and the value function's)
    actor_learning_rate: float = 3e-4
    weight_decay: float = 0.0
    warmup_steps: int = 0
    grad_clip: float | None = None  # d3rlpy's Adam does not clip
    gamma: float = 0.99
    tau: float = 0.005  # target networks' soft update
    n_critics: int = 2
    hidden_sizes: list[int] = dataclasses.field(default_factory=lambda: [256, 256])
    critic_layer_norm: bool = False
    actor_dropout: float = 0.0
    # "returns": rewards times 1000 / (largest - smallest episode return), IQL's locomotion
    # convention (d3rlpy's ReturnBasedRewardScaler); then reward_shift is added (IQL's AntMaze
    # convention is -1).
    reward_normalisation: str = "none"
    reward_shift: float = 0.0

    def __post_init__(self) -> None:
        super().__post_init__()
        fixed = {"context_length": 1, "warmup_steps": 0, "decay_steps": None, "ema_decay": 0.0}
        problems = [f"{name} must be {value!r} (d3rlpy's methods have no other)"
                    for name, value in fixed.items() if getattr(self, name) != value]
        if self.reward_normalisation not in REWARD_NORMALISATIONS:
            problems.append(f"reward_normalisation must be one of {REWARD_NORMALISATIONS}, got "
                            f"{self.reward_normalisation!r}")
        if not self.hidden_sizes or not all(isinstance(n, int) and n > 0
                                            for n in self.hidden_sizes):
            problems.append(f"hidden_sizes must be positive ints, got {self.hidden_sizes!r}")
        if not 0.0 <= self.actor_dropout < 1.0:
            problems.append(f"actor_dropout must be in [0, 1), got {self.actor_dropout!r}")
        if not 0.0 < self.gamma <= 1.0 or not 0.0 < self.tau <= 1.0 or self.n_critics < 1:
            problems.append(f"want 0 < gamma <= 1, 0 < tau <= 1, n_critics >= 1; got "
                            f"{self.gamma!r}, {self.tau!r}, {self.n_critics!r}")
        if problems:
            raise ValueError(f"bad hyper-parameters for {type(self).__name__}: "
                             + "; ".join(problems))


PeerConfigT = TypeVar("PeerConfigT", bound=PeerConfig)


class TransitionSampler(WindowSampler):
    """Batches of transitions ``(s, a, r, s', done)`` as d3rlpy's ``TorchMiniBatch``, drawn by
    the window sampler's generator (so its state saves and resumes the same way).

    :param dataset: the trajectories.
    :param reward_scale: rewards are multiplied by this, then ``reward_shift`` is added.
    :param reward_shift: see ``reward_scale``.
    :param action_low: the action space's lower bounds (mapped to -1).
    :param action_high: its upper bounds (mapped to 1).
    :param sampling: as for :class:`WindowSampler` (``"length"``: every step equally likely).
    :param seed: the generator's seed.
    :param device: where the tensors go.
    """

    def __init__(self, dataset: TrajectoryDataset, reward_scale: float, reward_shift: float,
                 action_low: np.ndarray, action_high: np.ndarray, sampling: str = "length",
                 seed: int | None = None, device: torch.device | str = "cpu") -> None:
        super().__init__(dataset, 1, sampling=sampling, seed=seed, device=device)
        self.rewards = dataset.rewards.astype(np.float32) * reward_scale + reward_shift
        self.actions = to_unit_box(dataset.actions, action_low, action_high)
        last = np.zeros(len(dataset), dtype=bool)
        last[dataset.step_starts[1:] - 1] = True
        # The next step's action (zeros after an episode's last step, as in d3rlpy's buffer):
        # ReBRAC's critic penalty compares the policy's next action with it.
        self.next_actions = np.where(last[:, None], 0.0,
                                     np.roll(self.actions, -1, axis=0)).astype(np.float32)
        self.terminals = dataset.terminations.astype(np.float32)

    def transitions(self, batch_size: int) -> Any:
        """``batch_size`` random transitions (see :meth:`transitions_at`)."""
        return self.transitions_at(self._last_steps(batch_size))

    def transitions_at(self, steps: np.ndarray) -> Any:
        """The transitions of the given global step indices as a
        ``d3rlpy.torch_utility.TorchMiniBatch`` (rewards, terminals and intervals ``(n, 1)``)."""
        from d3rlpy.torch_utility import TorchMiniBatch

        rows = self._state_rows[steps]
        data = self.dataset

        def tensor(array: np.ndarray) -> torch.Tensor:
            return torch.from_numpy(np.ascontiguousarray(array, dtype=np.float32)).to(self.device)

        rewards = tensor(self.rewards[steps, None])
        return TorchMiniBatch(
            observations=tensor(data.normalize(data.observations[rows])),
            actions=tensor(self.actions[steps]), rewards=rewards,
            next_observations=tensor(data.normalize(data.observations[rows + 1])),
            next_actions=tensor(self.next_actions[steps]),
            returns_to_go=torch.zeros_like(rewards), terminals=tensor(self.terminals[steps, None]),
            intervals=torch.ones_like(rewards), device=str(self.device))


def to_unit_box(actions: np.ndarray, low: np.ndarray, high: np.ndarray) -> np.ndarray:
    """``actions`` mapped from the box ``[low, high]`` to ``[-1, 1]``."""
    return (2.0 * (actions - low) / (high - low) - 1.0).astype(np.float32)


def reward_scale_of(data: TrajectoryDataset, normalisation: str) -> float:
    """The factor ``normalisation`` multiplies ``data``'s rewards by (see :class:`PeerConfig`)."""
    if normalisation == "none":
        return 1.0
    returns = data.episode_returns()
    spread = float(returns.max() - returns.min())
    return 1000.0 / spread if spread > 0 else 1.0


class PeerAgent(OfflineAgent[PeerConfigT], abc.ABC):
    """A d3rlpy algorithm as a zoo agent (module docstring). Subclasses say which algorithm
    and how their config's fields become its config (:meth:`_algorithm_config`).

    :param dataset: demonstrations (as for :class:`~hdt_agent.HDTAgent`).
    :param config: the subclass's config, whose fields the keyword hyper-parameters override.
    :param hyperparameters: its fields.
    """

    config_class = PeerConfig
    default_log_name = "Peer"

    @abc.abstractmethod
    def _algorithm_config(self, d3rlpy: Any) -> Any:
        """d3rlpy's config of the algorithm (e.g. ``d3rlpy.algos.IQLConfig(...)``)."""

    def _options(self, d3rlpy: Any, value_function: bool = False) -> dict[str, Any]:
        """The d3rlpy config options every peer shares: rates, Adam, the MLPs, batch, discount,
        target update and critics; ``value_function`` adds IQL's value network's MLP."""
        c = self.config

        def mlp(critic: bool) -> Any:
            return d3rlpy.models.VectorEncoderFactory(
                list(c.hidden_sizes), use_layer_norm=critic and c.critic_layer_norm,
                dropout_rate=None if critic or not c.actor_dropout else c.actor_dropout)

        def adam() -> Any:
            return d3rlpy.optimizers.AdamFactory(weight_decay=c.weight_decay,
                                                 clip_grad_norm=c.grad_clip)

        return {"actor_learning_rate": c.actor_learning_rate,
                "critic_learning_rate": c.learning_rate, "actor_optim_factory": adam(),
                "critic_optim_factory": adam(), "actor_encoder_factory": mlp(False),
                "critic_encoder_factory": mlp(True), "batch_size": c.batch_size,
                "gamma": c.gamma, "tau": c.tau, "n_critics": c.n_critics,
                **({"value_encoder_factory": mlp(True)} if value_function else {})}

    def _create_algorithm(self, device: torch.device) -> Any:
        """The d3rlpy algorithm with its networks built on ``device`` for the agent's spaces."""
        d3rlpy = d3rlpy_module(type(self).__name__)
        algorithm = self._algorithm_config(d3rlpy).create(
            device="meta" if device.type == "meta" else f"{device.type}:{device.index or 0}")
        algorithm.create_impl((int(self.state_mean.shape[0]),),
                              int(np.prod(self.action_space.shape)))
        return algorithm

    @staticmethod
    def _parts(algorithm: Any) -> tuple[dict[str, nn.Module], dict[str, torch.optim.Optimizer]]:
        """d3rlpy's modules by name: its networks (target networks included) and the torch
        optimizers inside its optimizer wrappers."""
        modules = algorithm.impl.modules
        networks, optimizers = {}, {}
        for field in dataclasses.fields(modules):
            value = getattr(modules, field.name)
            if isinstance(value, nn.Module):
                networks[field.name] = value
            elif value is not None and hasattr(value, "optim"):
                optimizers[field.name] = value.optim
        return networks, optimizers

    def _build_networks(self) -> dict[str, nn.Module]:
        # On the default device: the meta device when load() checks a file's layout.
        return self._parts(self._create_algorithm(torch.get_default_device()))[0]

    def _setup_networks(self) -> None:
        if not isinstance(self.action_space, spaces.Box):
            raise TypeError(f"{type(self).__name__} is d3rlpy's continuous-action algorithm and "
                            f"needs a Box action space, got {self.action_space}")
        if not np.all(np.isfinite(self.action_space.low) & np.isfinite(self.action_space.high)):
            raise ValueError(f"{type(self).__name__} needs a bounded action space (its policy "
                             f"is squashed to it), got {self.action_space}")
        self.algorithm = self._create_algorithm(self.device)
        self.networks, self.optimizers = self._parts(self.algorithm)
        self.average = None

    def _make_sampler(self, data: TrajectoryDataset, **labels: Any) -> WindowSampler:
        config = self.config
        self.transitions = TransitionSampler(
            data, reward_scale_of(data, config.reward_normalisation), config.reward_shift,
            self.action_space.low, self.action_space.high, sampling=config.sampling,
            seed=self.seed, device=self.device)
        return self.transitions

    def _sample_batch(self) -> Any:
        return self.transitions.transitions(self.config.batch_size)

    def _train_step(self, batch: Any) -> dict[str, torch.Tensor]:
        # d3rlpy counts its steps from 0 (TD3's delayed actor updates read the count).
        losses = self.algorithm.impl.update(batch, self._n_updates)
        return {name: torch.tensor(value) for name, value in losses.items()}

    def _context_widths(self) -> dict[str, int]:
        return {"state": int(self.state_mean.shape[0])}

    def _act(self, context: RolloutContext, states: torch.Tensor) -> torch.Tensor:
        context.push(state=states)
        unit = self.algorithm.impl.inner_predict_best_action(states)
        low = torch.as_tensor(self.action_space.low, dtype=unit.dtype, device=unit.device)
        high = torch.as_tensor(self.action_space.high, dtype=unit.dtype, device=unit.device)
        return low + (unit + 1.0) * (high - low) / 2.0


@dataclasses.dataclass
class IQLConfig(PeerConfig):
    """Implicit Q-learning (Kostrikov et al., 2022) with d3rlpy's D4RL settings."""

    expectile: float = 0.7  # tau of the value's expectile regression
    weight_temp: float = 3.0  # beta, the advantage weights' inverse temperature
    max_weight: float = 100.0


class IQLAgent(PeerAgent[IQLConfig]):
    """d3rlpy's IQL as a zoo agent (see :class:`PeerAgent`)."""

    config_class = IQLConfig
    default_log_name = "IQL"

    def _algorithm_config(self, d3rlpy: Any) -> Any:
        c = self.config
        return d3rlpy.algos.IQLConfig(**self._options(d3rlpy, value_function=True),
                                      expectile=c.expectile, weight_temp=c.weight_temp,
                                      max_weight=c.max_weight)


@dataclasses.dataclass
class DelayedActorConfig(PeerConfig):
    """TD3's target smoothing and delayed actor, which TD3+BC and ReBRAC share."""

    target_smoothing_sigma: float = 0.2
    target_smoothing_clip: float = 0.5
    update_actor_interval: int = 2

    def delayed_actor_options(self) -> dict[str, Any]:
        """These fields as d3rlpy's config options."""
        return {"target_smoothing_sigma": self.target_smoothing_sigma,
                "target_smoothing_clip": self.target_smoothing_clip,
                "update_actor_interval": self.update_actor_interval}


@dataclasses.dataclass
class TD3BCConfig(DelayedActorConfig):
    """TD3+BC (Fujimoto and Gu, 2021) with its paper's settings."""

    alpha: float = 2.5  # the Q term's weight against the BC term


class TD3BCAgent(PeerAgent[TD3BCConfig]):
    """d3rlpy's TD3+BC as a zoo agent (see :class:`PeerAgent`)."""

    config_class = TD3BCConfig
    default_log_name = "TD3BC"

    def _algorithm_config(self, d3rlpy: Any) -> Any:
        return d3rlpy.algos.TD3PlusBCConfig(**self._options(d3rlpy), alpha=self.config.alpha,
                                            **self.config.delayed_actor_options())


@dataclasses.dataclass
class ReBRACConfig(DelayedActorConfig):
    """ReBRAC (Tarasov et al., 2023): TD3+BC with deeper, layer-normed critics, large batches,
    and BC penalties on the actor and the critic's target."""

    batch_size: int = 1024
    learning_rate: float = 1e-3
    actor_learning_rate: float = 1e-3
    hidden_sizes: list[int] = dataclasses.field(default_factory=lambda: [256, 256, 256])
    critic_layer_norm: bool = True
    actor_beta: float = 0.01
    critic_beta: float = 0.01


class ReBRACAgent(PeerAgent[ReBRACConfig]):
    """d3rlpy's ReBRAC as a zoo agent (see :class:`PeerAgent`)."""

    config_class = ReBRACConfig
    default_log_name = "ReBRAC"

    def _algorithm_config(self, d3rlpy: Any) -> Any:
        c = self.config
        return d3rlpy.algos.ReBRACConfig(**self._options(d3rlpy), actor_beta=c.actor_beta,
                                         critic_beta=c.critic_beta,
                                         **c.delayed_actor_options())


@dataclasses.dataclass
class CQLConfig(PeerConfig):
    """Conservative Q-learning (Kumar et al., 2020) with d3rlpy's D4RL settings: SAC with a
    conservative penalty whose weight a Lagrange multiplier tunes to ``alpha_threshold``."""

    actor_learning_rate: float = 1e-4
    temp_learning_rate: float = 1e-4
    alpha_learning_rate: float = 3e-4
    initial_temperature: float = 1.0
    initial_alpha: float = math.e
    alpha_threshold: float = 10.0
    conservative_weight: float = 5.0
    n_action_samples: int = 10


class CQLAgent(PeerAgent[CQLConfig]):
    """d3rlpy's CQL as a zoo agent (see :class:`PeerAgent`)."""

    config_class = CQLConfig
    default_log_name = "CQL"

    def _algorithm_config(self, d3rlpy: Any) -> Any:
        c = self.config
        adam = self._options(d3rlpy)["critic_optim_factory"]
        return d3rlpy.algos.CQLConfig(
            **self._options(d3rlpy), temp_learning_rate=c.temp_learning_rate,
            alpha_learning_rate=c.alpha_learning_rate, temp_optim_factory=adam,
            alpha_optim_factory=adam, initial_temperature=c.initial_temperature,
            initial_alpha=c.initial_alpha, alpha_threshold=c.alpha_threshold,
            conservative_weight=c.conservative_weight, n_action_samples=c.n_action_samples)
