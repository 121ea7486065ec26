"""The agent file: a zip of JSON and safetensors, with no pickle anywhere.

``metadata.json``        what the agent is: class, hyper-parameters, spaces, normalisation,
                         versions, ``num_timesteps`` (plain JSON, read with ``json.loads``)
``model.safetensors``    every network's weights, keyed ``"<network>.<parameter>"``
``optimizer.safetensors`` optimizer tensors, keyed ``"<optimizer>.<param index>.<name>"``
``optimizer.json``       optimizer hyper-parameters (``param_groups``)

Reading a file never executes code from it: safetensors holds raw tensors only and JSON holds
data only, so a file from a stranger can at worst fail to load.
"""

from __future__ import annotations

import json
import zipfile
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import torch
from safetensors import SafetensorError
from safetensors.torch import load as load_tensors
from safetensors.torch import save as save_tensors

__all__ = ["FORMAT_NAME", "FORMAT_VERSION", "AgentFileError", "write_agent_file", "optimizer_state",
           "read_agent_file", "zip_path"]

FORMAT_NAME = "hdt-agent"
FORMAT_VERSION = 1
_MEMBERS = ("metadata.json", "model.safetensors", "optimizer.safetensors", "optimizer.json")


class AgentFileError(ValueError):
    """The file is not a readable hdt-agent file; the message says why."""


def zip_path(path: str | Path) -> Path:
    """``path`` with a ``.zip`` suffix added when it has none (as SB3 does)."""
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
    """Write an agent zip; returns the path written (``.zip`` added when missing)."""
    path = zip_path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    weights = {f"{name}.{key}": value.detach().cpu().contiguous()
               for name, net in networks.items() for key, value in net.state_dict().items()}
    optim_tensors, optim_groups = _optimizer_to_files(optimizers)
    meta = {"format": FORMAT_NAME, "format_version": FORMAT_VERSION, **metadata}
    # Write beside the target and rename, so an interrupted save never leaves half a file.
    partial = path.with_name(path.name + ".partial")
    with zipfile.ZipFile(partial, "w", compression=zipfile.ZIP_DEFLATED) as archive:
        archive.writestr("metadata.json", json.dumps(meta, indent=2))
        archive.writestr("model.safetensors", save_tensors(weights))
        archive.writestr("optimizer.safetensors", save_tensors(optim_tensors))
        archive.writestr("optimizer.json", json.dumps(optim_groups))
    partial.replace(path)
    return path


def read_agent_file(path: str | Path):
    """Read an agent zip without executing anything from it.

    :return: ``(metadata, weights, optimizer_tensors, optimizer_groups)``: the metadata dict,
        ``{network: {parameter: tensor}}``, ``{optimizer: {key: tensor}}`` and
        ``{optimizer: param_groups}``.
    :raises FileNotFoundError: if there is no such file.
    :raises AgentFileError: if it is not a complete hdt-agent file of a version this library
        reads.
    """
    path = zip_path(path)
    if not path.exists():
        raise FileNotFoundError(f"no agent file at {path}")
    try:
        with zipfile.ZipFile(path) as archive:
            names = set(archive.namelist())
            missing = [m for m in _MEMBERS if m not in names]
            if missing:
                hint = " (this looks like a Stable-Baselines3 file)" if "data" in names else ""
                raise AgentFileError(f"{path} is not an hdt-agent file{hint}: missing {missing}")
            raw = {m: archive.read(m) for m in _MEMBERS}
    except zipfile.BadZipFile as error:
        raise AgentFileError(f"{path} is not an hdt-agent file: not a zip archive "
                             f"({error})") from None
    try:
        metadata = json.loads(raw["metadata.json"])
        groups = json.loads(raw["optimizer.json"])
    except (json.JSONDecodeError, UnicodeDecodeError) as error:
        raise AgentFileError(f"{path}: metadata is not valid JSON ({error})") from None
    if not isinstance(metadata, dict) or metadata.get("format") != FORMAT_NAME:
        raise AgentFileError(f"{path} is not an hdt-agent file: metadata has no "
                             f"'format': '{FORMAT_NAME}'")
    version = metadata.get("format_version")
    if not isinstance(version, int) or version > FORMAT_VERSION:
        raise AgentFileError(
            f"{path} has format version {version!r}; this hdt-agent reads versions up to "
            f"{FORMAT_VERSION}. Upgrade hdt-agent to load it."
        )
    try:
        flat_weights = load_tensors(raw["model.safetensors"])
        optim_tensors = load_tensors(raw["optimizer.safetensors"])
    except (SafetensorError, ValueError, RuntimeError) as error:
        raise AgentFileError(f"{path}: weights are corrupted ({error})") from None
    weights: dict[str, dict[str, torch.Tensor]] = {}
    for key, value in flat_weights.items():
        network, _, parameter = key.partition(".")
        weights.setdefault(network, {})[parameter] = value
    return metadata, weights, optim_tensors, groups


def optimizer_state(
    name: str, tensors: Mapping[str, torch.Tensor], param_groups: list[dict[str, Any]]
) -> dict[str, Any]:
    """Rebuild one optimizer's ``state_dict`` from the file's pieces."""
    state: dict[int, dict[str, torch.Tensor]] = {}
    prefix = f"{name}."
    for key, value in tensors.items():
        if key.startswith(prefix):
            index, _, field = key[len(prefix):].partition(".")
            state.setdefault(int(index), {})[field] = value
    groups = [{k: tuple(v) if k == "betas" else v for k, v in group.items()}
              for group in param_groups]
    return {"state": state, "param_groups": groups}
