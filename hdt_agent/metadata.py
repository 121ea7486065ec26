"""What an agent file says besides its tensors: the JSON metadata, written and checked.

:func:`agent_metadata` writes it; :func:`parse_metadata` reads it back into typed values
(:class:`AgentFile`), refusing any malformed field with an :class:`AgentFileError` that names it.
The tensors themselves are checked by :mod:`hdt_agent.save_format`.
"""

from __future__ import annotations

import base64
import binascii
import dataclasses
import platform
from collections.abc import Mapping
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
import torch
from gymnasium import spaces

from hdt_agent._version import __version__
from hdt_agent.config import (
    MAX_SEED,
    AgentSpec,
    DataStats,
    OfflineConfig,
    check_context_keep,
    check_seed,
    make_config,
)
from hdt_agent.data import WindowSampler
from hdt_agent.save_format import AgentFileError
from hdt_agent.spaces import flat_dim, space_from_json, space_to_json

__all__ = ["AgentFile", "ResumeRng", "agent_metadata", "parse_metadata", "torch_rng_states",
           "restore_torch_rng"]


class AgentFile(NamedTuple):
    """The typed metadata of an agent file."""

    config: OfflineConfig  # the agent's config dataclass
    spec: AgentSpec
    context_keep: int | None
    num_timesteps: int
    n_updates: int
    sampler_rng: dict[str, Any] | None  # WindowSampler.get_rng_state()
    torch_rng: dict[str, torch.Tensor] | None  # "cpu" (and "cuda") RNG states


def agent_metadata(algorithm: str, config: OfflineConfig, spec: AgentSpec, context_keep: int | None,
                   num_timesteps: int, n_updates: int, sampler_rng: dict[str, Any] | None,
                   torch_rng: dict[str, torch.Tensor]) -> dict[str, Any]:
    """The JSON metadata of an agent file (see :class:`AgentFile` for the fields)."""
    return {
        "algorithm": algorithm,
        "config": dataclasses.asdict(config),
        "acting": {"context_keep": context_keep},
        "observation_space": space_to_json(spec.observation_space),
        "action_space": space_to_json(spec.action_space),
        "state_mean": np.asarray(spec.state_mean, dtype=np.float32).tolist(),
        "state_std": np.asarray(spec.state_std, dtype=np.float32).tolist(),
        "data_stats": dataclasses.asdict(spec.data_stats),
        "num_timesteps": num_timesteps,
        "n_updates": n_updates,
        "seed": spec.seed,
        "rng": {"sampler": sampler_rng, "torch": encode_torch_rng(torch_rng)},
        "versions": {"hdt_agent": __version__, "torch": torch.__version__,
                     "numpy": np.__version__, "python": platform.python_version()},
    }


def torch_rng_states(device: torch.device) -> dict[str, torch.Tensor]:
    """torch's RNG states now (dropout draws from them): the CPU's, and the GPU's on CUDA."""
    states = {"cpu": torch.get_rng_state()}
    if device.type == "cuda":
        states["cuda"] = torch.cuda.get_rng_state(device)
    return states


def restore_torch_rng(states: Mapping[str, torch.Tensor], device: torch.device) -> None:
    """Set torch's RNG streams to ``states`` (from :func:`torch_rng_states` or a file)."""
    torch.set_rng_state(states["cpu"])
    if device.type == "cuda" and "cuda" in states:
        torch.cuda.set_rng_state(states["cuda"], device)


class ResumeRng:
    """The RNG states a loaded agent continues its run from, each handed over once: the
    sampler's to the first dataset it is given, torch's (dropout) when training starts. Until
    then a file saved from the agent keeps them, so that a run resumes exactly where it stopped.

    :param sampler: :meth:`WindowSampler.get_rng_state` of the saved run (``None``: none).
    :param torch_states: :func:`torch_rng_states` of the saved run (``None``: none).
    """

    def __init__(self, sampler: dict[str, Any] | None = None,
                 torch_states: dict[str, torch.Tensor] | None = None) -> None:
        self.sampler = sampler
        self.torch = torch_states

    def to_sampler(self, sampler: WindowSampler) -> None:
        """Give ``sampler`` the saved state, if it has not gone to another one."""
        if self.sampler is not None:
            sampler.set_rng_state(self.sampler)
            self.sampler = None

    def to_torch(self, device: torch.device) -> None:
        """Restore torch's saved RNG states, if not done yet."""
        if self.torch is not None:
            restore_torch_rng(self.torch, device)
            self.torch = None

    def states(self, sampler: WindowSampler | None,
               device: torch.device) -> tuple[dict[str, Any] | None, dict[str, torch.Tensor]]:
        """The states to save now: ``sampler``'s (else the saved one) and torch's (the saved
        ones while they wait to be restored, else the current ones)."""
        sampler_rng = sampler.get_rng_state() if sampler is not None else self.sampler
        return sampler_rng, self.torch or torch_rng_states(device)


def encode_torch_rng(states: Mapping[str, torch.Tensor]) -> dict[str, str]:
    """torch RNG states (uint8 tensors) as base64 text for the JSON metadata."""
    return {k: base64.b64encode(v.numpy().tobytes()).decode("ascii") for k, v in states.items()}


def decode_torch_rng(path: str | Path, encoded: Mapping[str, str] | None,
                     device: torch.device) -> dict[str, torch.Tensor] | None:
    """The file's torch RNG states for ``device``; a state of the wrong size is a file error."""
    if encoded is None:
        return None
    wanted = {"cpu": torch.get_rng_state()}
    if device.type == "cuda" and "cuda" in encoded:
        wanted["cuda"] = torch.cuda.get_rng_state(device)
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


