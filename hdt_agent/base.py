"""The base class of every offline agent: data, env, device, seeding, the training loop,
logging, ``predict`` with per-env context, and save/load.

Subclasses (HDT here, DT and BC in the zoo) say only what is theirs: a hyper-parameter
dataclass, the networks, one gradient step on a batch, and one action from a context. The
pieces live beside this file: hyper-parameters and the agent's spec in :mod:`hdt_agent.config`,
the loop's callbacks, optimizers, steps and default logger in :mod:`hdt_agent.training`, the
rollout context, the steps of acting and the data and env an agent is built on in
:mod:`hdt_agent.rollout`, the file's metadata and a loaded run's RNG states in
:mod:`hdt_agent.metadata`, its tensors in :mod:`hdt_agent.save_format`.
"""

from __future__ import annotations

import abc
import dataclasses
import json
from pathlib import Path
from typing import Any, ClassVar, Generic, cast

import gymnasium as gym
import numpy as np
import torch
import torch.nn.functional as F
from gymnasium import spaces
from stable_baselines3.common.logger import Logger
from stable_baselines3.common.type_aliases import MaybeCallback
from stable_baselines3.common.utils import get_device, set_random_seed
from stable_baselines3.common.vec_env import VecEnv
from typing_extensions import Self

from hdt_agent.averaging import WeightAverage
from hdt_agent.config import (
    AgentSpec,
    ConfigT,
    DataStats,
    OfflineConfig,
    check_context_keep,
    check_precision,
    check_seed,
    check_timestep_embedding,
    config_from,
    data_stats_of,
    learning_rate_at,
)
from hdt_agent.data import Batch, DatasetLike, TrajectoryDataset, WindowSampler
from hdt_agent.metadata import ResumeRng, agent_metadata, parse_metadata
from hdt_agent.models import masked_cross_entropy, masked_mse
from hdt_agent.rollout import (
    ActFunction,
    RolloutContext,
    as_vec_env,
    check_spaces,
    choose_context,
    data_and_env,
    env_actions,
    normalised_states,
    start_episodes,
)
from hdt_agent.save_format import (
    check_weights,
    load_states,
    network_layout,
    read_agent_file,
    write_agent_file,
)
from hdt_agent.training import (
    LogSums,
    check_gradient_steps,
    clipped_step,
    default_logger,
    init_callback,
    make_optimizers,
)

__all__ = ["OfflineAgent"]


