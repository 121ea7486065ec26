"""The agent file: a zip of JSON and safetensors, with no pickle anywhere.

``metadata.json``        what the agent is: class, hyper-parameters, spaces, normalisation,
                         versions, ``num_timesteps`` and the training RNG states (plain JSON,
                         read with ``json.loads``)
``model.safetensors``    every network's weights, keyed ``"<network>.<parameter>"``
``optimizer.safetensors`` optimizer tensors, keyed ``"<optimizer>.<param index>.<name>"``
``optimizer.json``       optimizer hyper-parameters (``param_groups``)

Reading a file never executes code from it: safetensors holds raw tensors only and JSON holds
data only, and a zip with any other member is refused, so a file from a stranger can at worst
fail to load, with one :class:`AgentFileError` that says why. Every tensor is checked against
the model the metadata describes (names, shapes, dtypes, finite values) before anything is
copied into a network or an optimizer.

Writing is atomic: the zip is written to a temporary file beside the target, flushed to disk,
and renamed over the target, so a crash or a kill mid-save leaves the previous file intact.
"""

from __future__ import annotations

import json
import os
import secrets
import zipfile
import zlib
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import torch
from safetensors import SafetensorError
from safetensors.torch import load as load_tensors
from safetensors.torch import save as save_tensors

from hdt_agent.averaging import AVERAGE_PREFIX

__all__ = ["FORMAT_NAME", "FORMAT_VERSION", "AgentFileError", "write_agent_file", "optimizer_state",
           "read_agent_file", "zip_path", "network_layout", "check_weights", "check_optimizer",
           "load_states"]

FORMAT_NAME = "hdt-agent"
FORMAT_VERSION = 1
_MEMBERS = ("metadata.json", "model.safetensors", "optimizer.safetensors", "optimizer.json")
# JSON members are small; a bigger one is a zip bomb or not ours, and is refused unread.
_MAX_JSON_BYTES = 64 * 2**20
_SHOWN = 5  # problems listed per kind in one error message


class AgentFileError(ValueError):
    """The file is not a readable hdt-agent file; the message says why."""


def zip_path(path: str | Path) -> Path:
    """``path`` with a ``.zip`` suffix added when it has none (as SB3 does).

    :param path: the agent file's path, with or without ``.zip``.
    """
    path = Path(path)
    return path if path.suffix else path.with_suffix(".zip")


def _optimizer_to_files(optimizers: Mapping[str, torch.optim.Optimizer]):
    tensors, groups = {}, {}
    for name, optimizer in optimizers.items():
        state = optimizer.state_dict()
        for index, values in state["state"].items():
            for key, value in values.items():
                tensors[f"{name}.{index}.{key}"] = torch.as_tensor(value).detach().cpu()
        groups[name] = state["param_groups"]
    return tensors, groups


