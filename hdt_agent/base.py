"""The base class of every offline agent: data, env, device, seeding, training loop, logging,
callbacks, ``predict`` with per-env context, and save/load.

Subclasses (HDT here, DT and BC in the zoo) say only what is theirs: a hyper-parameter
dataclass, the networks, one gradient step on a batch, and one action from a context.
"""

from __future__ import annotations

import base64
import binascii
import dataclasses
import json
import math
import numbers
import platform
import types
import typing
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
import torch
from gymnasium import spaces
from stable_baselines3.common.callbacks import (
    BaseCallback,
    CallbackList,
    ConvertCallback,
    ProgressBarCallback,
)
from stable_baselines3.common.logger import Logger
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.utils import configure_logger, get_device, set_random_seed
from stable_baselines3.common.vec_env import DummyVecEnv, VecEnv

from hdt_agent.data import Batch, TrajectoryDataset, WindowSampler
from hdt_agent.models import KVCache
from hdt_agent.save_format import (
    AgentFileError,
    check_optimizer,
    check_weights,
    optimizer_state,
    read_agent_file,
    write_agent_file,
)
from hdt_agent.spaces import (
    batch_size_of,
    flat_dim,
    flatten_batch,
    space_from_json,
    space_to_json,
)

__all__ = ["OfflineConfig", "OfflineAgent", "RolloutContext", "make_config"]

_MAX_SEED = 2**32 - 1  # numpy's global seed, which set_random_seed also sets, must fit


@dataclasses.dataclass
class OfflineConfig:
    """Hyper-parameters every offline agent shares (the original DT's values)."""

    batch_size: int = 64  # windows per gradient step
    context_length: int = 20  # K, steps per window and in the rollout context
    # Steps a full rollout context restarts from (RolloutContext); None: K, the sliding window.
    context_keep: int | None = None
    learning_rate: float = 1e-4  # AdamW
    weight_decay: float = 1e-4  # AdamW
    warmup_steps: int = 10_000  # linear learning-rate warm-up, in gradient steps
    # Cosine decay after the warm-up to a tenth of learning_rate at this many gradient steps
    # (then held there); None: constant after the warm-up, as the original DT.
    decay_steps: int | None = None
    grad_clip: float = 0.25  # max gradient norm per network
    sampling: str = "length"  # "length": episodes in proportion to length; or "uniform"
    # Episode steps the timestep embedding covers; None: the longest of the data's episodes,
    # the env's time limit and 1000 (the original DT's max_ep_len).
    max_timestep: int | None = None

    def __post_init__(self) -> None:
        positive = {"batch_size": self.batch_size, "context_length": self.context_length,
                    "learning_rate": self.learning_rate, "grad_clip": self.grad_clip}
        non_negative = {"weight_decay": self.weight_decay, "warmup_steps": self.warmup_steps}
        problems = [f"{k} must be > 0, got {v!r}" for k, v in positive.items() if not v > 0]
        if self.context_keep is not None and not 1 <= self.context_keep <= self.context_length:
            problems.append(f"context_keep must be between 1 and context_length "
                            f"{self.context_length}, got {self.context_keep!r}")
        problems += [f"{k} must be >= 0, got {v!r}" for k, v in non_negative.items()
                     if not v >= 0]
        if self.decay_steps is not None and not self.decay_steps > self.warmup_steps:
            problems.append(f"decay_steps must be > warmup_steps {self.warmup_steps} or None, "
                            f"got {self.decay_steps!r}")
        if self.max_timestep is not None and self.max_timestep < 1:
            problems.append(f"max_timestep must be >= 1 or None, got {self.max_timestep!r}")
        if self.sampling not in ("length", "uniform"):
            problems.append(f"sampling must be 'length' or 'uniform', got {self.sampling!r}")
        if problems:
            raise ValueError(f"bad hyper-parameters for {type(self).__name__}: "
                             + "; ".join(problems))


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


def make_config(config_class: type, hyperparameters: Mapping[str, Any]):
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


