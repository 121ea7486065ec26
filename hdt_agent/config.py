"""What an agent is made from: its hyper-parameters, checked, and the facts of its data.

- :class:`OfflineConfig` and its subclasses: training hyper-parameters, built by
  :func:`make_config`, which checks names, types and ranges.
- :class:`DataStats` and :class:`AgentSpec`: what the networks are built for (spaces,
  normalisation, data statistics, seed). ``__init__`` reads them off the dataset, ``load`` off
  the file; both hand them to the same construction path.
- :func:`check_context_keep`: the one acting option, checked wherever it is set.
"""

from __future__ import annotations

import dataclasses
import math
import numbers
import types
import typing
from collections.abc import Mapping
from typing import Any, TypeVar

import numpy as np
from gymnasium import spaces

from hdt_agent.data import TrajectoryDataset
from hdt_agent.spaces import ActionSpace

__all__ = ["OfflineConfig", "ConfigT", "make_config", "config_from", "DataStats", "AgentSpec",
           "check_seed", "check_context_keep", "check_timestep_embedding", "data_stats_of",
           "learning_rate_at", "MAX_SEED"]

MAX_SEED = 2**32 - 1  # numpy's global seed, which set_random_seed also sets, must fit


@dataclasses.dataclass
class OfflineConfig:
    """Hyper-parameters every offline agent shares (the original DT's values)."""

    batch_size: int = 64  # windows per gradient step
    context_length: int = 20  # K, steps per window and in the rollout context
    learning_rate: float = 1e-4  # AdamW
    weight_decay: float = 1e-4  # AdamW
    warmup_steps: int = 10_000  # linear learning-rate warm-up, in gradient steps
    # Cosine decay after the warm-up to a tenth of learning_rate at this many gradient steps
    # (then held there); None: constant after the warm-up, as the original DT.
    decay_steps: int | None = None
    grad_clip: float | None = 0.25  # max gradient norm per network (None: no clipping)
    sampling: str = "length"  # "length": episodes in proportion to length; or "uniform"
    # Episode steps the timestep embedding covers; None: the longest of the data's episodes,
    # the env's time limit and 1000 (the original DT's max_ep_len).
    max_timestep: int | None = None
    # Act with an exponential moving average of the trained weights (0: the trained weights).
    # Its rate starts low (hdt_agent.averaging): after n updates the average's mean age is
    # about n / 10 updates until it reaches 1 / (1 - ema_decay), e.g. 300 at 3k steps for 0.999.
    ema_decay: float = 0.0

    def __post_init__(self) -> None:
        positive = {"batch_size": self.batch_size, "context_length": self.context_length,
                    "learning_rate": self.learning_rate,
                    **({} if self.grad_clip is None else {"grad_clip": self.grad_clip})}
        non_negative = {"weight_decay": self.weight_decay, "warmup_steps": self.warmup_steps}
        problems = [f"{k} must be > 0, got {v!r}" for k, v in positive.items() if not v > 0]
        problems += [f"{k} must be >= 0, got {v!r}" for k, v in non_negative.items()
                     if not v >= 0]
        if self.decay_steps is not None and not self.decay_steps > self.warmup_steps:
            problems.append(f"decay_steps must be > warmup_steps {self.warmup_steps} or None, "
                            f"got {self.decay_steps!r}")
        if self.max_timestep is not None and self.max_timestep < 1:
            problems.append(f"max_timestep must be >= 1 or None, got {self.max_timestep!r}")
        if not 0.0 <= self.ema_decay < 1.0:
            problems.append(f"ema_decay must be in [0, 1), got {self.ema_decay!r}")
        if self.sampling not in ("length", "uniform"):
            problems.append(f"sampling must be 'length' or 'uniform', got {self.sampling!r}")
        if problems:
            raise ValueError(f"bad hyper-parameters for {type(self).__name__}: "
                             + "; ".join(problems))


