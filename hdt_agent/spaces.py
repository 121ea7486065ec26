"""Observation and action spaces: batched flattening, a JSON form that needs no pickle, and
the action bounds a policy squashes into.

The transformers see every observation as one float32 vector. :func:`flatten_batch` flattens a
batch of Box or (nested) Dict observations exactly as :func:`gymnasium.spaces.flatten` flattens
one, so a Dict observation at predict time lands in the same slots as in the dataset.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
import torch
from gymnasium import spaces

__all__ = ["flatten_batch", "flat_dim", "flat_column_names", "batch_size_of", "space_to_json",
           "space_from_json", "batch_of_one", "first_of_batch", "action_bounds",
           "check_action_space", "same_layout", "infer_action_space", "actions_within"]

# Recorded actions may overshoot their Box by float rounding (a float64 env's bound read back
# as float32, say): by this much they still count as inside.
ACTION_TOLERANCE = 1e-4


def check_action_space(space: spaces.Space, what: str = "the action space") -> spaces.Box:
    """Refuse anything but a Box: the policies' heads are continuous.

    :return: ``space``, a Box.
    :raises TypeError: naming the space.
    """
    if not isinstance(space, spaces.Box):
        raise TypeError(f"{what} is {space}: hdt-agent's policies predict continuous actions "
                        "and need a Box action space; Discrete and MultiDiscrete actions are not "
                        "supported")
    return space


def same_layout(a: spaces.Space, b: spaces.Space) -> bool:
    """Whether two observation spaces flatten to the same slots: Boxes of the same shape
    (whatever their dtype and bounds; the networks see float32 vectors), or Dicts with the
    same keys, in the same order, each of the same layout."""
    if isinstance(a, spaces.Box) and isinstance(b, spaces.Box):
        return a.shape == b.shape
    if isinstance(a, spaces.Dict) and isinstance(b, spaces.Dict):
        return list(a.spaces) == list(b.spaces) and all(
            same_layout(a[k], b[k]) for k in a.spaces)
    return False


def infer_action_space(actions: np.ndarray) -> spaces.Box:
    """The action Box of recorded actions ``(n, act_dim)`` when nobody says what it is:
    ``[-1, 1]`` when every action lies there (the usual bound, which the data need not touch),
    else the data's own range per dimension.

    :raises TypeError: for integer or boolean actions (a Discrete env's).
    """
    actions = np.asarray(actions)
    if actions.dtype.kind in "biu":
        raise TypeError(f"the actions are {actions.dtype} numbers, as a Discrete env's: "
                        "hdt-agent's policies predict continuous actions and need a Box action "
                        "space; Discrete and MultiDiscrete actions are not supported")
    actions = actions.astype(np.float32).reshape(len(actions), -1)
    if np.all(np.abs(actions) <= 1 + ACTION_TOLERANCE):
        return spaces.Box(-1.0, 1.0, actions.shape[1:], np.float32)
    return spaces.Box(actions.min(axis=0), actions.max(axis=0), dtype=np.float32)


def actions_within(space: spaces.Box, actions: np.ndarray) -> np.ndarray:
    """Per row of ``actions`` ``(n, act_dim)``, whether it lies in ``space`` up to
    :data:`ACTION_TOLERANCE`."""
    low, high = space.low.reshape(1, -1), space.high.reshape(1, -1)
    return np.all((actions >= low - ACTION_TOLERANCE) & (actions <= high + ACTION_TOLERANCE),
                  axis=1)


def _check_supported(space: spaces.Space) -> None:
    if isinstance(space, spaces.Dict):
        for child in space.spaces.values():
            _check_supported(child)
    elif not isinstance(space, spaces.Box):
        raise TypeError(
            f"observations must be Box or Dict-of-Box spaces, got {space}; wrap the env with "
            "gymnasium.wrappers.FlattenObservation or another wrapper that makes it a Box"
        )


def flat_dim(space: spaces.Space) -> int:
    """Length of the flat vector of one observation of ``space`` (Box or nested Dict of Box)."""
    _check_supported(space)
    return int(spaces.flatdim(space))


def flat_column_names(space: spaces.Space, name: str = "observations") -> list[str]:
    """Per column of a flattened observation, the part of ``space`` it comes from.

    :param space: a Box or (nested) Dict of Box.
    :param name: the name of the whole observation, e.g. ``"observations"``.
    :return: ``flat_dim(space)`` names like ``"observations['achieved_goal']"``.
    """
    if isinstance(space, spaces.Dict):
        return [column for key, child in space.spaces.items()
                for column in flat_column_names(child, f"{name}[{key!r}]")]
    return [name] * flat_dim(space)


def _as_numeric_array(name: str, value: Any) -> np.ndarray:
    """``value`` as a numeric array; strings, objects and ragged nestings are a clear error."""
    try:
        array = np.asarray(value)
    except ValueError as error:  # numpy refuses ragged nestings
        raise ValueError(f"{name} is not a rectangular array of numbers ({error})") from None
    if array.dtype.kind not in "biuf":
        raise ValueError(
            f"{name} has dtype {array.dtype}; observations must be arrays of numbers "
            "(bool, int or float)"
        )
    return array


def _check_keys(space: spaces.Dict, observation: Any, name: str) -> None:
    """``observation`` must be a mapping holding every key of the Dict ``space``."""
    if not isinstance(observation, Mapping):
        raise ValueError(f"{name} must be a dict with keys {list(space.spaces)}, got "
                         f"{type(observation).__name__}")
    missing = [k for k in space.spaces if k not in observation]
    if missing:
        raise ValueError(f"{name} is missing keys {missing} of {list(space.spaces)}")


def _batch_sizes(space: spaces.Space, observation: Any, name: str) -> dict[str, int | None]:
    """Per Box leaf of ``space`` (named like ``observation['goal']``): None or batch size."""
    if isinstance(space, spaces.Dict):
        _check_keys(space, observation, name)
        sizes: dict[str, int | None] = {}
        for key, child in space.spaces.items():
            sizes.update(_batch_sizes(child, observation[key], f"{name}[{key!r}]"))
        return sizes
    _check_supported(space)
    shape = _as_numeric_array(name, observation).shape
    if shape == space.shape:
        return {name: None}
    if shape[1:] == space.shape:
        return {name: shape[0]}
    raise ValueError(
        f"{name} has shape {shape}, which fits neither {space} nor a batch of it "
        f"(expected {space.shape} or (n, *{space.shape}))"
    )


def batch_size_of(space: spaces.Space, observation: Any) -> int | None:
    """``None`` if ``observation`` is one observation of ``space``, else its batch size.

    :param space: the observation space (Box or Dict of Box, nested Dicts allowed).
    :param observation: one observation or a batch; Dict observations as mappings of arrays.
    :raises ValueError: naming the part at fault, if a part is not numeric, a Dict key is
        missing, a shape fits neither one observation nor a batch, or the parts of a Dict
        observation disagree on the batch size.
    """
    sizes = _batch_sizes(space, observation, "observation")
    if len(set(sizes.values())) > 1:
        described = ", ".join(f"{k}: {'unbatched' if n is None else f'batch of {n}'}"
                              for k, n in sizes.items())
        raise ValueError(f"the parts of the observation disagree on the batch size ({described})")
    return next(iter(sizes.values()))


def flatten_batch(space: spaces.Space, observations: Any, name: str = "observation") -> np.ndarray:
    """Flatten a batch of observations to a ``(n, flat_dim)`` float32 array.

    :param space: the observation space (Box or Dict of Box, nested Dicts allowed).
    :param observations: an array ``(n, *space.shape)`` for a Box, or a mapping of such arrays
        (each with the same leading ``n``) for a Dict.
    :param name: what to call the observations in error messages.
    :raises ValueError: naming the part at fault, if a part is not numeric, has the wrong shape,
        or a Dict key is missing.
    """
    if isinstance(space, spaces.Dict):
        _check_keys(space, observations, name)
        parts = [flatten_batch(child, observations[k], f"{name}[{k!r}]")
                 for k, child in space.spaces.items()]
        lengths = {len(part) for part in parts}
        if len(lengths) > 1:
            raise ValueError(f"the parts of {name} have different batch sizes {sorted(lengths)}")
        return np.concatenate(parts, axis=1)
    _check_supported(space)
    array = _as_numeric_array(name, observations)
    if array.ndim == 0 or array.shape[1:] != space.shape:
        raise ValueError(f"{name} has shape {array.shape}, expected (n, *{space.shape}) "
                         f"for {space}")
    return array.astype(np.float32, copy=False).reshape(len(array), -1)


def space_to_json(space: spaces.Space) -> dict[str, Any]:
    """A JSON-ready description of a Box or (nested) Dict space."""
    if isinstance(space, spaces.Dict):
        return {
            "type": "Dict",
            "spaces": [[key, space_to_json(child)] for key, child in space.spaces.items()],
        }
    if isinstance(space, spaces.Box):
        return {
            "type": "Box",
            "low": space.low.tolist(),
            "high": space.high.tolist(),
            "shape": list(space.shape),
            "dtype": str(space.dtype),
        }
    raise TypeError(f"cannot describe space {space} as JSON: only Box and Dict are supported")


def space_from_json(data: Any) -> spaces.Space:
    """Rebuild a space written by :func:`space_to_json`.

    :param data: the description (e.g. read from an agent file's metadata; any JSON value,
        checked).
    :raises ValueError: if the description is malformed.
    """
    try:
        kind = data["type"]
        if kind == "Dict":
            children = [(key, space_from_json(child)) for key, child in data["spaces"]]
            keys = [key for key, _ in children]
            if not all(isinstance(key, str) for key in keys) or len(set(keys)) != len(keys):
                raise ValueError(f"Dict keys must be distinct strings, got {keys}")
            return spaces.Dict(dict(children))
        if kind == "Box":
            shape = tuple(int(n) for n in data["shape"])
            if any(n < 0 for n in shape):
                raise ValueError(f"negative dimension in shape {shape}")
            dtype = np.dtype(data["dtype"])
            # json writes +-inf as Infinity/-Infinity, which json.loads reads back as floats.
            low = np.asarray(data["low"], dtype=np.float64).reshape(shape)
            high = np.asarray(data["high"], dtype=np.float64).reshape(shape)
            return spaces.Box(low=low.astype(dtype), high=high.astype(dtype), dtype=dtype)
    except (KeyError, TypeError, ValueError) as error:
        raise ValueError(f"malformed space description {data!r:.200}: {error}") from None
    raise ValueError(f"unsupported space type {kind!r} (expected 'Box' or 'Dict')")


def batch_of_one(space: spaces.Space, observation: Any) -> Any:
    """One observation of ``space`` as a batch of one (nested Dicts included).

    :param space: the observation's space.
    :param observation: one observation of it.
    """
    if isinstance(space, spaces.Dict):
        return {k: batch_of_one(child, observation[k]) for k, child in space.spaces.items()}
    return np.asarray(observation)[None]


def first_of_batch(space: spaces.Space, observations: Any) -> Any:
    """The first observation of a batch of ``space`` (the inverse of :func:`batch_of_one`).

    :param space: the observations' space.
    :param observations: a batch of them.
    """
    if isinstance(space, spaces.Dict):
        return {k: first_of_batch(child, observations[k]) for k, child in space.spaces.items()}
    return observations[0]


def action_bounds(space: spaces.Box) -> dict[str, torch.Tensor | None]:
    """``out_low`` / ``out_high`` for a policy network: the flat bounds of the action ``space``
    as float32 tensors, or ``None`` for both when any is infinite (nothing to squash into; see
    :func:`hdt_agent.models.register_bounds`).

    :param space: the agent's action space.
    """
    low, high = space.low.reshape(-1), space.high.reshape(-1)
    if not (np.all(np.isfinite(low)) and np.all(np.isfinite(high))):
        return {"out_low": None, "out_high": None}
    return {"out_low": torch.as_tensor(low, dtype=torch.float32),
            "out_high": torch.as_tensor(high, dtype=torch.float32)}