class RolloutContext:
    """Every env's recent steps, as tensors, left-padded like training windows.

    This is the recurrent ``state`` that :meth:`OfflineAgent.predict` takes and returns, SB3's
    convention for recurrent policies: pass it back on the next call, with ``episode_start``
    marking envs whose episode just began.

    The context grows from an episode's first step to K steps; the step after that starts it
    again from the last ``keep`` steps. ``keep = K`` is the classic sliding window of the last
    K steps, recomputed every step. A smaller ``keep`` lets the networks reuse their cached
    keys and values until the next restart (a context of ``keep`` to K steps, each a prefix of
    a training window), which is several times cheaper per step.

    :param n_envs: number of parallel envs.
    :param context_length: K.
    :param widths: per field name, its width (e.g. ``{"state": 4, "subgoal": 4, "action": 2}``).
    :param device: where the tensors live.
    :param keep: steps a full context restarts from, 1 to K (default K).
    """

    def __init__(self, n_envs: int, context_length: int, widths: Mapping[str, int],
                 device: torch.device, keep: int | None = None) -> None:
        keep = context_length if keep is None else keep
        if not 1 <= keep <= context_length:
            raise ValueError(f"keep must be between 1 and the context length {context_length}, "
                             f"got {keep}")
        self.n_envs = n_envs
        self.keep = keep
        self.fields = {k: torch.zeros(n_envs, context_length, w, device=device)
                       for k, w in widths.items()}
        self.timesteps = torch.zeros(n_envs, context_length, dtype=torch.long, device=device)
        self.mask = torch.zeros(n_envs, context_length, dtype=torch.bool, device=device)
        self.t = torch.zeros(n_envs, dtype=torch.long, device=device)  # next step's timestep
        self.length = np.zeros(n_envs, dtype=np.int64)  # steps in each env's context
        self.fresh = np.ones(n_envs, dtype=bool)  # context (re)started at the last push
        self.caches: dict[str, KVCache] = {}  # per network, filled by its act()

    def reset(self, envs: np.ndarray) -> None:
        """Clear the history of the envs where ``envs`` (bool, (n_envs,)) is True."""
        index = torch.as_tensor(np.flatnonzero(envs), device=self.mask.device)
        for value in self.fields.values():
            value[index] = 0
        self.timesteps[index] = 0
        self.mask[index] = False
        self.t[index] = 0
        self.length[envs] = 0

    def push(self, **values: torch.Tensor) -> None:
        """Start a new step: shift history left and write the given fields (others zero)."""
        for name, value in self.fields.items():
            value[:] = value.roll(-1, dims=1)
            value[:, -1] = values[name] if name in values else 0
        self.timesteps[:] = self.timesteps.roll(-1, dims=1)
        self.timesteps[:, -1] = self.t
        self.mask[:] = self.mask.roll(-1, dims=1)
        self.mask[:, -1] = True
        self.t += 1
        K = self.mask.shape[1]
        restart = self.length == K
        self.fresh = restart | (self.length == 0)
        self.length = np.where(restart, self.keep, self.length + 1)
        if self.keep < K and restart.any():
            rows = torch.as_tensor(np.flatnonzero(restart), device=self.mask.device)
            self.mask[rows, :K - self.keep] = False

    def set_last(self, name: str, value: torch.Tensor) -> None:
        """Fill field ``name`` of the current step (e.g. the sub-goal once predicted)."""
        self.fields[name][:, -1] = value


class _GradientStepProgressBar(ProgressBarCallback):
    """SB3's progress bar, advancing by one gradient step (not by the number of envs)."""

    def _on_step(self) -> bool:
        self.pbar.update(1)
        return True


