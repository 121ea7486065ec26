"""Acting: the rollout context every ``predict`` call carries, observations made flat, and
the env an agent acts on.

:class:`RolloutContext` is the recurrent ``state`` of SB3's ``predict`` convention: per env,
the recent steps as left-padded tensors, and each network's key/value cache.
"""

from __future__ import annotations

import tempfile
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from gymnasium import spaces
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env import DummyVecEnv, VecEnv

from hdt_agent.config import AgentSpec
from hdt_agent.data import DatasetLike, TrajectoryDataset
from hdt_agent.models import KVCache
from hdt_agent.spaces import (
    ActionSpace,
    batch_of_one,
    batch_size_of,
    decode_actions,
    flat_dim,
    flatten_batch,
    holds_actions,
    same_layout,
)

__all__ = ["ActFunction", "RolloutContext", "as_vec_env", "check_spaces", "choose_context",
           "data_and_env", "env_actions", "episode_starts", "flatten_nested",
           "flatten_observation", "nested_dict", "normalised_states", "same_spaces",
           "recovered_env", "start_episodes"]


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

    def check(self, n: int, context_length: int, widths: Mapping[str, int]) -> None:
        """Refuse a context that does not fit ``n`` observations and an agent keeping
        ``context_length`` steps of ``widths``."""
        if self.n_envs != n:
            raise ValueError(f"state holds {self.n_envs} envs but {n} observations came in")
        have = {name: value.shape[-1] for name, value in self.fields.items()}
        if self.mask.shape[1] != context_length or have != dict(widths):
            raise ValueError(
                f"state was made by another agent: it holds {self.mask.shape[1]} steps of "
                f"{have}, this agent keeps {context_length} steps of {dict(widths)}"
            )


# What acts in a context: ``(context, normalised states (n, obs_dim)) -> output``, e.g. an
# agent's ``_act``.
ActFunction = Callable[[RolloutContext, torch.Tensor], torch.Tensor]


def choose_context(state: Any, own: RolloutContext | None, n_envs: int, context_length: int,
                   widths: Mapping[str, int], device: torch.device,
                   keep: int | None) -> RolloutContext:
    """The context a ``predict`` call of ``n_envs`` observations acts in.

    :param state: the ``state`` that ``predict`` was given: ``None``, or a context that must
        fit ``n_envs`` and the agent (``context_length`` steps of ``widths``).
    :param own: the agent's own context, used when ``state`` is ``None``.
    :param n_envs: the number of observations.
    :param context_length: the agent's K.
    :param widths: the agent's context fields and their widths.
    :param device: where a new context's tensors live.
    :param keep: the agent's ``context_keep``, for a new context.
    :return: ``state`` or ``own``, or a new context where that is ``None`` or holds another
        number of envs.
    :raises TypeError: if ``state`` is not a :class:`RolloutContext`.
    :raises ValueError: if ``state`` does not fit.
    """
    if state is not None:
        if not isinstance(state, RolloutContext):
            raise TypeError(f"state must be the RolloutContext that predict() returned (or "
                            f"None), got {type(state).__name__}")
        state.check(n_envs, context_length, widths)
    context = own if state is None else state
    if context is None or context.n_envs != n_envs:
        context = RolloutContext(n_envs, context_length, widths, device, keep=keep)
    return context


def start_episodes(context: RolloutContext, episode_start: Any, max_timestep: int) -> None:
    """Clear the history of the envs whose episode starts, then refuse a context that has run
    past the timesteps the model knows (an episode that began without notice).

    :param context: the context about to act.
    :param episode_start: one flag per env, True where a new episode begins; ``None``: none.
    :param max_timestep: the rows of the model's timestep embedding.
    :raises RuntimeError: if an env's next timestep is ``max_timestep`` or more.
    """
    if episode_start is not None:
        context.reset(episode_starts(episode_start, context.n_envs))
    if bool((context.t >= max_timestep).any()):
        raise RuntimeError(
            f"the context has run past the {max_timestep} timesteps the model knows; a new "
            "episode began without notice: pass episode_start to predict() or call agent.reset()"
        )


def env_actions(actions: torch.Tensor, action_space: ActionSpace, n_envs: int) -> np.ndarray:
    """The networks' ``actions`` as the envs take them (:func:`~hdt_agent.spaces.decode_actions`):
    a Box's ``(n_envs, *shape)`` of its dtype, clipped to its bounds; a Discrete's ``(n_envs,)``
    integers."""
    return decode_actions(action_space, actions.cpu().numpy(), n_envs)


def episode_starts(episode_start: Any, n: int) -> np.ndarray:
    """``episode_start`` as ``(n,)`` bools; any other length is an error, not a reshape."""
    starts = np.asarray(episode_start)
    if starts.dtype.kind not in "biuf":
        raise TypeError(f"episode_start must be booleans, one per env, got dtype {starts.dtype}")
    if starts.size != n:
        raise ValueError(f"episode_start has {starts.size} entries (shape {starts.shape}) but "
                         f"{n} observations came in: pass one flag per env")
    return starts.reshape(n).astype(bool)


def nested_dict(space: spaces.Space) -> bool:
    """Whether ``space`` is a Dict with a Dict inside (SB3's VecEnvs take one level only)."""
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


