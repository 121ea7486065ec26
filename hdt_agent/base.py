"""The base class of every offline agent: data, env, device, seeding, training loop, logging,
callbacks, ``predict`` with per-env context, and save/load.

Subclasses (HDT here, DT and BC in the zoo) say only what is theirs: a hyper-parameter
dataclass, the networks, one gradient step on a batch, and one action from a context.
"""

from __future__ import annotations

import dataclasses
import json
import platform
from collections.abc import Mapping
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
from hdt_agent.save_format import optimizer_state, read_agent_file, write_agent_file
from hdt_agent.spaces import batch_size_of, flatten_batch, space_from_json, space_to_json

__all__ = ["OfflineConfig", "OfflineAgent", "RolloutContext", "make_config"]


@dataclasses.dataclass
class OfflineConfig:
    """Hyper-parameters every offline agent shares (the original DT's values)."""

    batch_size: int = 64  # windows per gradient step
    context_length: int = 20  # K, steps per window and in the rollout context
    learning_rate: float = 1e-4  # AdamW
    weight_decay: float = 1e-4  # AdamW
    warmup_steps: int = 10_000  # linear learning-rate warm-up, in gradient steps
    grad_clip: float = 0.25  # max gradient norm per network
    sampling: str = "length"  # "length": episodes in proportion to length; or "uniform"
    # Episode steps the timestep embedding covers; None: the longest of the data's episodes,
    # the env's time limit and 1000 (the original DT's max_ep_len).
    max_timestep: int | None = None


def make_config(config_class: type, hyperparameters: Mapping[str, Any]):
    """Build a hyper-parameter dataclass; unknown keys are an error listing the valid ones."""
    valid = [f.name for f in dataclasses.fields(config_class)]
    unknown = sorted(set(hyperparameters) - set(valid))
    if unknown:
        raise TypeError(f"unknown hyper-parameters {unknown} for {config_class.__name__}; "
                        f"valid ones are {valid}")
    return config_class(**hyperparameters)