class OfflineAgent:
    """Base class of the offline agents: the five SB3 verbs and everything they share.

    :param dataset: the demonstrations: a Minari dataset id (on disk), a ``MinariDataset``, a
        :class:`TrajectoryDataset`, or a list of imitation-style trajectories.
    :param env: evaluation env (``gym.Env`` or SB3 ``VecEnv``). ``None`` recovers the Minari
        dataset's evaluation env when there is one.
    :param seed: seeds python, numpy, torch and the window sampler.
    :param device: ``"auto"`` (CUDA when available), ``"cpu"``, ``"cuda"``, or a torch device.
    :param verbose: 0 silent, 1 training logs on stdout.
    :param tensorboard_log: folder for TensorBoard logs (``None``: none).
    :param hyperparameters: fields of the agent's config dataclass; unknown names are an error.
    """

    config_class: ClassVar[type] = OfflineConfig
    default_log_name: ClassVar[str] = "Offline"

    def __init__(
        self,
        dataset: Any,
        env: gym.Env | VecEnv | None = None,
        *,
        seed: int | None = None,
        device: torch.device | str = "auto",
        verbose: int = 0,
        tensorboard_log: str | None = None,
        **hyperparameters: Any,
    ) -> None:
        config = make_config(self.config_class, hyperparameters)
        seed = _check_seed(seed)
        data = self._as_dataset(dataset)
        if env is None and hasattr(data.source, "recover_environment"):
            env = data.source.recover_environment(eval_env=True)
        data_stats = self._data_stats(data, config, env)
        _check_timestep_embedding(data, data_stats["max_timestep"])
        self._setup(config, data.observation_space, data.action_space, data.state_mean,
                    data.state_std, data_stats, env, seed, device, verbose, tensorboard_log)
        self.set_dataset(data)

    @classmethod
    def from_minari(cls, dataset_id: str, **kwargs: Any) -> OfflineAgent:
        """The agent for a local Minari dataset and, unless ``env`` is given, its eval env.

        :param dataset_id: e.g. ``"hdt/pointmaze/medium-v0"``; never downloaded.
        :param kwargs: as for the constructor.
        """
        return cls(dataset_id, **kwargs)

    @staticmethod
    def _as_dataset(dataset: Any) -> TrajectoryDataset:
        if isinstance(dataset, TrajectoryDataset):
            return dataset
        if isinstance(dataset, str) or hasattr(dataset, "iterate_episodes"):
            return TrajectoryDataset.from_minari(dataset)
        if isinstance(dataset, (list, tuple)):
            return TrajectoryDataset.from_trajectories(dataset)
        raise TypeError(f"cannot train from {type(dataset).__name__}: pass a Minari dataset id, "
                        "a MinariDataset, a TrajectoryDataset or a list of trajectories")

    def _setup(self, config, observation_space, action_space, state_mean, state_std,
               data_stats, env, seed, device, verbose, tensorboard_log) -> None:
        self._setup_fields(config, observation_space, action_space, state_mean, state_std,
                           data_stats, seed, device, verbose, tensorboard_log)
        self.env = None if env is None else self._wrap_env(env)
        self._setup_networks()

    def _setup_fields(self, config, observation_space, action_space, state_mean, state_std,
                      data_stats, seed, device, verbose, tensorboard_log) -> None:
        """Everything but the env and the networks (which :meth:`_build_networks` reads)."""
        self.config = config
        self.observation_space = observation_space
        self.action_space = action_space
        self.data_stats = data_stats
        self.seed = seed
        self.verbose = verbose
        self.tensorboard_log = tensorboard_log
        self.device = get_device(device)
        self.num_timesteps = 0
        self._n_updates = 0
        self._logger: Logger | None = None
        self._context: RolloutContext | None = None
        self.sampler: WindowSampler | None = None
        # RNG states of a loaded agent, restored when training continues (see load()).
        self._saved_sampler_rng: dict[str, Any] | None = None
        self._saved_torch_rng: dict[str, torch.Tensor] | None = None
        if seed is not None:
            set_random_seed(seed, using_cuda=self.device.type == "cuda")
        self.state_mean = torch.as_tensor(state_mean, dtype=torch.float32, device=self.device)
        self.state_std = torch.as_tensor(state_std, dtype=torch.float32, device=self.device)

    def _setup_networks(self) -> None:
        self.networks: dict[str, torch.nn.Module] = self._build_networks()
        for net in self.networks.values():
            net.to(self.device)
        self.optimizers = {
            name: torch.optim.AdamW(net.parameters(), lr=self.config.learning_rate,
                                    weight_decay=self.config.weight_decay)
            for name, net in self.networks.items()
        }

    def _network_layout(self) -> dict[str, dict[str, tuple[tuple[int, ...], torch.dtype]]]:
        """Per network, per tensor, the ``(shape, dtype)`` that :meth:`_build_networks` makes,
        found on the meta device: no memory is allocated, whatever sizes the config asks for."""
        with torch.device("meta"):
            networks = self._build_networks()
        return {name: {key: (tuple(value.shape), value.dtype)
                       for key, value in net.state_dict().items()}
                for name, net in networks.items()}

    # ------------------------------------------------------------------ for subclasses

    def _data_stats(self, data: TrajectoryDataset, config: Any, env: Any) -> dict[str, Any]:
        """Facts about the data that the networks depend on, saved with the agent: a flat
        mapping of names to finite numbers (load refuses anything else)."""
        longest = int(data.episode_lengths.max())
        if isinstance(env, VecEnv):
            spec = env.get_attr("spec")[0]
        else:
            spec = getattr(env, "spec", None)
        time_limit = getattr(spec, "max_episode_steps", None) or 0
        max_timestep = config.max_timestep or max(1000, longest + 1, time_limit + 1)
        return {"max_episode_length": longest, "max_timestep": max_timestep,
                "max_return": float(data.episode_returns().max())}

    def _build_networks(self) -> dict[str, torch.nn.Module]:
        raise NotImplementedError

    def _action_bounds(self) -> dict[str, torch.Tensor | None]:
        """``out_low`` / ``out_high`` for a policy network: the action space's bounds, or
        ``None`` for both when any is infinite (see :func:`hdt_agent.models.register_bounds`)."""
        low, high = self.action_space.low.reshape(-1), self.action_space.high.reshape(-1)
        if not (np.all(np.isfinite(low)) and np.all(np.isfinite(high))):
            return {"out_low": None, "out_high": None}
        return {"out_low": torch.as_tensor(low, dtype=torch.float32),
                "out_high": torch.as_tensor(high, dtype=torch.float32)}

    def _make_sampler(self, data: TrajectoryDataset) -> WindowSampler:
        return WindowSampler(data, self.config.context_length, sampling=self.config.sampling,
                             seed=self.seed, device=self.device)

    def _train_step(self, batch: Batch) -> dict[str, float]:
        """One gradient step on ``batch``; returns the values to log (``train/<key>``)."""
        raise NotImplementedError

    def _context_widths(self) -> dict[str, int]:
        raise NotImplementedError

    def _act(self, context: RolloutContext, states: torch.Tensor) -> torch.Tensor:
        """Push the normalised ``states`` (n, obs_dim) into ``context``; return actions."""
        raise NotImplementedError

    # ------------------------------------------------------------------ env and data

    def _wrap_env(self, env: gym.Env | VecEnv) -> VecEnv:
        if not isinstance(env, (gym.Env, VecEnv)):
            raise TypeError(f"env must be a gymnasium.Env or a Stable-Baselines3 VecEnv, got "
                            f"{type(env).__name__}" + (f": use gymnasium.make({env!r})"
                                                       if isinstance(env, str) else ""))
        if not isinstance(env, VecEnv):
            if _nested_dict(env.observation_space):
                # SB3's VecEnvs take one level of Dict only (Kitchen nests two): act on the
                # flat vector, which is what the networks see anyway.
                env = gym.wrappers.FlattenObservation(env)
            env = DummyVecEnv([lambda: Monitor(env)])
        self._check_spaces(env.observation_space, env.action_space)
        return env

    def _check_spaces(self, observation_space: spaces.Space, action_space: spaces.Space,
                      what: str = "the env") -> None:
        problems = []
        flat_ok = _nested_dict(self.observation_space) and (
            observation_space == spaces.flatten_space(self.observation_space))
        if observation_space != self.observation_space and not flat_ok:
            problems.append(f"observation space {observation_space} != the agent's "
                            f"{self.observation_space}")
        if action_space != self.action_space:
            problems.append(f"action space {action_space} != the agent's {self.action_space}")
        if problems:
            raise ValueError(f"{what} does not match the agent: " + "; ".join(problems))

    def wrap_env(self, env: gym.Env | VecEnv) -> VecEnv:
        """``env`` as the VecEnv this agent evaluates on (spaces checked; a return-conditioned
        agent can read its rewards), e.g. for ``EvalCallback``; ``get_env()`` is one already.

        :param env: a ``gym.Env`` or a ``VecEnv`` with the agent's spaces.
        """
        return self._wrap_env(env)

    def set_env(self, env: gym.Env | VecEnv) -> None:
        """Use ``env`` (checked against the agent's spaces) for evaluation and callbacks."""
        self.env = self._wrap_env(env)

    def get_env(self) -> VecEnv | None:
        """The evaluation env as a VecEnv, or ``None`` when the agent has none."""
        return self.env

    def set_dataset(self, dataset: Any) -> None:
        """Train on ``dataset`` from now on (e.g. to continue training a loaded agent).

        The first dataset given to a loaded agent gets the sampler's saved RNG state, so that
        training continues exactly where the saved run stopped.

        :param dataset: as for the constructor; its spaces must be the agent's, and its
            episodes must fit the timestep embedding (``max_timestep``).
        """
        data = self._as_dataset(dataset)
        self._check_spaces(data.observation_space, data.action_space, "the dataset")
        _check_timestep_embedding(data, self.data_stats["max_timestep"])
        self.dataset = data
        self.sampler = self._make_sampler(data)
        if self._saved_sampler_rng is not None:
            self.sampler.set_rng_state(self._saved_sampler_rng)
            self._saved_sampler_rng = None

    def get_vec_normalize_env(self) -> None:
        """SB3 callbacks ask for this; offline agents normalise states themselves."""
        return None

    # ------------------------------------------------------------------ training

    @property
    def logger(self) -> Logger:
        """The SB3 logger (configured by :meth:`learn` unless :meth:`set_logger` was called)."""
        if self._logger is None:
            self._logger = configure_logger(self.verbose, None, "", True)
        return self._logger

    def set_logger(self, logger: Logger) -> None:
        """Log with ``logger`` (e.g. ``stable_baselines3.common.logger.configure(path,
        ["stdout", "csv", "tensorboard"])``) instead of the default one."""
        self._logger = logger
        self._custom_logger = True

    def _learning_rate(self) -> float:
        c = self.config
        step = self._n_updates + 1
        rate = c.learning_rate * min(1.0, step / max(1, c.warmup_steps))
        if c.decay_steps is not None and step > c.warmup_steps:
            done = min(1.0, (step - c.warmup_steps) / (c.decay_steps - c.warmup_steps))
            rate *= 0.1 + 0.9 * 0.5 * (1 + math.cos(math.pi * done))
        return rate

    def _update(self, name: str, loss: torch.Tensor) -> float:
        """Backward, clip and step network ``name``'s optimizer at the warm-up learning rate;
        returns the gradient norm before clipping."""
        optimizer = self.optimizers[name]
        for group in optimizer.param_groups:
            group["lr"] = self._learning_rate()
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        norm = torch.nn.utils.clip_grad_norm_(self.networks[name].parameters(),
                                              self.config.grad_clip)
        optimizer.step()
        return float(norm)

    def _torch_rng_state(self) -> dict[str, str]:
        """torch's RNG states (dropout draws from them), base64 text for the JSON metadata;
        a loaded agent that has not trained since keeps the states it was saved with."""
        states = self._saved_torch_rng
        if states is None:
            states = {"cpu": torch.get_rng_state()}
            if self.device.type == "cuda":
                states["cuda"] = torch.cuda.get_rng_state(self.device)
        return {k: base64.b64encode(v.numpy().tobytes()).decode("ascii")
                for k, v in states.items()}

    def _restore_torch_rng(self) -> None:
        """Continue a loaded run's torch RNG streams, once, when training resumes."""
        if self._saved_torch_rng is None:
            return
        torch.set_rng_state(self._saved_torch_rng["cpu"])
        if self.device.type == "cuda" and "cuda" in self._saved_torch_rng:
            torch.cuda.set_rng_state(self._saved_torch_rng["cuda"], self.device)
        self._saved_torch_rng = None

    def _init_callback(self, callback: Any, progress_bar: bool) -> BaseCallback:
        if isinstance(callback, list):
            callback = CallbackList(callback)
        if not isinstance(callback, BaseCallback):
            callback = ConvertCallback(callback)
        if progress_bar:
            callback = CallbackList([callback, _GradientStepProgressBar()])
        callback.init_callback(self)
        return callback

    def learn(
        self,
        total_timesteps: int,
        callback: Any = None,
        log_interval: int = 100,
        tb_log_name: str | None = None,
        reset_num_timesteps: bool = True,
        progress_bar: bool = False,
    ) -> OfflineAgent:
        """Train for ``total_timesteps`` gradient steps on the dataset (offline, no env steps).

        :param total_timesteps: number of gradient steps.
        :param callback: an SB3 callback, a list of them, or a callable ``(locals, globals)``.
        :param log_interval: dump the logger every this many gradient steps.
        :param tb_log_name: TensorBoard run name (default: the algorithm's name).
        :param reset_num_timesteps: ``False`` continues the count (and the logs) of a run.
        :param progress_bar: show a tqdm/rich progress bar.
        :return: the agent itself.

        **Resuming and determinism.** A file saved at step N (by :meth:`save` or SB3's
        ``CheckpointCallback``) holds the weights, the optimizer state, the warm-up position,
        the window sampler's RNG state and torch's RNG state (dropout). ``load(path,
        dataset=same_data)`` followed by ``learn(M, reset_num_timesteps=False)`` continues that
        run: on CPU the weights after N + M steps are bit-identical to those of one
        uninterrupted run of N + M steps with the same seed (same torch version and thread
        count). Likewise the same seed and data give bit-identical weights, and so the same
        evaluation returns on a seeded env. On CUDA the RNG states are saved and restored too,
        but some GPU kernels are not deterministic by default (the backward passes of the
        timestep embedding and of attention, cuBLAS), so runs agree closely but not bit for
        bit; ``torch.use_deterministic_algorithms(True)`` with
        ``CUBLAS_WORKSPACE_CONFIG=:4096:8`` is PyTorch's way to make them repeatable on one
        GPU model, at some speed cost. Results never match bit for bit across CPU and GPU, GPU
        models, or torch versions.
        """
        # Whole floats pass, as in SB3, where learn(1e5) is common.
        if (not isinstance(total_timesteps, numbers.Real) or isinstance(total_timesteps, bool)
                or not float(total_timesteps).is_integer() or total_timesteps < 0):
            raise ValueError(f"total_timesteps (gradient steps) must be an integer >= 0, got "
                             f"{total_timesteps!r}")
        total_timesteps = int(total_timesteps)
        if self.sampler is None:
            raise RuntimeError("this agent has no dataset to learn from: pass one to "
                               "load(..., dataset=...) or call set_dataset(...)")
        if reset_num_timesteps:
            self.num_timesteps = 0
        if not getattr(self, "_custom_logger", False):
            self._logger = configure_logger(self.verbose, self.tensorboard_log,
                                            tb_log_name or self.default_log_name,
                                            reset_num_timesteps)
        callback = self._init_callback(callback, progress_bar)
        total_timesteps = self.num_timesteps + total_timesteps
        callback.on_training_start(locals(), globals())
        self._restore_torch_rng()
        for net in self.networks.values():
            net.train()
        sums: dict[str, float] = {}
        since_dump = 0
        while self.num_timesteps < total_timesteps:
            logs = self._train_step(self.sampler.sample(self.config.batch_size))
            self.num_timesteps += 1
            self._n_updates += 1
            since_dump += 1
            for key, value in logs.items():
                sums[key] = sums.get(key, 0.0) + value
            callback.update_locals(locals())
            keep_going = callback.on_step()
            for net in self.networks.values():
                net.train()  # an evaluation callback may have switched to eval mode
            if log_interval and (self.num_timesteps % log_interval == 0 or not keep_going):
                for key, value in sums.items():
                    self.logger.record(f"train/{key}", value / since_dump)
                self.logger.record("train/learning_rate", self._learning_rate())
                self.logger.record("train/n_updates", self._n_updates)
                self.logger.dump(self.num_timesteps)
                sums, since_dump = {}, 0
            if not keep_going:
                break
        callback.on_training_end()
        return self

    # ------------------------------------------------------------------ acting

    def _flatten(self, observation: Any) -> tuple[torch.Tensor, bool]:
        if _nested_dict(self.observation_space) and not isinstance(observation, Mapping):
            flat, batched = _already_flat(self.observation_space, observation)
        else:
            batched = batch_size_of(self.observation_space, observation) is not None
            if not batched:
                observation = _add_batch_axis(self.observation_space, observation)
            flat = flatten_batch(self.observation_space, observation)
        finite = np.isfinite(flat).all(axis=1)
        if not finite.all():
            where = f" (env {int(np.argmin(finite))})" if batched else ""
            raise ValueError(f"observation contains NaN or inf{where}")
        flat = torch.as_tensor(flat, device=self.device)
        return (flat - self.state_mean) / self.state_std, batched

    def _check_context(self, state: Any, n: int) -> None:
        if not isinstance(state, RolloutContext):
            raise TypeError(f"state must be the RolloutContext that predict() returned (or "
                            f"None), got {type(state).__name__}")
        if state.n_envs != n:
            raise ValueError(f"state holds {state.n_envs} envs but {n} observations came in")
        widths = {name: value.shape[-1] for name, value in state.fields.items()}
        if state.mask.shape[1] != self.config.context_length or widths != self._context_widths():
            raise ValueError(
                f"state was made by another agent: it holds {state.mask.shape[1]} steps of "
                f"{widths}, this agent keeps {self.config.context_length} steps of "
                f"{self._context_widths()}"
            )

    def reset(self) -> None:
        """Forget the agent's own context (the one :meth:`predict` uses with ``state=None``)."""
        self._context = None

    def predict(
        self,
        observation: Any,
        state: RolloutContext | None = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, RolloutContext]:
        """The action for ``observation``, SB3's recurrent-policy convention.

        :param observation: one observation or a batch (one per env); Dict observations as
            mappings of arrays.
        :param state: the context returned by the previous call (``None``: the agent's own,
            cleared by :meth:`reset`).
        :param episode_start: per env, True where a new episode begins (clears its history).
        :param deterministic: accepted for SB3 compatibility; the policies are deterministic.
        :return: ``(actions, state)``; unbatched in, unbatched out.
        """
        return self._predict_with(self._act, observation, state, episode_start)

    def _predict_with(
        self,
        act: Callable[[RolloutContext, torch.Tensor], torch.Tensor],
        observation: Any,
        state: RolloutContext | None,
        episode_start: np.ndarray | None,
    ) -> tuple[np.ndarray, RolloutContext]:
        """:meth:`predict` with ``act`` in place of :meth:`_act` (e.g. an oracle sub-goal)."""
        actions, context, batched = self._advance(observation, state, episode_start, act)
        n = context.n_envs
        actions = actions.cpu().numpy().astype(self.action_space.dtype)
        actions = np.clip(actions, self.action_space.low, self.action_space.high)
        actions = actions.reshape(n, *self.action_space.shape)
        return (actions if batched else actions[0]), context

    def _advance(
        self,
        observation: Any,
        state: RolloutContext | None,
        episode_start: np.ndarray | None,
        step: Callable[[RolloutContext, torch.Tensor], torch.Tensor],
    ) -> tuple[torch.Tensor, RolloutContext, bool]:
        """Flatten and normalise ``observation``, pick and reset the context, then run
        ``step(context, states)`` in inference mode; returns its output, the context and
        whether the input was batched. :meth:`predict` steps with :meth:`_act`."""
        states, batched = self._flatten(observation)
        n = len(states)
        if state is not None:
            self._check_context(state, n)
        context = self._context if state is None else state
        if context is None or context.n_envs != n:
            context = RolloutContext(n, self.config.context_length, self._context_widths(),
                                     self.device, keep=self.config.context_keep)
        if episode_start is not None:
            context.reset(_episode_starts(episode_start, n))
        max_t = self.data_stats["max_timestep"]
        if bool((context.t >= max_t).any()):
            raise RuntimeError(
                f"the context has run past the {max_t} timesteps the model knows; a new episode "
                "began without notice: pass episode_start to predict() or call agent.reset()"
            )
        for net in self.networks.values():
            if net.training:  # eval() walks every module: only switch when needed
                net.eval()
        with torch.inference_mode():
            output = step(context, states)
        if state is None:
            self._context = context
        return output, context, batched

    # ------------------------------------------------------------------ saving

    def _metadata(self) -> dict[str, Any]:
        import hdt_agent

        return {
            "algorithm": type(self).__name__,
            "config": dataclasses.asdict(self.config),
            "observation_space": space_to_json(self.observation_space),
            "action_space": space_to_json(self.action_space),
            "state_mean": self.state_mean.cpu().tolist(),
            "state_std": self.state_std.cpu().tolist(),
            "data_stats": self.data_stats,
            "num_timesteps": self.num_timesteps,
            "n_updates": self._n_updates,
            "seed": self.seed,
            "rng": {"sampler": (self.sampler.get_rng_state() if self.sampler is not None
                                else self._saved_sampler_rng),
                    "torch": self._torch_rng_state()},
            "versions": {"hdt_agent": hdt_agent.__version__, "torch": torch.__version__,
                         "numpy": np.__version__, "python": platform.python_version()},
        }

    def save(self, path: str | Path) -> Path:
        """Save to a zip of JSON and safetensors (no pickle); ``.zip`` is added when missing.

        :return: the path written.
        """
        return write_agent_file(path, self._metadata(), self.networks, self.optimizers)

    @classmethod
    def load(
        cls,
        path: str | Path,
        env: gym.Env | VecEnv | None = None,
        device: torch.device | str = "auto",
        dataset: Any = None,
        **kwargs: Any,
    ) -> OfflineAgent:
        """Load an agent saved by :meth:`save`. Nothing in the file is executed.

        Every part of the file is checked before it is used: the metadata field by field, and
        every tensor against the model the metadata describes (built on the meta device first,
        so a file cannot make the loader allocate more than its own size). Training continues
        exactly where the saved run stopped: the sampler's RNG state goes to the first dataset
        given (``dataset`` here or :meth:`set_dataset` later) and torch's RNG state is restored
        when :meth:`learn` starts (see :meth:`learn` for what is deterministic).

        :param path: the zip.
        :param env: evaluation env; checked against the saved spaces.
        :param device: where to put the networks.
        :param dataset: demonstrations to continue training on (optional).
        :param kwargs: ``verbose``, ``tensorboard_log``, and ``context_keep``, which sets how
            the agent acts (see :class:`RolloutContext`) in place of the saved value.
        :raises FileNotFoundError: if there is no such file.
        :raises AgentFileError: on a file that is not a readable agent of this class, naming
            what is wrong.
        :raises ValueError: if ``env`` or ``dataset`` does not match the agent's spaces.
        """
        unknown = sorted(set(kwargs) - {"verbose", "tensorboard_log", "context_keep"})
        if unknown:
            raise TypeError(f"unexpected arguments {unknown} for {cls.__name__}.load; the "
                            "hyper-parameters come from the file")
        metadata, weights, optim_tensors, optim_groups = read_agent_file(path)
        fields = _parse_metadata(cls, path, metadata)
        config = fields["config"]
        if "context_keep" in kwargs:
            config = dataclasses.replace(config, context_keep=kwargs["context_keep"])
        agent = cls.__new__(cls)
        agent._setup_fields(config, fields["observation_space"],
                            fields["action_space"], fields["state_mean"], fields["state_std"],
                            fields["data_stats"], fields["seed"], device,
                            kwargs.get("verbose", 0), kwargs.get("tensorboard_log"))
        try:
            layout = agent._network_layout()
        except (ValueError, TypeError, RuntimeError, IndexError, KeyError) as error:
            raise AgentFileError(f"{path}: the metadata describes a model that cannot be built "
                                 f"({type(error).__name__}: {error})") from None
        check_weights(path, layout, weights)
        agent._setup_networks()
        for name, net in agent.networks.items():
            net.load_state_dict(weights[name], strict=True)
        missing = sorted(set(agent.optimizers) - set(optim_groups))
        if missing:
            raise AgentFileError(f"{path}: optimizer.json has no state for {missing}")
        unexpected = sorted(({key.partition(".")[0] for key in optim_tensors}
                             | set(optim_groups)) - set(agent.optimizers))
        if unexpected:
            raise AgentFileError(f"{path}: optimizer state for unknown optimizers {unexpected}")
        for name, optimizer in agent.optimizers.items():
            check_optimizer(path, name, optimizer, optim_tensors, optim_groups[name])
            optimizer.load_state_dict(optimizer_state(name, optim_tensors, optim_groups[name]))
        agent.num_timesteps, agent._n_updates = fields["num_timesteps"], fields["n_updates"]
        agent._saved_sampler_rng = fields["sampler_rng"]
        agent._saved_torch_rng = agent._checked_torch_rng(path, fields["torch_rng"])
        agent.env = None
        if env is not None:
            agent.set_env(env)
        if dataset is not None:
            agent.set_dataset(dataset)
        return agent

    def _checked_torch_rng(self, path: str | Path,
                           encoded: Mapping[str, str] | None) -> dict[str, torch.Tensor] | None:
        """Decode the file's torch RNG states; a state of the wrong size is a file error."""
        if encoded is None:
            return None
        wanted = {"cpu": torch.get_rng_state()}
        if self.device.type == "cuda" and "cuda" in encoded:
            wanted["cuda"] = torch.cuda.get_rng_state(self.device)
        states = {}
        for key, reference in wanted.items():
            try:
                raw = base64.b64decode(encoded[key], validate=True)
            except (KeyError, TypeError, ValueError, binascii.Error):
                raise AgentFileError(f"{path}: metadata 'rng.torch.{key}' is not a base64 torch "
                                     "RNG state") from None
            if len(raw) != reference.numel():
                raise AgentFileError(f"{path}: metadata 'rng.torch.{key}' has {len(raw)} bytes, "
                                     f"a torch RNG state has {reference.numel()}")
            states[key] = torch.frombuffer(bytearray(raw), dtype=torch.uint8)
        return states

    def __repr__(self) -> str:
        return (f"{type(self).__name__}(num_timesteps={self.num_timesteps}, "
                f"device={self.device}, config={json.dumps(dataclasses.asdict(self.config))})")


