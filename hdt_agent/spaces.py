"""Observation and action spaces: batched flattening, a JSON form that needs no pickle, and
the actions a policy predicts.

The transformers see every observation as one float32 vector. :func:`flatten_batch` flattens a
batch of Box or (nested) Dict observations exactly as :func:`gymnasium.spaces.flatten` flattens
one, so a Dict observation at predict time lands in the same slots as in the dataset.

**Actions** are a Box (continuous, squashed into its bounds when they are finite) or a Discrete
space. The data and the networks hold a Discrete action as its one-hot row
(:func:`encode_actions`), so an action token is embedded by a linear map of the one-hot, i.e.
one learned vector per action, and a policy predicts one logit per action
(:func:`action_width` wide either way); :func:`decode_actions` turns a policy's rows back into
the env's actions.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, TypeAlias

import numpy as np
import torch
from gymnasium import spaces

__all__ = ["ActionSpace", "flatten_batch", "flat_dim", "flat_column_names", "batch_size_of",
           "space_to_json", "space_from_json", "batch_of_one", "first_of_batch", "action_bounds",
           "check_action_space", "same_layout", "infer_action_space", "actions_within",
           "action_width", "encode_actions", "decode_actions", "holds_actions"]

#: The action spaces the policies act in.
ActionSpace: TypeAlias = spaces.Box | spaces.Discrete

UNSUPPORTED_ACTIONS = ("hdt-agent's policies act in Box (continuous) and Discrete action spaces; "
                       "MultiDiscrete, MultiBinary and composite actions are not supported")

# Recorded actions may overshoot their Box by float rounding (a float64 env's bound read back
# as float32, say): by this much they still count as inside.
ACTION_TOLERANCE = 1e-4


def check_action_space(space: spaces.Space, what: str = "the action space") -> ActionSpace:
    """Refuse anything but a Box or a Discrete space.

    :return: ``space``.
    :raises TypeError: naming the space.
    """
    if not isinstance(space, (spaces.Box, spaces.Discrete)):
        raise TypeError(f"{what} is {space}: {UNSUPPORTED_ACTIONS}")
    return space


def action_width(space: ActionSpace) -> int:
    """Width of one action as the networks see it: the Box's size, or the Discrete's number of
    actions (a one-hot row in, a logit per action out)."""
    if isinstance(space, spaces.Discrete):
        return int(space.n)
    return int(np.prod(space.shape))


def encode_actions(space: ActionSpace, actions: Any, n: int) -> np.ndarray:
    """``n`` recorded actions as the ``(n, action_width)`` float32 rows the data holds: a Box's
    flattened, a Discrete's one-hot.

    :raises ValueError: for a Discrete action that is not one of the space's integers, naming
        the first such step.
    """
    if isinstance(space, spaces.Box):
        return np.asarray(actions, dtype=np.float32).reshape(n, -1)
    values = np.asarray(actions)
    if values.size != n or values.dtype.kind not in "biuf":
        raise ValueError(f"{n} actions of {space} must be {n} integers, got an array of shape "
                         f"{values.shape} and dtype {values.dtype}")
    values = values.reshape(n)
    index = values.astype(np.int64) - int(space.start)
    bad = (values != np.round(values)) | (index < 0) | (index >= space.n)
    if bad.any():
        step = int(np.flatnonzero(bad)[0])
        raise ValueError(f"action {values[step].item()!r} at step {step} is not one of {space}'s "
                         f"actions ({int(space.start)} to {int(space.start) + int(space.n) - 1})")
    one_hot = np.zeros((n, int(space.n)), np.float32)
    one_hot[np.arange(n), index] = 1.0
    return one_hot


def decode_actions(space: ActionSpace, rows: np.ndarray, n_envs: int) -> np.ndarray:
    """A policy's ``(n_envs, action_width)`` rows as the envs take them: a Box's clipped to its
    bounds in its dtype and shape, a Discrete's one-hot (or logits) as its action, ``(n_envs,)``
    integers."""
    if isinstance(space, spaces.Discrete):
        return (rows.argmax(axis=1) + int(space.start)).astype(space.dtype)
    array = np.clip(rows.astype(space.dtype), space.low, space.high)
    return array.reshape(n_envs, *space.shape)


def holds_actions(space: spaces.Space, own: ActionSpace) -> bool:
    """Whether every action an agent of action space ``own`` takes is valid in ``space``: a
    Box of ``own``'s shape holding its bounds, or the same Discrete space."""
    if isinstance(own, spaces.Discrete):
        return isinstance(space, spaces.Discrete) and (space.n, space.start) == (own.n,
                                                                                 own.start)
    bounds = np.stack([own.low.reshape(-1), own.high.reshape(-1)])
    return (isinstance(space, spaces.Box) and space.shape == own.shape
            and bool(actions_within(space, bounds).all()))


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