ConfigT = TypeVar("ConfigT", bound=OfflineConfig)  # an agent's config class


def _fits(value: Any, hint: Any) -> bool:
    """Whether ``value`` fits a config field's type hint; hints it cannot judge pass."""
    origin = typing.get_origin(hint)
    if origin in (typing.Union, types.UnionType):
        return any(_fits(value, arg) for arg in typing.get_args(hint))
    if origin is typing.Literal:
        return value in typing.get_args(hint)
    if hint is type(None):
        return value is None
    if hint is bool:
        return isinstance(value, bool)
    if hint in (int, float):
        kind = numbers.Integral if hint is int else numbers.Real
        return isinstance(value, kind) and not isinstance(value, bool)
    if hint is str:
        return isinstance(value, str)
    base = origin or hint
    if base in (dict, Mapping):
        return isinstance(value, Mapping)
    if base in (list, tuple):
        return isinstance(value, (list, tuple))
    return True


def make_config(config_class: type[ConfigT], hyperparameters: Mapping[str, Any]) -> ConfigT:
    """Build a hyper-parameter dataclass, checking names, types and ranges.

    :param config_class: the agent's config dataclass.
    :param hyperparameters: field values; numpy scalars become Python numbers (so they save as
        JSON).
    :raises TypeError: for unknown names (listing the valid ones) or values of the wrong type.
    :raises ValueError: for values out of range.
    """
    if not isinstance(hyperparameters, Mapping):
        raise TypeError(f"hyper-parameters must be a mapping of names to values, got "
                        f"{type(hyperparameters).__name__}")
    valid = [f.name for f in dataclasses.fields(config_class)]
    unknown = sorted(set(hyperparameters) - set(valid))
    if unknown:
        raise TypeError(f"unknown hyper-parameters {unknown} for {config_class.__name__}; "
                        f"valid ones are {valid}")
    try:
        hints = typing.get_type_hints(config_class)
    except (NameError, TypeError):  # an annotation that cannot be resolved is not checked
        hints = {}
    values = {k: v.item() if isinstance(v, np.generic) else v
              for k, v in hyperparameters.items()}
    wrong = [f"{k}={v!r} (want {getattr(hints[k], '__name__', hints[k])})"
             for k, v in values.items()
             if k in hints and not _fits(v, hints[k])]
    if wrong:
        raise TypeError(f"hyper-parameters of the wrong type for {config_class.__name__}: "
                        + ", ".join(wrong))
    return config_class(**values)


def config_from(config_class: type[ConfigT], config: OfflineConfig | None,
                hyperparameters: Mapping[str, Any]) -> ConfigT:
    """An agent's config: the fields of ``config`` (``None``: the defaults) with
    ``hyperparameters`` overriding them, all checked by :func:`make_config`. The result is a
    new object: the agent never shares ``config`` (or its lists and dicts) with the caller.

    :param config_class: the agent's config dataclass.
    :param config: an instance of ``config_class``, or ``None``.
    :param hyperparameters: field values that replace ``config``'s.
    :raises TypeError: if ``config`` is not a ``config_class``, or as :func:`make_config`.
    """
    if config is None:
        return make_config(config_class, hyperparameters)
    if not isinstance(config, config_class):
        raise TypeError(f"config must be an instance of {config_class.__name__}, got "
                        f"{type(config).__name__}: each agent takes its own config class")
    return make_config(config_class, {**dataclasses.asdict(config), **hyperparameters})


def check_seed(seed: Any) -> int | None:
    if seed is None:
        return None
    if isinstance(seed, numbers.Integral) and not isinstance(seed, bool) \
            and 0 <= int(seed) <= MAX_SEED:
        return int(seed)
    raise TypeError(f"seed must be an integer in [0, {MAX_SEED}] or None, got {seed!r}")


