"""Observation and action spaces: batched flattening and a JSON form that needs no pickle.

The transformers see every observation as one float32 vector. :func:`flatten_batch` flattens a
batch of Box or (nested) Dict observations exactly as :func:`gymnasium.spaces.flatten` flattens
one, so a Dict observation at predict time lands in the same slots as in the dataset.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
from gymnasium import spaces

__all__ = ["flatten_batch", "flat_dim", "batch_size_of", "space_to_json", "space_from_json"]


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


def batch_size_of(space: spaces.Space, observation: Any) -> int | None:
    """``None`` if ``observation`` is one observation of ``space``, else its batch size.

    :raises ValueError: if the shape fits neither one observation nor a batch of them.
    """
    if isinstance(space, spaces.Dict):
        key, child = next(iter(space.spaces.items()))
        if not isinstance(observation, Mapping) or key not in observation:
            raise ValueError(f"expected a dict observation with keys {list(space.spaces)}")
        return batch_size_of(child, observation[key])
    shape = np.shape(observation)
    if shape == space.shape:
        return None
    if shape[1:] == space.shape:
        return shape[0]
    raise ValueError(
        f"observation of shape {shape} fits neither {space} nor a batch of it "
        f"(expected {space.shape} or (n, *{space.shape}))"
    )


def flatten_batch(space: spaces.Space, observations: Any) -> np.ndarray:
    """Flatten a batch of observations to a ``(n, flat_dim)`` float32 array.

    :param space: the observation space (Box or Dict of Box, nested Dicts allowed).
    :param observations: an array ``(n, *space.shape)`` for a Box, or a mapping of such arrays
        (each with the same leading ``n``) for a Dict.
    """
    if isinstance(space, spaces.Dict):
        if not isinstance(observations, Mapping):
            raise ValueError(f"expected a dict observation with keys {list(space.spaces)}")
        missing = [k for k in space.spaces if k not in observations]
        if missing:
            raise ValueError(f"observation is missing keys {missing} of {list(space.spaces)}")
        parts = [flatten_batch(child, observations[k]) for k, child in space.spaces.items()]
        return np.concatenate(parts, axis=1)
    if not isinstance(space, spaces.Box):
        _check_supported(space)
    array = np.asarray(observations, dtype=np.float32)
    return array.reshape(array.shape[0], -1)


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


def space_from_json(data: Mapping[str, Any]) -> spaces.Space:
    """Rebuild a space written by :func:`space_to_json`.

    :raises ValueError: if the description is malformed.
    """
    try:
        kind = data["type"]
        if kind == "Dict":
            return spaces.Dict({key: space_from_json(child) for key, child in data["spaces"]})
        if kind == "Box":
            shape = tuple(int(n) for n in data["shape"])
            dtype = np.dtype(data["dtype"])
            # json writes +-inf as Infinity/-Infinity, which json.loads reads back as floats.
            low = np.asarray(data["low"], dtype=np.float64).reshape(shape)
            high = np.asarray(data["high"], dtype=np.float64).reshape(shape)
            return spaces.Box(low=low.astype(dtype), high=high.astype(dtype), dtype=dtype)
    except (KeyError, TypeError, ValueError) as error:
        raise ValueError(f"malformed space description {data!r}: {error}") from error
    raise ValueError(f"unsupported space type {kind!r} (expected 'Box' or 'Dict')")