def parse_metadata(algorithm_name: str, config_class: type[OfflineConfig], path: str | Path,
                   metadata: Mapping[str, Any], device: torch.device) -> AgentFile:
    """The typed contents of an agent file's metadata, for the agent class named
    ``algorithm_name`` with hyper-parameters ``config_class``, on ``device``; any bad field is
    an :class:`AgentFileError` naming it, so nothing malformed reaches torch."""
    algorithm = metadata.get("algorithm")
    if algorithm != algorithm_name:
        raise AgentFileError(f"{path} holds a {algorithm!r} agent; load it with that class, "
                             f"not {algorithm_name}")
    if not isinstance(metadata.get("config"), dict):
        raise _metadata_error(path, "config", "a mapping of hyper-parameters",
                              metadata.get("config"))
    hyperparameters = dict(metadata["config"])
    # Files written before acting options left the config kept context_keep there.
    acting = metadata.get("acting", {"context_keep": hyperparameters.pop("context_keep", None)})
    if not isinstance(acting, dict) or set(acting) != {"context_keep"}:
        raise _metadata_error(path, "acting", "a mapping with context_keep", acting)
    try:
        config = make_config(config_class, hyperparameters)
        context_keep = check_context_keep(acting["context_keep"], config.context_length)
    except (TypeError, ValueError) as error:
        raise AgentFileError(f"{path}: metadata 'config' is invalid: {error}") from None
    observation_space, action_space = (_space(path, metadata, key)
                                       for key in ("observation_space", "action_space"))
    if not isinstance(action_space, (spaces.Box, spaces.Discrete)):
        raise _metadata_error(path, "action_space", "a Box or Discrete space",
                              metadata["action_space"])
    try:
        obs_dim = flat_dim(observation_space)
    except TypeError as error:
        raise AgentFileError(f"{path}: metadata 'observation_space' is invalid: {error}") from None
    state_mean = _vector(path, metadata, "state_mean", obs_dim)
    state_std = _vector(path, metadata, "state_std", obs_dim, positive=True)
    data_stats = _data_stats(path, metadata.get("data_stats"))
    num_timesteps = _count(path, metadata, "num_timesteps")
    n_updates = _count(path, metadata, "n_updates")
    try:
        seed = check_seed(metadata.get("seed"))
    except TypeError:
        raise _metadata_error(path, "seed", f"an integer in [0, {MAX_SEED}] or null",
                              metadata.get("seed")) from None
    spec = AgentSpec(observation_space, action_space, state_mean, state_std, data_stats, seed)
    rng = metadata.get("rng", {})  # absent from files written before resuming was exact
    if not isinstance(rng, dict):
        raise _metadata_error(path, "rng", "a mapping", rng)
    sampler_rng = rng.get("sampler")
    if sampler_rng is not None:
        try:
            WindowSampler.check_rng_state(sampler_rng)
        except ValueError as error:
            raise AgentFileError(f"{path}: metadata 'rng.sampler' is invalid: {error}") from None
    torch_rng = rng.get("torch")
    if torch_rng is not None and not isinstance(torch_rng, dict):
        raise _metadata_error(path, "rng.torch", "a mapping of base64 RNG states", torch_rng)
    return AgentFile(config, spec, context_keep, num_timesteps, n_updates, sampler_rng,
                     decode_torch_rng(path, torch_rng, device))


def _space(path: str | Path, metadata: Mapping[str, Any], key: str) -> spaces.Space:
    try:
        return space_from_json(metadata.get(key))
    except (ValueError, TypeError) as error:
        raise AgentFileError(f"{path}: metadata '{key}' is invalid: {error}") from None


def _data_stats(path: str | Path, stats: Any) -> DataStats:
    if not isinstance(stats, dict):
        raise _metadata_error(path, "data_stats", "a mapping", stats)
    known = {f.name for f in dataclasses.fields(DataStats)}
    unknown = sorted(set(stats) - known)
    if unknown:
        raise _metadata_error(path, f"data_stats.{unknown[0]}", f"one of {sorted(known)}",
                              stats[unknown[0]])
    for key in ("max_timestep", "max_episode_length"):
        value = stats.get(key)
        if not isinstance(value, int) or isinstance(value, bool) or value < 1:
            raise _metadata_error(path, f"data_stats.{key}", "an integer >= 1", value)
    for key in ("max_return", "target_return", "rtg_scale"):
        value = stats.get(key)
        optional = key != "max_return"
        if (value is None and optional) or (isinstance(value, (int, float))
                                            and not isinstance(value, bool)
                                            and np.isfinite(value)):
            continue
        raise _metadata_error(path, f"data_stats.{key}", "a finite number", value)
    for key in ("varied_reward_share", "positive_reward_share"):
        share = stats.get(key)
        if share is not None and not (isinstance(share, (int, float))
                                      and not isinstance(share, bool) and 0 <= share <= 1):
            raise _metadata_error(path, f"data_stats.{key}", "a number in [0, 1]", share)
    goal = stats.get("goal")
    if goal is not None:
        if not isinstance(goal, list) or not goal or not all(
                isinstance(v, (int, float)) and not isinstance(v, bool) and np.isfinite(v)
                for v in goal):
            raise _metadata_error(path, "data_stats.goal", "a list of finite numbers", goal)
        stats = {**stats, "goal": tuple(float(v) for v in goal)}
    return DataStats(**stats)