@dataclasses.dataclass(frozen=True)
class DataStats:
    """Facts about the training data that the networks and acting depend on (saved)."""

    max_episode_length: int  # the longest training episode, in steps
    max_timestep: int  # rows of the timestep embedding
    max_return: float  # the best episode return
    target_return: float | None = None  # return-conditioned agents: the first return-to-go
    rtg_scale: float | None = None  # return-conditioned agents: returns-to-go are divided by it
    goal: tuple[float, ...] | None = None  # goal-conditioned agents: the goal they act toward
    # HDT: the shares of steps whose reward is not the data's most common one and whose
    # reward is positive, from which "auto" sub-goal labels are chosen
    # (hdt_agent.subgoals.auto_labels)
    varied_reward_share: float | None = None
    positive_reward_share: float | None = None


@dataclasses.dataclass(frozen=True)
class AgentSpec:
    """Everything but the hyper-parameters that an agent's networks are built for."""

    observation_space: spaces.Space
    action_space: ActionSpace
    state_mean: np.ndarray  # (obs_dim,) float32, of the flat observation
    state_std: np.ndarray  # (obs_dim,) float32, > 0
    data_stats: DataStats
    seed: int | None


def data_stats_of(data: TrajectoryDataset, max_timestep: int | None, env: Any) -> DataStats:
    """The :class:`DataStats` of ``data``; ``max_timestep`` ``None`` covers the longest
    episode, the time limit of ``env`` (a gym env or VecEnv, or ``None``) and 1000 (the
    original DT's)."""
    longest = int(data.episode_lengths.max())
    spec = env.get_attr("spec")[0] if hasattr(env, "get_attr") else getattr(env, "spec", None)
    time_limit = getattr(spec, "max_episode_steps", None) or 0
    return DataStats(max_episode_length=longest,
                     max_timestep=max_timestep or max(1000, longest + 1, time_limit + 1),
                     max_return=float(data.episode_returns().max()))


def check_timestep_embedding(episode_lengths: np.ndarray, max_timestep: int) -> None:
    """Training windows carry timesteps up to the longest episode's length minus one: refuse
    data whose episodes the embedding of ``max_timestep`` rows does not cover."""
    longest = int(episode_lengths.max())
    if longest > max_timestep:
        episode = int(np.argmax(episode_lengths))
        raise ValueError(
            f"episode {episode} of the dataset has {longest} steps, but the timestep embedding "
            f"covers only {max_timestep} (max_timestep={max_timestep}): set max_timestep >= "
            f"{longest}, or leave it None to cover the data and the env's time limit"
        )


def learning_rate_at(config: OfflineConfig, step: int) -> float:
    """The learning rate of gradient step ``step`` (from 1): linear warm-up, then constant or,
    with ``decay_steps``, cosine-decayed to a tenth."""
    rate = config.learning_rate * min(1.0, step / max(1, config.warmup_steps))
    if config.decay_steps is not None and step > config.warmup_steps:
        done = min(1.0, (step - config.warmup_steps) / (config.decay_steps - config.warmup_steps))
        rate *= 0.1 + 0.9 * 0.5 * (1 + math.cos(math.pi * done))
    return rate


def check_context_keep(context_keep: Any, context_length: int) -> int | None:
    """``context_keep`` (steps a full rollout context restarts from), checked: ``None`` or an
    int from 1 to ``context_length``."""
    if context_keep is None:
        return None
    if isinstance(context_keep, numbers.Integral) and not isinstance(context_keep, bool) \
            and 1 <= int(context_keep) <= context_length:
        return int(context_keep)
    raise ValueError(f"context_keep must be None or an integer between 1 and context_length "
                     f"{context_length}, got {context_keep!r}")


PRECISIONS = ("fp32", "bf16")


def check_precision(precision: Any) -> str:
    """``precision``, checked: ``"fp32"`` or ``"bf16"`` (autocast to bfloat16)."""
    if precision in PRECISIONS:
        return str(precision)
    raise ValueError(f"precision must be one of {PRECISIONS}, got {precision!r}")