class OfflineAgent(abc.ABC, Generic[ConfigT]):
    """Base class of the offline agents: the five SB3 verbs and everything they share.

    :param dataset: the demonstrations: a Minari dataset id (on disk), a ``MinariDataset``, a
        :class:`TrajectoryDataset`, or a list of imitation-style trajectories.
    :param env: evaluation env (``gym.Env`` or SB3 ``VecEnv``). ``None`` recovers the Minari
        dataset's evaluation env when there is one. A given env's spaces are the agent's:
        trajectories are read in them, and every recorded action must lie in its action space
        (the error names the first episode and step that does not). Without an env, spaces of
        trajectories are inferred (:meth:`TrajectoryDataset.from_trajectories`). Box and
        Discrete actions are supported: a Discrete policy predicts a logit per action, trains
        with cross-entropy and acts with the most likely action (a sampled one with
        ``predict(..., deterministic=False)``).
    :param config: the hyper-parameters as one object, an instance of the agent's
        :attr:`config_class` (e.g. ``HDTConfig.paper()``); ``None``: its defaults. Keyword
        hyper-parameters override its fields, the object itself unchanged:
        ``HDTAgent(data, config=HDTConfig.paper(), warmup_steps=500)`` is the paper's HDT with
        a short warm-up. Another class's config (a ``DTConfig`` for HDT) is a ``TypeError``.
    :param seed: seeds python, numpy, torch and the window sampler.
    :param device: ``"auto"`` (CUDA when available), ``"cpu"``, ``"cuda"``, or a torch device.
    :param verbose: 0 silent, 1 training logs on stdout.
    :param tensorboard_log: folder for TensorBoard logs (``None``: none).
    :param context_keep: how the agent acts, not how it trains: the steps a full rollout
        context restarts from (1 to ``context_length``; ``None``: ``context_length``, the
        sliding window). Smaller is faster (see :class:`~hdt_agent.rollout.RolloutContext`).
    :param precision: ``"fp32"`` (the default, and the reference of every committed result)
        or ``"bf16"``: the networks' forward passes, in training and acting, run under
        ``torch.autocast`` to bfloat16 (weights, optimizer states and losses stay float32).
        Faster on CUDA and on CPUs with bfloat16 units (AVX-512 BF16, AMX); elsewhere CPU
        autocast emulates it and is slower. Like ``device``, not saved in the file.
    :param hyperparameters: fields of the agent's config dataclass, alone or over ``config``'s;
        unknown names are an error.

    With ``ema_decay`` > 0 the agent acts (``predict``, evaluations, saved files) with an
    exponential moving average of the weights it trains (:mod:`hdt_agent.averaging`); set
    ``agent.act_with_average = False`` to act with the trained weights themselves.
    """

    config_class: ClassVar[type[OfflineConfig]] = OfflineConfig
    default_log_name: ClassVar[str] = "Offline"
    #: The networks whose target is the action: their loss and outputs follow the action space.
    action_networks: ClassVar[tuple[str, ...]] = ("policy",)
    config: ConfigT

    def __init__(
        self,
        dataset: DatasetLike,
        env: gym.Env | VecEnv | None = None,
        *,
        config: ConfigT | None = None,
        seed: int | None = None,
        device: torch.device | str = "auto",
        verbose: int = 0,
        tensorboard_log: str | None = None,
        context_keep: int | None = None,
        precision: str = "fp32",
        **hyperparameters: Any,
    ) -> None:
        config = self._config(config, hyperparameters)
        context_keep = check_context_keep(context_keep, config.context_length)
        seed = check_seed(seed)
        data, env = data_and_env(dataset, env)
        data_stats = self._data_stats(data, config, env)
        check_timestep_embedding(data.episode_lengths, data_stats.max_timestep)
        spec = AgentSpec(data.observation_space, data.action_space, data.state_mean,
                         data.state_std, data_stats, seed)
        self._setup(config, spec, device, verbose, tensorboard_log, context_keep, precision)
        self._setup_networks()
        if env is not None:
            self.set_env(env)
        self.set_dataset(data)

    @classmethod
    def from_minari(cls, dataset_id: str, **kwargs: Any) -> Self:
        """The agent for a local Minari dataset and, unless ``env`` is given, its eval env.

        :param dataset_id: e.g. ``"hdt/pointmaze/medium-v0"``; never downloaded.
        :param kwargs: as for the constructor.
        """
        return cls(dataset_id, **kwargs)

    def _config(self, config: OfflineConfig | None, hyperparameters: dict[str, Any]) -> ConfigT:
        """:func:`~hdt_agent.config.config_from` of :attr:`config_class`, ConfigT's class (which
        a ClassVar cannot say: it may not name a type variable)."""
        return cast(ConfigT, config_from(self.config_class, config, hyperparameters))

    def _setup(self, config: ConfigT, spec: AgentSpec, device: torch.device | str, verbose: int,
               tensorboard_log: str | None, context_keep: int | None,
               precision: str = "fp32") -> None:
        """The one construction path of ``__init__`` and :meth:`load`: everything but the
        networks, the env and the dataset; :meth:`load` checks the file's tensors against the
        networks' layout before it builds them (:meth:`_setup_networks`)."""
        self.config = config
        self.spec = spec
        self.context_keep = context_keep
        self.precision = check_precision(precision)
        self.act_with_average = True  # with ema_decay: act with the average (class docstring)
        self._deterministic = True  # the current predict()'s (Discrete actions: argmax)
        self.observation_space = spec.observation_space
        self.action_space = spec.action_space
        self.data_stats = spec.data_stats
        self.seed = spec.seed
        self.verbose = verbose
        self.tensorboard_log = tensorboard_log
        self.device = get_device(device)
        self.num_timesteps = 0
        self._n_updates = 0
        self._logger: Logger | None = None
        self._context: RolloutContext | None = None
        self.sampler: WindowSampler | None = None
        self._resume = ResumeRng()  # a loaded agent's RNG states (see load())
        self.env: VecEnv | None = None
        self.dataset: TrajectoryDataset | None = None
        self._custom_logger = False
        if self.seed is not None:
            set_random_seed(self.seed, using_cuda=self.device.type == "cuda")
        self.state_mean = torch.as_tensor(spec.state_mean, dtype=torch.float32,
                                          device=self.device)
        self.state_std = torch.as_tensor(spec.state_std, dtype=torch.float32, device=self.device)

    def _setup_networks(self) -> None:
        self.networks: dict[str, torch.nn.Module] = self._build_networks()
        for net in self.networks.values():
            net.to(self.device)
        self.optimizers = make_optimizers(self.networks, self.config.learning_rate,
                                          self.config.weight_decay, self.device)
        self.average = (WeightAverage(self.networks, self.config.ema_decay)
                        if self.config.ema_decay else None)

    def _acting_network(self, name: str) -> torch.nn.Module:
        """Network ``name`` as it acts: its weight average when there is one (and
        :attr:`act_with_average`), else the trained network."""
        if self.average is not None and self.act_with_average:
            return self.average.networks[name]
        return self.networks[name]

    def _saved_networks(self) -> dict[str, torch.nn.Module]:
        """The networks a file holds: the trained ones and their averages."""
        return {**self.networks, **(self.average.saved() if self.average else {})}

    # ------------------------------------------------------------------ for subclasses

    def _data_stats(self, data: TrajectoryDataset, config: ConfigT,
                    env: gym.Env | VecEnv | None) -> DataStats:
        """Facts about the data that the networks depend on, saved with the agent."""
        return data_stats_of(data, config.max_timestep, env)

    @abc.abstractmethod
    def _build_networks(self) -> dict[str, torch.nn.Module]:
        """The agent's networks by name, each with its own optimizer (read the spec's fields
        and ``self.config``)."""

    def _make_sampler(self, data: TrajectoryDataset, **labels: Any) -> WindowSampler:
        """The training windows of ``data``, with a subclass's ``labels`` (the sampler's sub-goal,
        goal and returns-to-go options, see :class:`~hdt_agent.sequence.SequenceAgent`)."""
        return WindowSampler(data, self.config.context_length, sampling=self.config.sampling,
                             seed=self.seed, device=self.device, **labels)

    @property
    def discrete_actions(self) -> bool:
        """Whether the agent acts in a Discrete action space (logits and cross-entropy)."""
        return isinstance(self.action_space, spaces.Discrete)

    def _action_loss(self, prediction: torch.Tensor, target: torch.Tensor,
                     mask: torch.Tensor) -> torch.Tensor:
        """An action network's loss on (B, K, width) predictions: the masked mean squared error
        for Box actions, the masked cross-entropy of the logits against the one-hot actions
        for Discrete ones."""
        if self.discrete_actions:
            return masked_cross_entropy(prediction, target, mask)
        return masked_mse(prediction, target, mask)

    def _chosen_actions(self, output: torch.Tensor) -> torch.Tensor:
        """An action network's (n, width) output as the actions taken, in the data's form (what
        the context keeps and :func:`~hdt_agent.rollout.env_actions` reads): Box actions as
        they are; Discrete logits as the one-hot of the most likely action or, in a
        ``predict(..., deterministic=False)``, of one drawn from their softmax."""
        if not self.discrete_actions:
            return output
        logits = output.float()
        choice = (logits.argmax(dim=-1) if self._deterministic
                  else torch.multinomial(logits.softmax(dim=-1), 1)[:, 0])
        return F.one_hot(choice, logits.shape[-1]).to(output.dtype)

    def _sample_batch(self) -> Batch:
        """One training batch: ``batch_size`` windows of the sampler (an agent that trains on
        another kind of batch, e.g. the zoo's transition-based peers, overrides it)."""
        assert self.sampler is not None  # learn() checks it first
        return self.sampler.sample(self.config.batch_size)

    @abc.abstractmethod
    def _train_step(self, batch: Batch) -> dict[str, torch.Tensor]:
        """One gradient step on ``batch``; returns the values to log (``train/<key>``), as
        tensors on the device (the loop reads them only when it logs)."""

    @abc.abstractmethod
    def _context_widths(self) -> dict[str, int]:
        """The rollout context's fields and their widths, e.g. ``{"state": 4, "action": 2}``."""

    @abc.abstractmethod
    def _act(self, context: RolloutContext, states: torch.Tensor) -> torch.Tensor:
        """Push the normalised ``states`` (n, obs_dim) into ``context``; return actions."""

    # ------------------------------------------------------------------ env and data

    def wrap_env(self, env: gym.Env | VecEnv) -> VecEnv:
        """``env`` as the VecEnv this agent evaluates on (spaces checked; a return-conditioned
        agent can read its rewards), e.g. for ``EvalCallback``; ``get_env()`` is one already.

        :param env: a ``gym.Env`` or a ``VecEnv`` with the agent's spaces.
        """
        env = as_vec_env(env)
        check_spaces(self.spec, env.observation_space, env.action_space, "the env")
        return env

    def set_env(self, env: gym.Env | VecEnv) -> None:
        """Use ``env`` (checked against the agent's spaces) for evaluation and callbacks."""
        self.env = self.wrap_env(env)

    def get_env(self) -> VecEnv | None:
        """The evaluation env as a VecEnv, or ``None`` when the agent has none."""
        return self.env

    def set_dataset(self, dataset: DatasetLike) -> None:
        """Train on ``dataset`` from now on (e.g. to continue training a loaded agent, whose
        first dataset gets the saved sampler's RNG state: :class:`~hdt_agent.metadata.ResumeRng`).

        :param dataset: as for the constructor; its spaces must be the agent's, and its
            episodes must fit the timestep embedding (``max_timestep``).
        """
        self.dataset = self._read_dataset(dataset)
        self.sampler = self._make_sampler(self.dataset)
        self._resume.to_sampler(self.sampler)

    def _read_dataset(self, dataset: DatasetLike) -> TrajectoryDataset:
        """``dataset`` as this agent reads data after construction (:meth:`set_dataset`,
        :mod:`hdt_agent.diagnostics`): checked against its spaces and timestep embedding."""
        data = TrajectoryDataset.from_any(dataset)
        check_spaces(self.spec, data.observation_space, data.action_space, "the dataset")
        check_timestep_embedding(data.episode_lengths, self.data_stats.max_timestep)
        return data

    def get_vec_normalize_env(self) -> None:
        """SB3 callbacks ask for this; offline agents normalise states themselves."""
        return None

    # ------------------------------------------------------------------ training

    @property
    def logger(self) -> Logger:
        """The SB3 logger (configured by :meth:`learn` unless :meth:`set_logger` was called)."""
        if self._logger is None:
            self._logger = default_logger(self.verbose, self.tensorboard_log, "", True)
        return self._logger

    def set_logger(self, logger: Logger) -> None:
        """Log with ``logger`` (e.g. ``stable_baselines3.common.logger.configure(path,
        ["stdout", "csv", "tensorboard"])``) instead of the default one."""
        self._logger = logger
        self._custom_logger = True

    def _learning_rate(self) -> float:
        return learning_rate_at(self.config, self._n_updates + 1)

    def autocast(self) -> torch.autocast:
        """The forward passes' precision: bfloat16 autocast on the agent's device with
        ``precision="bf16"``, a context that changes nothing with ``"fp32"``."""
        return torch.autocast(self.device.type, dtype=torch.bfloat16,
                              enabled=self.precision == "bf16")

    def _update(self, name: str, loss: torch.Tensor) -> torch.Tensor:
        """Backward, clip and step network ``name``'s optimizer at the warm-up learning rate;
        returns the gradient norm before clipping (a tensor on the device)."""
        return clipped_step(self.optimizers[name], self.networks[name].parameters(), loss,
                            self._learning_rate(), self.config.grad_clip)

    def learn(
        self,
        total_timesteps: int,
        callback: MaybeCallback = None,
        log_interval: int = 100,
        tb_log_name: str | None = None,
        reset_num_timesteps: bool = True,
        progress_bar: bool = False,
    ) -> Self:
        """Train for ``total_timesteps`` gradient steps on the dataset (offline, no env steps).

        :param total_timesteps: number of gradient steps.
        :param callback: an SB3 callback, a list of them, or a callable ``(locals, globals)``.
        :param log_interval: dump the logger every this many gradient steps.
        :param tb_log_name: TensorBoard run name (default: the algorithm's name).
        :param reset_num_timesteps: ``False`` continues the count (and the logs) of a run.
        :param progress_bar: show a tqdm/rich progress bar.
        :return: the agent itself.

        **Resuming.** ``load(path, dataset=same_data)`` then ``learn(M,
        reset_num_timesteps=False)`` gives on CPU the weights of one uninterrupted run, bit for
        bit (same seed, torch version and threads; on CUDA see the README's "Safety").
        """
        total_timesteps = check_gradient_steps(total_timesteps)
        if self.sampler is None:
            raise RuntimeError("this agent has no dataset to learn from: pass one to "
                               "load(..., dataset=...) or call set_dataset(...)")
        if reset_num_timesteps:
            self.num_timesteps = 0
        if not self._custom_logger:
            self._logger = default_logger(self.verbose, self.tensorboard_log,
                                          tb_log_name or self.default_log_name,
                                          reset_num_timesteps)
        callback = init_callback(callback, progress_bar, self)
        total_timesteps = self.num_timesteps + total_timesteps
        callback.on_training_start(locals(), globals())
        self._resume.to_torch(self.device)  # a loaded run's dropout draws continue
        for net in self.networks.values():
            net.train()
        sums = LogSums()
        while self.num_timesteps < total_timesteps:
            logs = self._train_step(self._sample_batch())
            self.num_timesteps += 1
            self._n_updates += 1
            if self.average is not None:
                self.average.update(self.networks, self._n_updates)
            sums.add(logs)
            callback.update_locals(locals())
            keep_going = callback.on_step()
            for net in self.networks.values():
                net.train()  # an evaluation callback may have switched to eval mode
            if log_interval and (self.num_timesteps % log_interval == 0 or not keep_going):
                sums.dump(self.logger, self.num_timesteps, learning_rate=self._learning_rate(),
                          n_updates=self._n_updates)
            if not keep_going:
                break
        callback.on_training_end()
        return self

    # ------------------------------------------------------------------ acting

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
        :param deterministic: with Discrete actions, ``False`` draws each action from the
            policy's softmax instead of taking the most likely one (torch's global generator,
            which ``seed`` seeds); Box policies are deterministic either way.
        :return: ``(actions, state)``; unbatched in, unbatched out. Box actions have the
            space's shape, Discrete ones are integers (``(n,)`` batched, a 0-d array unbatched).
        """
        return self._predict_with(self._act, observation, state, episode_start, deterministic)

    def _predict_with(self, act: ActFunction, observation: Any, state: RolloutContext | None,
                      episode_start: np.ndarray | None,
                      deterministic: bool = True) -> tuple[np.ndarray, RolloutContext]:
        """:meth:`predict` with ``act`` in place of :meth:`_act` (e.g. an oracle sub-goal)."""
        self._deterministic = bool(deterministic)
        output, context, batched = self._advance(observation, state, episode_start, act)
        actions = env_actions(output, self.action_space, context.n_envs)
        return (actions if batched else np.asarray(actions[0])), context

    def _advance(self, observation: Any, state: RolloutContext | None,
                 episode_start: np.ndarray | None,
                 step: ActFunction) -> tuple[torch.Tensor, RolloutContext, bool]:
        """Flatten and normalise ``observation``, pick and reset the context, then run
        ``step(context, states)`` in inference mode; returns its output, the context and
        whether the input was batched. :meth:`predict` steps with :meth:`_act`."""
        states, batched = normalised_states(self.observation_space, observation, self.state_mean,
                                            self.state_std)
        context = choose_context(state, self._context, len(states), self.config.context_length,
                                 self._context_widths(), self.device, self.context_keep)
        start_episodes(context, episode_start, self.data_stats.max_timestep)
        for net in self.networks.values():
            if net.training:  # eval() walks every module: only switch when needed
                net.eval()
        with torch.inference_mode(), self.autocast():
            output = step(context, states).float()
        if state is None:
            self._context = context
        return output, context, batched

    # ------------------------------------------------------------------ saving

    def _metadata(self) -> dict[str, Any]:
        sampler_rng, torch_rng = self._resume.states(self.sampler, self.device)
        return agent_metadata(type(self).__name__, self.config, self.spec, self.context_keep,
                              self.num_timesteps, self._n_updates, sampler_rng, torch_rng)

    def save(self, path: str | Path) -> Path:
        """Save to a zip of JSON and safetensors (no pickle); ``.zip`` is added when missing.

        :return: the path written.
        """
        return write_agent_file(path, self._metadata(), self._saved_networks(), self.optimizers)

    @classmethod
    def load(
        cls,
        path: str | Path,
        env: gym.Env | VecEnv | None = None,
        device: torch.device | str = "auto",
        dataset: DatasetLike | None = None,
        **kwargs: Any,
    ) -> Self:
        """Load an agent saved by :meth:`save`. Nothing in the file is executed.

        Every part of the file is checked before it is used: the metadata field by field, and
        every tensor against the model the metadata describes (built on the meta device first,
        so a file cannot make the loader allocate more than its own size). Training continues
        where the saved run stopped (:class:`~hdt_agent.metadata.ResumeRng`, :meth:`learn`).

        :param path: the zip.
        :param env: evaluation env; checked against the saved spaces. As in SB3, the file holds
            no env and none is rebuilt: without ``env`` (or a later :meth:`set_env`),
            :meth:`get_env` returns ``None``, while :meth:`predict` works on any matching env.
        :param device: where to put the networks.
        :param dataset: demonstrations to continue training on (optional).
        :param kwargs: ``verbose``, ``tensorboard_log``, ``precision`` (see the constructor),
            and ``context_keep``, which sets how the agent acts in place of the saved value.
        :raises FileNotFoundError: if there is no such file.
        :raises AgentFileError: on a file that is not a readable agent of this class, naming
            what is wrong.
        :raises ValueError: if ``env`` or ``dataset`` does not match the agent's spaces.
        """
        unknown = sorted(set(kwargs) - {"verbose", "tensorboard_log", "context_keep",
                                        "precision"})
        if unknown:
            raise TypeError(f"unexpected arguments {unknown} for {cls.__name__}.load; the "
                            "hyper-parameters come from the file")
        metadata, weights, optim_tensors, optim_groups = read_agent_file(path)
        saved = parse_metadata(cls.__name__, cls.config_class, path, metadata, get_device(device))
        context_keep = saved.context_keep
        if "context_keep" in kwargs:
            context_keep = check_context_keep(kwargs["context_keep"], saved.config.context_length)
        agent = cls.__new__(cls)
        agent._setup(agent._config(saved.config, {}), saved.spec, device, kwargs.get("verbose", 0),
                     kwargs.get("tensorboard_log"), context_keep,
                     kwargs.get("precision", "fp32"))
        layout = network_layout(path, agent._build_networks, bool(saved.config.ema_decay))
        check_weights(path, layout, weights)
        agent._setup_networks()
        load_states(path, agent._saved_networks(), agent.optimizers, weights, optim_tensors,
                    optim_groups)
        agent.num_timesteps, agent._n_updates = saved.num_timesteps, saved.n_updates
        agent._resume = ResumeRng(saved.sampler_rng, saved.torch_rng)
        if env is not None:
            agent.set_env(env)
        if dataset is not None:
            agent.set_dataset(dataset)
        return agent

    def __repr__(self) -> str:
        return (f"{type(self).__name__}(num_timesteps={self.num_timesteps}, "
                f"device={self.device}, config={json.dumps(dataclasses.asdict(self.config))})")