class RolloutContext:
    """The last K steps of every env's episode, as tensors, left-padded like training windows.

    This is the recurrent ``state`` that :meth:`OfflineAgent.predict` takes and returns, SB3's
    convention for recurrent policies: pass it back on the next call, with ``episode_start``
    marking envs whose episode just began.

    :param n_envs: number of parallel envs.
    :param context_length: K.
    :param widths: per field name, its width (e.g. ``{"state": 4, "subgoal": 4, "action": 2}``).
    :param device: where the tensors live.
    """

    def __init__(self, n_envs: int, context_length: int, widths: Mapping[str, int],
                 device: torch.device) -> None:
        self.n_envs = n_envs
        self.fields = {k: torch.zeros(n_envs, context_length, w, device=device)
                       for k, w in widths.items()}
        self.timesteps = torch.zeros(n_envs, context_length, dtype=torch.long, device=device)
        self.mask = torch.zeros(n_envs, context_length, dtype=torch.bool, device=device)
        self.t = torch.zeros(n_envs, dtype=torch.long, device=device)  # next step's timestep

    def reset(self, envs: np.ndarray) -> None:
        """Clear the history of the envs where ``envs`` (bool, (n_envs,)) is True."""
        index = torch.as_tensor(np.flatnonzero(envs), device=self.mask.device)
        for value in self.fields.values():
            value[index] = 0
        self.timesteps[index] = 0
        self.mask[index] = False
        self.t[index] = 0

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
        data = self._as_dataset(dataset)
        if env is None and hasattr(data.source, "recover_environment"):
            env = data.source.recover_environment(eval_env=True)
        self._setup(config, data.observation_space, data.action_space, data.state_mean,
                    data.state_std, self._data_stats(data, config, env), env, seed, device, verbose,
                    tensorboard_log)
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
        if seed is not None:
            set_random_seed(seed, using_cuda=self.device.type == "cuda")
        self.state_mean = torch.as_tensor(state_mean, dtype=torch.float32, device=self.device)
        self.state_std = torch.as_tensor(state_std, dtype=torch.float32, device=self.device)
        self.env = None if env is None else self._wrap_env(env)
        self.networks: dict[str, torch.nn.Module] = self._build_networks()
        for net in self.networks.values():
            net.to(self.device)
        self.optimizers = {
            name: torch.optim.AdamW(net.parameters(), lr=config.learning_rate,
                                    weight_decay=config.weight_decay)
            for name, net in self.networks.items()
        }

    # ------------------------------------------------------------------ for subclasses

    def _data_stats(self, data: TrajectoryDataset, config: Any, env: Any) -> dict[str, Any]:
        """JSON-ready facts about the data that the networks depend on (saved with the agent)."""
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
        if not isinstance(env, VecEnv):
            env = DummyVecEnv([lambda: Monitor(env)])
        self._check_spaces(env.observation_space, env.action_space)
        return env

    def _check_spaces(self, observation_space: spaces.Space, action_space: spaces.Space) -> None:
        problems = []
        if observation_space != self.observation_space:
            problems.append(f"observation space {observation_space} != the agent's "
                            f"{self.observation_space}")
        if action_space != self.action_space:
            problems.append(f"action space {action_space} != the agent's {self.action_space}")
        if problems:
            raise ValueError("the env does not match the agent: " + "; ".join(problems))

    def set_env(self, env: gym.Env | VecEnv) -> None:
        """Use ``env`` (checked against the agent's spaces) for evaluation and callbacks."""
        self.env = self._wrap_env(env)

    def get_env(self) -> VecEnv | None:
        """The evaluation env as a VecEnv, or ``None`` when the agent has none."""
        return self.env

    def set_dataset(self, dataset: Any) -> None:
        """Train on ``dataset`` from now on (e.g. to continue training a loaded agent)."""
        data = self._as_dataset(dataset)
        self._check_spaces(data.observation_space, data.action_space)
        self.dataset = data
        self.sampler = self._make_sampler(data)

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
        warmup = max(1, self.config.warmup_steps)
        return self.config.learning_rate * min(1.0, (self._n_updates + 1) / warmup)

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
        """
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
        n = batch_size_of(self.observation_space, observation)
        batched = n is not None
        if not batched:
            observation = _add_batch_axis(self.observation_space, observation)
        flat = torch.as_tensor(flatten_batch(self.observation_space, observation),
                               device=self.device)
        return (flat - self.state_mean) / self.state_std, batched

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
        states, batched = self._flatten(observation)
        n = len(states)
        context = self._context if state is None else state
        if context is None or context.n_envs != n:
            if state is not None:
                raise ValueError(f"state holds {state.n_envs} envs but {n} observations came in")
            context = RolloutContext(n, self.config.context_length, self._context_widths(),
                                     self.device)
        if episode_start is not None:
            context.reset(np.asarray(episode_start, dtype=bool).reshape(n))
        max_t = self.data_stats["max_timestep"]
        if bool((context.t >= max_t).any()):
            raise RuntimeError(
                f"the context has run past the {max_t} timesteps the model knows; a new episode "
                "began without notice: pass episode_start to predict() or call agent.reset()"
            )
        for net in self.networks.values():
            net.eval()
        with torch.inference_mode():
            actions = self._act(context, states)
        if state is None:
            self._context = context
        actions = actions.cpu().numpy().astype(self.action_space.dtype)
        actions = np.clip(actions, self.action_space.low, self.action_space.high)
        actions = actions.reshape(n, *self.action_space.shape)
        return (actions if batched else actions[0]), context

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

        :param path: the zip.
        :param env: evaluation env; checked against the saved spaces.
        :param device: where to put the networks.
        :param dataset: demonstrations to continue training on (optional).
        :param kwargs: ``verbose``, ``tensorboard_log``.
        :raises AgentFileError: on a file that is not a readable agent of this class.
        """
        from hdt_agent.save_format import AgentFileError

        metadata, weights, optim_tensors, optim_groups = read_agent_file(path)
        if metadata.get("algorithm") != cls.__name__:
            raise AgentFileError(f"{path} holds a {metadata.get('algorithm')!r} agent; load it "
                                 f"with that class, not {cls.__name__}")
        try:
            config = make_config(cls.config_class, metadata["config"])
            observation_space = space_from_json(metadata["observation_space"])
            action_space = space_from_json(metadata["action_space"])
            mean = np.asarray(metadata["state_mean"], dtype=np.float32)
            std = np.asarray(metadata["state_std"], dtype=np.float32)
            data_stats = dict(metadata["data_stats"])
            num_timesteps, n_updates = int(metadata["num_timesteps"]), int(metadata["n_updates"])
        except (KeyError, TypeError, ValueError) as error:
            raise AgentFileError(f"{path}: metadata is malformed ({error!r})") from None
        agent = cls.__new__(cls)
        agent._setup(config, observation_space, action_space, mean, std, data_stats, env,
                     metadata.get("seed"), device, kwargs.get("verbose", 0),
                     kwargs.get("tensorboard_log"))
        agent.num_timesteps, agent._n_updates = num_timesteps, n_updates
        for name, net in agent.networks.items():
            try:
                net.load_state_dict(weights.get(name, {}), strict=True)
            except RuntimeError as error:
                raise AgentFileError(f"{path}: the weights of {name!r} do not fit the model: "
                                     f"{str(error).splitlines()[0]}") from None
        extra = sorted(set(weights) - set(agent.networks))
        if extra:
            raise AgentFileError(f"{path}: unexpected networks {extra} in the weights")
        for name, optimizer in agent.optimizers.items():
            try:
                optimizer.load_state_dict(optimizer_state(name, optim_tensors, optim_groups[name]))
            except (KeyError, ValueError, RuntimeError, TypeError) as error:
                raise AgentFileError(f"{path}: optimizer state of {name!r} is malformed "
                                     f"({error!r})") from None
        if dataset is not None:
            agent.set_dataset(dataset)
        return agent

    def __repr__(self) -> str:
        return (f"{type(self).__name__}(num_timesteps={self.num_timesteps}, "
                f"device={self.device}, config={json.dumps(dataclasses.asdict(self.config))})")


def _add_batch_axis(space: spaces.Space, observation: Any) -> Any:
    """One observation as a batch of one, nested Dicts included."""
    if isinstance(space, spaces.Dict):
        return {k: _add_batch_axis(child, observation[k]) for k, child in space.spaces.items()}
    return np.asarray(observation)[None]