def _metadata_error(path: str | Path, key: str, want: str, value: Any) -> AgentFileError:
    return AgentFileError(f"{path}: metadata '{key}' must be {want}, got {value!r:.200}")


def _count(path: str | Path, metadata: Mapping[str, Any], key: str) -> int:
    value = metadata.get(key)
    if not isinstance(value, int) or isinstance(value, bool) or value < 0:
        raise _metadata_error(path, key, "an integer >= 0", value)
    return value


def _vector(path: str | Path, metadata: Mapping[str, Any], key: str, length: int,
            positive: bool = False) -> np.ndarray:
    value = metadata.get(key)
    want = f"a list of {length} finite{' positive' if positive else ''} numbers"
    if not (isinstance(value, list) and len(value) == length
            and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value)):
        raise _metadata_error(path, key, want, value)
    with np.errstate(over="ignore"):  # a value beyond float32 becomes inf, refused below
        array = np.asarray(value, dtype=np.float64).astype(np.float32)
    if not np.isfinite(array).all() or (positive and not (array > 0).all()):
        raise _metadata_error(path, key, want, value)
    return array


def _parse_metadata(cls: type, path: str | Path, metadata: Mapping[str, Any]) -> dict[str, Any]:
    """The typed contents of an agent file's metadata; any bad field is an AgentFileError
    naming it, so nothing malformed reaches torch."""
    algorithm = metadata.get("algorithm")
    if algorithm != cls.__name__:
        raise AgentFileError(f"{path} holds a {algorithm!r} agent; load it with that class, "
                             f"not {cls.__name__}")
    if not isinstance(metadata.get("config"), dict):
        raise _metadata_error(path, "config", "a mapping of hyper-parameters",
                              metadata.get("config"))
    try:
        config = make_config(cls.config_class, metadata["config"])
    except (TypeError, ValueError) as error:
        raise AgentFileError(f"{path}: metadata 'config' is invalid: {error}") from None
    parsed: dict[str, Any] = {"config": config}
    for key in ("observation_space", "action_space"):
        try:
            parsed[key] = space_from_json(metadata.get(key))
        except (ValueError, TypeError) as error:
            raise AgentFileError(f"{path}: metadata '{key}' is invalid: {error}") from None
    if not isinstance(parsed["action_space"], spaces.Box):
        raise _metadata_error(path, "action_space", "a Box space", metadata["action_space"])
    obs_dim = flat_dim(parsed["observation_space"])
    parsed["state_mean"] = _vector(path, metadata, "state_mean", obs_dim)
    parsed["state_std"] = _vector(path, metadata, "state_std", obs_dim, positive=True)
    stats = metadata.get("data_stats")
    if not isinstance(stats, dict):
        raise _metadata_error(path, "data_stats", "a mapping", stats)
    max_timestep = stats.get("max_timestep")
    if not isinstance(max_timestep, int) or isinstance(max_timestep, bool) or max_timestep < 1:
        raise _metadata_error(path, "data_stats.max_timestep", "an integer >= 1", max_timestep)
    for key, value in stats.items():
        if not isinstance(value, (int, float)) or isinstance(value, bool) \
                or not np.isfinite(value):
            raise _metadata_error(path, f"data_stats.{key}", "a finite number", value)
    parsed["data_stats"] = stats
    parsed["num_timesteps"] = _count(path, metadata, "num_timesteps")
    parsed["n_updates"] = _count(path, metadata, "n_updates")
    try:
        parsed["seed"] = _check_seed(metadata.get("seed"))
    except TypeError:
        raise _metadata_error(path, "seed", f"an integer in [0, {_MAX_SEED}] or null",
                              metadata.get("seed")) from None
    rng = metadata.get("rng", {})  # absent from files written before resuming was exact
    if not isinstance(rng, dict):
        raise _metadata_error(path, "rng", "a mapping", rng)
    sampler_rng = rng.get("sampler")
    if sampler_rng is not None:
        try:
            WindowSampler.check_rng_state(sampler_rng)
        except ValueError as error:
            raise AgentFileError(f"{path}: metadata 'rng.sampler' is invalid: {error}") from None
    parsed["sampler_rng"] = sampler_rng
    torch_rng = rng.get("torch")
    if torch_rng is not None and not isinstance(torch_rng, dict):
        raise _metadata_error(path, "rng.torch", "a mapping of base64 RNG states", torch_rng)
    parsed["torch_rng"] = torch_rng
    return parsed