def write_agent_file(
    path: str | Path,
    metadata: Mapping[str, Any],
    networks: Mapping[str, torch.nn.Module],
    optimizers: Mapping[str, torch.optim.Optimizer],
) -> Path:
    """Write an agent zip atomically; returns the path written (``.zip`` added when missing).

    Everything is serialised in memory first, so an unserialisable value fails before any file
    is touched; the bytes then go to a temporary file in the target's folder, which is synced
    and renamed over the target. An interrupted save leaves the previous file as it was (and at
    worst a stray ``.<name>.*.partial`` file, never a half-written target).

    :param path: where to write.
    :param metadata: JSON-ready description of the agent (``format`` keys are added).
    :param networks: the modules whose ``state_dict`` is saved.
    :param optimizers: the optimizers whose state is saved.
    """
    path = zip_path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    weights = {f"{name}.{key}": value.detach().cpu().contiguous()
               for name, net in networks.items() for key, value in net.state_dict().items()}
    optim_tensors, optim_groups = _optimizer_to_files(optimizers)
    meta = {"format": FORMAT_NAME, "format_version": FORMAT_VERSION, **metadata}
    members = {
        "metadata.json": json.dumps(meta, indent=2).encode(),
        "model.safetensors": save_tensors(weights),
        "optimizer.safetensors": save_tensors(optim_tensors),
        "optimizer.json": json.dumps(optim_groups).encode(),
    }
    partial = path.with_name(f".{path.name}.{secrets.token_hex(8)}.partial")
    # os.open with mode 0o666 lets the umask decide the permissions, as for any new file
    # (mkstemp would make it private).
    descriptor = os.open(partial, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
    try:
        with os.fdopen(descriptor, "wb") as file:
            with zipfile.ZipFile(file, "w", compression=zipfile.ZIP_DEFLATED) as archive:
                for name, data in members.items():
                    archive.writestr(name, data)
            file.flush()
            os.fsync(file.fileno())
        os.replace(partial, path)
    except BaseException:
        partial.unlink(missing_ok=True)
        raise
    _sync_folder(path.parent)
    return path


def _sync_folder(folder: Path) -> None:
    """Make a rename in ``folder`` durable (POSIX); a no-op where folders cannot be opened."""
    try:
        descriptor = os.open(folder, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(descriptor)
    except OSError:
        pass  # some filesystems refuse fsync on folders; the rename itself has happened
    finally:
        os.close(descriptor)


def _read_members(path: Path) -> dict[str, bytes]:
    try:
        with zipfile.ZipFile(path) as archive:
            infos = archive.infolist()
            names = [info.filename for info in infos]
            missing = [m for m in _MEMBERS if m not in names]
            if missing:
                hint = " (this looks like a Stable-Baselines3 file)" if "data" in names else ""
                raise AgentFileError(f"{path} is not an hdt-agent file{hint}: missing {missing}")
            extra = sorted(set(names) - set(_MEMBERS))
            if extra:
                raise AgentFileError(
                    f"{path} holds members {extra} that no hdt-agent file has (only "
                    f"{list(_MEMBERS)}); refusing to load it")
            if len(names) != len(set(names)):
                raise AgentFileError(f"{path} holds some members twice; refusing to load it")
            for info in infos:
                if info.filename.endswith(".json") and info.file_size > _MAX_JSON_BYTES:
                    raise AgentFileError(f"{path}: {info.filename} is {info.file_size} bytes, "
                                         f"far more than any agent's metadata")
            return {m: archive.read(m) for m in _MEMBERS}
    except (zipfile.BadZipFile, zlib.error, EOFError, NotImplementedError) as error:
        raise AgentFileError(f"{path} is not an hdt-agent file: not a zip archive, or a "
                             f"truncated or corrupted one ({error})") from None
    except RuntimeError as error:  # zipfile's "File is encrypted, password required"
        raise AgentFileError(f"{path} cannot be read: {error}") from None


def read_agent_file(path: str | Path):
    """Read an agent zip without executing anything from it.

    Checks that the file is an hdt-agent zip of a readable version whose members parse; what
    the tensors must look like depends on the agent, see :func:`check_weights` and
    :func:`check_optimizer`.

    :param path: the agent file (``.zip`` added when missing).
    :return: ``(metadata, weights, optimizer_tensors, optimizer_groups)``: the metadata dict,
        ``{network: {parameter: tensor}}``, ``{optimizer: {key: tensor}}`` and
        ``{optimizer: param_groups}``.
    :raises FileNotFoundError: if there is no such file.
    :raises AgentFileError: if it is not a complete hdt-agent file of a version this library
        reads.
    """
    path = zip_path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no agent file at {path}")
    raw = _read_members(path)
    try:
        metadata = json.loads(raw["metadata.json"])
        groups = json.loads(raw["optimizer.json"])
    except (json.JSONDecodeError, UnicodeDecodeError, RecursionError) as error:
        raise AgentFileError(f"{path}: metadata is not valid JSON ({error})") from None
    if not isinstance(metadata, dict) or metadata.get("format") != FORMAT_NAME:
        raise AgentFileError(f"{path} is not an hdt-agent file: metadata has no "
                             f"'format': '{FORMAT_NAME}'")
    version = metadata.get("format_version")
    if not isinstance(version, int) or isinstance(version, bool) or version < 1:
        raise AgentFileError(f"{path}: metadata 'format_version' must be a positive integer, "
                             f"got {version!r}")
    if version > FORMAT_VERSION:
        raise AgentFileError(
            f"{path} has format version {version}; this hdt-agent reads versions up to "
            f"{FORMAT_VERSION}. Upgrade hdt-agent to load it."
        )
    if not isinstance(groups, dict) or not all(isinstance(g, list) for g in groups.values()):
        raise AgentFileError(f"{path}: optimizer.json must map each optimizer to its list of "
                             f"parameter groups")
    try:
        flat_weights = load_tensors(raw["model.safetensors"])
        optim_tensors = load_tensors(raw["optimizer.safetensors"])
    except (SafetensorError, ValueError, RuntimeError, TypeError) as error:
        raise AgentFileError(f"{path}: weights are corrupted ({error})") from None
    weights: dict[str, dict[str, torch.Tensor]] = {}
    for key, value in flat_weights.items():
        network, _, parameter = key.partition(".")
        weights.setdefault(network, {})[parameter] = value
    return metadata, weights, optim_tensors, groups


def _listed(items: Sequence[str], separator: str = ", ") -> str:
    shown = separator.join(items[:_SHOWN])
    return shown + (f" and {len(items) - _SHOWN} more" if len(items) > _SHOWN else "")


def _tensor_problem(key: str, value: torch.Tensor, shape: Sequence[int] | None,
                    dtype: torch.dtype | None) -> str | None:
    if shape is not None and tuple(value.shape) != tuple(shape):
        return f"{key} has shape {tuple(value.shape)}, the model needs {tuple(shape)}"
    if dtype is not None and value.dtype != dtype:
        return f"{key} has dtype {value.dtype}, the model needs {dtype}"
    if value.is_floating_point() and not bool(torch.isfinite(value).all()):
        return f"{key} contains NaN or inf"
    return None


def network_layout(
    path: str | Path,
    build_networks: Callable[[], Mapping[str, torch.nn.Module]],
    averaged: bool,
) -> dict[str, dict[str, tuple[tuple[int, ...], torch.dtype]]]:
    """Per network, per tensor, the ``(shape, dtype)`` of the model a file's metadata describes,
    for :func:`check_weights`. The networks are built on the meta device: no memory is
    allocated, whatever sizes the metadata asks for.

    :param path: the file (for the message).
    :param build_networks: makes the networks by name, as the agent does.
    :param averaged: the file holds each network's weight average too
        (:mod:`hdt_agent.averaging`).
    :raises AgentFileError: if the networks cannot be built.
    """
    try:
        with torch.device("meta"):
            networks = build_networks()
    except (ValueError, TypeError, RuntimeError, IndexError, KeyError) as error:
        raise AgentFileError(f"{path}: the metadata describes a model that cannot be built "
                             f"({type(error).__name__}: {error})") from None
    layout = {name: {key: (tuple(value.shape), value.dtype)
                     for key, value in net.state_dict().items()}
              for name, net in networks.items()}
    if averaged:
        layout.update({AVERAGE_PREFIX + name: tensors for name, tensors in layout.items()})
    return layout


def check_weights(
    path: str | Path,
    expected: Mapping[str, Mapping[str, tuple[tuple[int, ...], torch.dtype]]],
    weights: Mapping[str, Mapping[str, torch.Tensor]],
) -> None:
    """Check a file's weights against the model its metadata describes, before loading them.

    :param path: the file (for the message).
    :param expected: per network, per tensor name, the ``(shape, dtype)`` the model has.
    :param weights: the file's tensors, as :func:`read_agent_file` returns them.
    :raises AgentFileError: listing missing, unexpected, misshapen, mistyped and non-finite
        tensors.
    """
    missing, unexpected, wrong = [], [], []
    for network in sorted(set(expected) | set(weights)):
        want, have = expected.get(network, {}), weights.get(network, {})
        missing += [f"{network}.{k}" for k in want if k not in have]
        unexpected += [f"{network}.{k}" for k in have if k not in want]
        for key in want.keys() & have.keys():
            problem = _tensor_problem(f"{network}.{key}", have[key], *want[key])
            if problem:
                wrong.append(problem)
    problems = []
    if missing:
        problems.append(f"missing tensors {_listed(missing)}")
    if unexpected:
        problems.append(f"unexpected tensors {_listed(unexpected)}")
    if wrong:
        problems.append(_listed(sorted(wrong), "; "))
    if problems:
        raise AgentFileError(f"{path}: the weights in model.safetensors do not fit the model "
                             f"its metadata describes: " + "; ".join(problems))


def _same_kind(saved: Any, fresh: Any) -> bool:
    """Whether a JSON value can stand where the fresh optimizer has ``fresh``."""
    if fresh is None or isinstance(fresh, bool):
        return saved is None or isinstance(saved, bool)
    if isinstance(fresh, (int, float)):
        return isinstance(saved, (int, float)) and not isinstance(saved, bool)
    if isinstance(fresh, (list, tuple)):
        return (isinstance(saved, list) and len(saved) == len(fresh)
                and all(_same_kind(s, f) for s, f in zip(saved, fresh, strict=True)))
    return isinstance(saved, type(fresh))


def check_optimizer(
    path: str | Path,
    name: str,
    optimizer: torch.optim.Optimizer,
    tensors: Mapping[str, torch.Tensor],
    param_groups: Any,
) -> None:
    """Check one optimizer's saved state against the optimizer it will be loaded into.

    :param path: the file (for the message).
    :param name: the optimizer's name in the file.
    :param optimizer: the freshly built optimizer.
    :param tensors: all optimizer tensors of the file (other optimizers' are ignored).
    :param param_groups: the saved ``param_groups`` of this optimizer.
    :raises AgentFileError: naming the first problem found.
    """
    fresh = optimizer.state_dict()["param_groups"]

    def fail(problem: str) -> AgentFileError:
        return AgentFileError(f"{path}: the state of optimizer {name!r} is malformed: {problem}")

    if not isinstance(param_groups, list) or len(param_groups) != len(fresh):
        raise fail(f"want {len(fresh)} parameter groups, the file has "
                   f"{len(param_groups) if isinstance(param_groups, list) else param_groups!r}")
    for index, (saved, group) in enumerate(zip(param_groups, fresh, strict=True)):
        if not isinstance(saved, dict) or saved.get("params") != group["params"]:
            raise fail(f"parameter group {index} does not list the model's parameters")
        for key in saved.keys() & group.keys():
            if key != "params" and not _same_kind(saved[key], group[key]):
                raise fail(f"parameter group {index}: {key}={saved[key]!r} is not a valid value")
    shapes = [tuple(p.shape) for group in optimizer.param_groups for p in group["params"]]
    prefix = f"{name}."
    for key, value in tensors.items():
        if not key.startswith(prefix):
            continue
        param, _, field = key[len(prefix):].partition(".")
        if not param.isdigit() or int(param) >= len(shapes) or not field:
            raise fail(f"tensor {key!r} names no parameter of the model")
        # Per-parameter state is either a scalar (Adam's step) or shaped like the parameter.
        shape = () if value.dim() == 0 else shapes[int(param)]
        problem = _tensor_problem(key, value, shape, None)
        if problem is None and not value.is_floating_point():
            problem = f"{key} has dtype {value.dtype}, not a floating-point type"
        if problem:
            raise fail(problem)


def optimizer_state(
    name: str, tensors: Mapping[str, torch.Tensor], param_groups: list[dict[str, Any]]
) -> dict[str, Any]:
    """Rebuild one optimizer's ``state_dict`` from the file's pieces.

    :param name: the optimizer's name in the file.
    :param tensors: all optimizer tensors of the file.
    :param param_groups: this optimizer's saved ``param_groups``.
    """
    state: dict[int, dict[str, torch.Tensor]] = {}
    prefix = f"{name}."
    for key, value in tensors.items():
        if key.startswith(prefix):
            index, _, field = key[len(prefix):].partition(".")
            state.setdefault(int(index), {})[field] = value
    groups = [{k: tuple(v) if k == "betas" else v for k, v in group.items()}
              for group in param_groups]
    return {"state": state, "param_groups": groups}


def load_states(path: str | Path, networks: Mapping[str, torch.nn.Module],
                optimizers: Mapping[str, torch.optim.Optimizer],
                weights: Mapping[str, Mapping[str, torch.Tensor]],
                optim_tensors: Mapping[str, torch.Tensor],
                optim_groups: Mapping[str, list[dict[str, Any]]]) -> None:
    """Load a file's weights (checked by :func:`check_weights` first) into ``networks`` and
    its optimizer state, checked here, into ``optimizers``.

    :raises AgentFileError: naming an optimizer with no state, an unknown one, or a bad tensor.
    """
    for name, net in networks.items():
        net.load_state_dict(weights[name], strict=True)
    missing = sorted(set(optimizers) - set(optim_groups))
    if missing:
        raise AgentFileError(f"{path}: optimizer.json has no state for {missing}")
    unexpected = sorted(({key.partition(".")[0] for key in optim_tensors}
                         | set(optim_groups)) - set(optimizers))
    if unexpected:
        raise AgentFileError(f"{path}: optimizer state for unknown optimizers {unexpected}")
    for name, optimizer in optimizers.items():
        check_optimizer(path, name, optimizer, optim_tensors, optim_groups[name])
        optimizer.load_state_dict(optimizer_state(name, optim_tensors, optim_groups[name]))