def infer_action_space(actions: np.ndarray) -> ActionSpace:
    """The action space of recorded actions when nobody says what it is. Integers, one per
    step (``(n,)`` or ``(n, 1)``), are a Discrete env's: ``Discrete(max + 1)``, or starting at
    the smallest when it is negative. Floats ``(n, act_dim)`` are a Box: ``[-1, 1]`` when every
    action lies there (the usual bound, which the data need not touch), else the data's own
    range per dimension.

    :raises TypeError: for booleans or several integers per step (MultiBinary and
        MultiDiscrete actions).
    """
    actions = np.asarray(actions)
    if actions.dtype.kind in "biu":
        if actions.dtype.kind == "b" or actions.reshape(len(actions), -1).shape[1] != 1:
            raise TypeError(f"the actions are {actions.dtype} arrays of shape "
                            f"{actions.shape[1:]} per step: {UNSUPPORTED_ACTIONS}; give one "
                            "integer per step for a Discrete space")
        low, high = int(actions.min()), int(actions.max())
        start = min(low, 0)
        return spaces.Discrete(high - start + 1, start=start)
    actions = actions.astype(np.float32).reshape(len(actions), -1)
    if np.all(np.abs(actions) <= 1 + ACTION_TOLERANCE):
        return spaces.Box(-1.0, 1.0, actions.shape[1:], np.float32)
    return spaces.Box(actions.min(axis=0), actions.max(axis=0), dtype=np.float32)


def actions_within(space: ActionSpace, actions: np.ndarray) -> np.ndarray:
    """Per row of ``actions`` ``(n, action_width)``, as the data holds them, whether it lies in
    ``space``: in a Box's bounds up to :data:`ACTION_TOLERANCE`, or one-hot for a Discrete."""
    if isinstance(space, spaces.Discrete):
        return (actions.shape[1] == space.n) & np.all((actions == 0) | (actions == 1), axis=1) & (
            actions.sum(axis=1) == 1)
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
    """A JSON-ready description of a Box, Discrete or (nested) Dict space."""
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
    if isinstance(space, spaces.Discrete):
        return {"type": "Discrete", "n": int(space.n), "start": int(space.start)}
    raise TypeError(f"cannot describe space {space} as JSON: only Box, Discrete and Dict are "
                    "supported")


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
        if kind == "Discrete":
            n, start = data["n"], data["start"]
            if not all(isinstance(v, int) and not isinstance(v, bool) for v in (n, start)) or (
                    n < 1):
                raise ValueError(f"n must be an integer >= 1 and start an integer, got n={n!r}, "
                                 f"start={start!r}")
            return spaces.Discrete(n, start=start)
    except (KeyError, TypeError, ValueError) as error:
        raise ValueError(f"malformed space description {data!r:.200}: {error}") from None
    raise ValueError(f"unsupported space type {kind!r} (expected 'Box', 'Discrete' or 'Dict')")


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


def action_bounds(space: ActionSpace) -> dict[str, torch.Tensor | None]:
    """``out_low`` / ``out_high`` for a policy network: the flat bounds of the action ``space``
    as float32 tensors, or ``None`` for both when any is infinite or the space is Discrete
    (nothing to squash into: logits; see :func:`hdt_agent.models.register_bounds`).

    :param space: the agent's action space.
    """
    if isinstance(space, spaces.Discrete):
        return {"out_low": None, "out_high": None}
    low, high = space.low.reshape(-1), space.high.reshape(-1)
    if not (np.all(np.isfinite(low)) and np.all(np.isfinite(high))):
        return {"out_low": None, "out_high": None}
    return {"out_low": torch.as_tensor(low, dtype=torch.float32),
            "out_high": torch.as_tensor(high, dtype=torch.float32)}