def _episode_starts(episode_start: Any, n: int) -> np.ndarray:
    """``episode_start`` as ``(n,)`` bools; any other length is an error, not a reshape."""
    starts = np.asarray(episode_start)
    if starts.dtype.kind not in "biuf":
        raise TypeError(f"episode_start must be booleans, one per env, got dtype {starts.dtype}")
    if starts.size != n:
        raise ValueError(f"episode_start has {starts.size} entries (shape {starts.shape}) but "
                         f"{n} observations came in: pass one flag per env")
    return starts.reshape(n).astype(bool)


def _check_seed(seed: Any) -> int | None:
    if seed is None:
        return None
    if isinstance(seed, numbers.Integral) and not isinstance(seed, bool) \
            and 0 <= seed <= _MAX_SEED:
        return int(seed)
    raise TypeError(f"seed must be an integer in [0, {_MAX_SEED}] or None, got {seed!r}")


def _check_timestep_embedding(data: TrajectoryDataset, max_timestep: int) -> None:
    """Training windows carry timesteps up to the longest episode's length minus one."""
    longest = int(data.episode_lengths.max())
    if longest > max_timestep:
        episode = int(np.argmax(data.episode_lengths))
        raise ValueError(
            f"episode {episode} of the dataset has {longest} steps, but the timestep embedding "
            f"covers only {max_timestep} (max_timestep={max_timestep}): set max_timestep >= "
            f"{longest}, or leave it None to cover the data and the env's time limit"
        )


def _nested_dict(space: spaces.Space) -> bool:
    return isinstance(space, spaces.Dict) and any(
        isinstance(child, spaces.Dict) for child in space.spaces.values())


def _already_flat(space: spaces.Space, observation: Any) -> tuple[np.ndarray, bool]:
    """A nested-Dict observation that a FlattenObservation wrapper already flattened."""
    dim = flat_dim(space)
    flat = np.asarray(observation, dtype=np.float32)
    if flat.shape == (dim,):
        return flat[None], False
    if flat.ndim == 2 and flat.shape[1] == dim:
        return flat, True
    raise ValueError(f"observation of shape {flat.shape} is neither a dict for {space} nor its "
                     f"flattened vector ({dim},) or a batch (n, {dim}) of them")


def _add_batch_axis(space: spaces.Space, observation: Any) -> Any:
    """One observation as a batch of one, nested Dicts included."""
    if isinstance(space, spaces.Dict):
        return {k: _add_batch_axis(child, observation[k]) for k, child in space.spaces.items()}
    return np.asarray(observation)[None]