def flatten_observation(space: spaces.Space, observation: Any) -> tuple[np.ndarray, bool]:
    """One observation of ``space``, or a batch of them, as ``(n, obs_dim)`` float32 rows,
    and whether it was a batch. A nested Dict's observation may come already flattened (a
    ``FlattenObservation`` env). NaN or inf is an error naming the env."""
    if nested_dict(space) and not isinstance(observation, Mapping):
        flat, batched = _already_flat(space, observation)
    else:
        batched = batch_size_of(space, observation) is not None
        if not batched:
            observation = batch_of_one(space, observation)
        flat = flatten_batch(space, observation)
    finite = np.isfinite(flat).all(axis=1)
    if not finite.all():
        where = f" (env {int(np.argmin(finite))})" if batched else ""
        raise ValueError(f"observation contains NaN or inf{where}")
    return flat, batched


def normalised_states(space: spaces.Space, observation: Any, state_mean: torch.Tensor,
                      state_std: torch.Tensor) -> tuple[torch.Tensor, bool]:
    """``observation`` (one or a batch, see :func:`flatten_observation`) as the ``(n, obs_dim)``
    normalised states the networks take, on the device of ``state_mean``, and whether it was
    a batch.

    :param space: the agent's observation space.
    :param observation: what ``predict`` was given.
    :param state_mean: the flat observations' mean over the data.
    :param state_std: their standard deviation (> 0).
    """
    flat, batched = flatten_observation(space, observation)
    states = torch.as_tensor(flat, device=state_mean.device)
    return (states - state_mean) / state_std, batched


def as_vec_env(env: gym.Env | VecEnv) -> VecEnv:
    """``env`` as a VecEnv: a ``gym.Env`` goes into a one-env ``DummyVecEnv`` with SB3's
    ``Monitor`` (flattened first when its observations are Dicts within a Dict)."""
    if not isinstance(env, (gym.Env, VecEnv)):
        raise TypeError(f"env must be a gymnasium.Env or a Stable-Baselines3 VecEnv, got "
                        f"{type(env).__name__}" + (f": use gymnasium.make({env!r})"
                                                   if isinstance(env, str) else ""))
    if isinstance(env, VecEnv):
        return env
    env = flatten_nested(env)
    return DummyVecEnv([lambda: Monitor(env)])


def recovered_env(dataset: Any) -> gym.Env:
    """A Minari dataset's evaluation env. gymnasium-robotics' mazes write their model file to
    the temp root and never remove it; MuJoCo has read it once the env is made, so it goes."""
    env = dataset.recover_environment(eval_env=True)
    model_file = getattr(env.unwrapped, "tmp_xml_file_path", None)
    if isinstance(model_file, str) and Path(model_file).parent == Path(tempfile.gettempdir()):
        Path(model_file).unlink(missing_ok=True)
    return env


def data_and_env(dataset: DatasetLike, env: gym.Env | VecEnv | None
                 ) -> tuple[TrajectoryDataset, gym.Env | VecEnv | None]:
    """The demonstrations and the evaluation env an agent is built on. A given env's spaces
    are the agent's: trajectories are read in them, a dataset with spaces of its own (inferred
    from arrays, say) is checked against them. Without an env, a Minari dataset's evaluation
    env is recovered (``None`` for other data)."""
    vec_env = None if env is None else as_vec_env(env)
    data = TrajectoryDataset.from_any(dataset, getattr(vec_env, "observation_space", None),
                                      getattr(vec_env, "action_space", None))
    if vec_env is None:
        source = data.source
        recover = hasattr(source, "recover_environment")
        return data, recovered_env(source) if recover else None
    if not same_spaces(vec_env.observation_space, vec_env.action_space, data.observation_space,
                       data.action_space):
        data = data.with_spaces(vec_env.observation_space, vec_env.action_space)
    return data, vec_env


def flatten_nested(env: gym.Env) -> gym.Env:
    """``env``, in a ``FlattenObservation`` wrapper when its observations are Dicts within a
    Dict: SB3's VecEnvs take one level of Dict only (Kitchen nests two), and the networks see
    the flat vector anyway."""
    return gym.wrappers.FlattenObservation(env) if nested_dict(env.observation_space) else env


def same_spaces(observation_space: spaces.Space, action_space: spaces.Space,
                own_observation_space: spaces.Space, own_action_space: spaces.Space) -> bool:
    """Whether the first two spaces are exactly the other two (a nested Dict's flattened
    space counting as that Dict, as :func:`as_vec_env` flattens it)."""
    observations_equal = observation_space == own_observation_space or (
        nested_dict(own_observation_space)
        and observation_space == spaces.flatten_space(own_observation_space))
    return observations_equal and action_space == own_action_space


def check_spaces(spec: AgentSpec, observation_space: spaces.Space, action_space: spaces.Space,
                 what: str) -> None:
    """Refuse spaces (of ``what``: an env, a dataset) the agent of ``spec`` cannot act in:
    observations of another layout (:func:`~hdt_agent.spaces.same_layout`; dtypes and bounds
    may differ, the networks read float32 vectors; a nested Dict's flattened space is the
    agent's too), or an action space that does not hold every action the agent can output
    (:func:`~hdt_agent.spaces.holds_actions`: a Box of the agent's shape holding its bounds, or
    the agent's own Discrete space)."""
    problems = []
    own = spec.observation_space
    if not (same_layout(observation_space, own)
            or (nested_dict(own) and same_layout(observation_space, spaces.flatten_space(own)))):
        problems.append(f"observation space {observation_space} does not fit the agent's {own}")
    own_action = spec.action_space
    if not holds_actions(action_space, own_action):
        problems.append(f"action space {action_space} does not hold the agent's {own_action}")
    if problems:
        raise ValueError(f"{what} does not match the agent: " + "; ".join(problems))
