"""Behaviour policies stored as small weight files that load without pickle.

A stored policy is two files side by side: ``<name>.safetensors`` holds only the actor's
tensors, ``<name>.json`` its architecture, the observation normalisation statistics (SB3
``VecNormalize`` mean / var) if any, the action bounds, how it was trained and the returns it
achieved. :class:`StoredPolicy` rebuilds the actor as a numpy MLP (no torch at acting time:
one small batched matrix product per layer, which is what makes roll-outs fast) and acts as the
SB3 policy did (``predict(..., deterministic=True)``, equal to float32 rounding), or samples
from the policy's own Gaussian when asked to be stochastic. Nothing is unpickled.

Supported: SB3 ``PPO`` / ``A2C`` (``ActorCriticPolicy``: on a Box, a Gaussian with a
state-independent log-std, actions clipped to the bounds; on a Discrete space, a categorical
over the head's logits) and ``SAC`` (state-dependent log-std, tanh squashing, rescaled to the
bounds).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
from gymnasium import spaces
from safetensors.numpy import load_file
from safetensors.torch import save_file
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.policies import ActorCriticPolicy
from stable_baselines3.common.vec_env import VecNormalize
from stable_baselines3.sac.policies import SACPolicy
from torch import nn

__all__ = ["POLICY_DIR", "StoredPolicy", "export_policy", "load_policy", "policy_stem",
           "short_env_name"]

POLICY_DIR = Path(__file__).parent
FORMAT = "hdt-zoo-policy/1"
ACTIVATIONS: dict[str, type[nn.Module]] = {"tanh": nn.Tanh, "relu": nn.ReLU, "elu": nn.ELU,
                                           "leaky_relu": nn.LeakyReLU}
# The same functions in numpy (torch's defaults: ELU alpha 1, LeakyReLU slope 0.01).
NUMPY_ACTIVATIONS = {
    "tanh": np.tanh,
    "relu": lambda x: np.maximum(x, 0),
    "elu": lambda x: np.where(x > 0, x, np.expm1(np.minimum(x, 0))),
    "leaky_relu": lambda x: np.where(x > 0, x, 0.01 * x),
}
# SB3's SAC clips its log-std head to this range before use.
SAC_LOG_STD_RANGE = (-20.0, 2.0)


def short_env_name(env_id: str) -> str:
    """``"Walker2d-v5"`` -> ``"walker2d"``, the name used in file names and dataset ids."""
    return env_id.split("-v")[0].lower()


def policy_stem(env_id: str, level: str, directory: Path | str = POLICY_DIR) -> Path:
    """Path (without suffix) of the stored policy for ``env_id`` at ``level``."""
    return Path(directory) / f"{short_env_name(env_id)}-{level}"


def _describe_body(body: nn.Sequential) -> tuple[list[int], str]:
    linears = [m for m in body if isinstance(m, nn.Linear)]
    activations = {type(m) for m in body if not isinstance(m, nn.Linear)}
    names = [name for name, cls in ACTIVATIONS.items() if activations == {cls}]
    if not names:
        raise ValueError(f"unsupported activation(s) {activations}; known: {sorted(ACTIVATIONS)}")
    return [m.out_features for m in linears], names[0]


def export_policy(model: BaseAlgorithm, stem: Path | str, env_id: str,
                  vec_normalize: VecNormalize | None = None,
                  info: dict[str, Any] | None = None) -> Path:
    """Write ``model``'s actor as ``<stem>.safetensors`` + ``<stem>.json``; return the JSON path.

    :param model: a trained SB3 PPO, A2C or SAC model with an MLP policy on a flat Box
        observation space (PPO and A2C: a Box or Discrete action space).
    :param stem: output path without suffix (e.g. :func:`policy_stem`'s).
    :param env_id: the Gymnasium id the policy acts in.
    :param vec_normalize: the ``VecNormalize`` wrapper it trained under, if any (its
        observation statistics are stored; reward normalisation does not affect acting).
    :param info: extra JSON-serialisable fields (training steps, seed, returns, ...).
    """
    policy = model.policy
    space = model.action_space
    if isinstance(policy, ActorCriticPolicy):
        if policy.use_sde:
            raise ValueError("gSDE policies are not supported by the stored-policy format")
        body = policy.mlp_extractor.policy_net
        # The head's tensors keep the name "mean" for either kind (the format's first files).
        tensors = {"mean." + k: v for k, v in policy.action_net.state_dict().items()}
        if isinstance(space, spaces.Discrete):
            kind = "categorical"
        else:
            kind = "gaussian"
            tensors["log_std"] = policy.log_std.detach()
    elif isinstance(policy, SACPolicy):
        if policy.actor.use_sde:
            raise ValueError("gSDE policies are not supported by the stored-policy format")
        kind, body = "squashed_gaussian", policy.actor.latent_pi
        tensors = {"mean." + k: v for k, v in policy.actor.mu.state_dict().items()}
        tensors.update({"log_std_head." + k: v
                        for k, v in policy.actor.log_std.state_dict().items()})
    else:
        raise TypeError(f"cannot export a {type(policy).__name__}; use PPO, A2C or SAC")
    tensors.update({"body." + k: v for k, v in body.state_dict().items()})
    hidden, activation = _describe_body(body)

    obs_norm = None
    if vec_normalize is not None and vec_normalize.norm_obs:
        obs_norm = {"mean": vec_normalize.obs_rms.mean.tolist(),
                    "var": vec_normalize.obs_rms.var.tolist(),
                    "epsilon": float(vec_normalize.epsilon),
                    "clip": float(vec_normalize.clip_obs)}
    discrete = isinstance(space, spaces.Discrete)
    spec = {
        "format": FORMAT,
        "env_id": env_id,
        "algorithm": type(model).__name__,
        "architecture": {"kind": kind, "obs_dim": int(np.prod(model.observation_space.shape)),
                         "act_dim": int(space.n) if discrete else int(np.prod(space.shape)),
                         "hidden": hidden, "activation": activation},
        # A Discrete space's first and last actions.
        "action_low": int(space.start) if discrete else space.low.tolist(),
        "action_high": int(space.start + space.n - 1) if discrete else space.high.tolist(),
        "obs_normalization": obs_norm,
        **(info or {}),
    }
    stem = Path(stem)
    stem.parent.mkdir(parents=True, exist_ok=True)
    save_file({k: v.detach().cpu().float().contiguous() for k, v in tensors.items()},
              str(stem.with_suffix(".safetensors")))
    path = stem.with_suffix(".json")
    path.write_text(json.dumps(spec, indent=1) + "\n")
    return path


class StoredPolicy:
    """A policy rebuilt from :func:`export_policy`'s files; call it on raw env observations.

    :param spec: the JSON document.
    :param tensors: the safetensors content.
    :param seed: seed of the generator that samples stochastic actions.
    """

    def __init__(self, spec: dict[str, Any], tensors: dict[str, np.ndarray],
                 seed: int | None = None) -> None:
        if spec.get("format") != FORMAT:
            raise ValueError(f"not a {FORMAT} policy: format {spec.get('format')!r}")
        self.spec = spec
        arch = spec["architecture"]
        self.kind = arch["kind"]
        self.activation = NUMPY_ACTIVATIONS[arch["activation"]]
        # SB3's ``create_mlp`` layout: Linear layers at even indices of the latent Sequential.
        self.layers = [(tensors[f"body.{2 * i}.weight"].T, tensors[f"body.{2 * i}.bias"])
                       for i in range(len(arch["hidden"]))]
        self.mean_layer = (tensors["mean.weight"].T, tensors["mean.bias"])
        if self.kind == "gaussian":
            self.log_std = tensors["log_std"].astype(np.float64)
        elif self.kind == "squashed_gaussian":
            self.log_std_layer = (tensors["log_std_head.weight"].T, tensors["log_std_head.bias"])
        self.low = np.asarray(spec["action_low"], dtype=np.float32)
        self.high = np.asarray(spec["action_high"], dtype=np.float32)
        self.obs_norm = spec.get("obs_normalization")
        self.rng = np.random.default_rng(seed)

    @classmethod
    def load(cls, stem: Path | str, seed: int | None = None) -> StoredPolicy:
        """Load ``<stem>.json`` and ``<stem>.safetensors``.

        :param stem: path without suffix.
        :param seed: seed of the stochastic-action generator.
        """
        stem = Path(stem)
        spec = json.loads(stem.with_suffix(".json").read_text())
        return cls(spec, load_file(str(stem.with_suffix(".safetensors"))), seed=seed)

    @property
    def env_id(self) -> str:
        """The Gymnasium id the policy was trained in."""
        return self.spec["env_id"]

    def seed(self, seed: int | None) -> None:
        """Reseed the generator of stochastic actions."""
        self.rng = np.random.default_rng(seed)

    def normalize(self, obs: np.ndarray) -> np.ndarray:
        """Apply the stored ``VecNormalize`` observation statistics (identity if none)."""
        if self.obs_norm is None:
            return obs
        norm = self.obs_norm
        scaled = (obs - np.asarray(norm["mean"])) / np.sqrt(np.asarray(norm["var"])
                                                             + norm["epsilon"])
        return np.clip(scaled, -norm["clip"], norm["clip"])

    def __call__(self, obs: np.ndarray, deterministic: bool = True) -> np.ndarray:
        """Actions for one observation or a batch (same batching out as in).

        :param obs: raw env observation(s), shape ``(obs_dim,)`` or ``(n, obs_dim)``.
        :param deterministic: the Gaussian's mean or the most likely of a categorical's
            actions (as SB3's ``predict(deterministic=True)``); otherwise a sample from the
            policy's distribution drawn with this policy's generator.
        """
        obs = np.asarray(obs)
        single = obs.ndim == 1
        batch = obs[None] if single else obs
        # SB3 normalises in float64 and the policy computes in float32: do the same.
        latent = self.normalize(batch).astype(np.float32)
        for weight, bias in self.layers:
            latent = self.activation(latent @ weight + bias)
        mean = (latent @ self.mean_layer[0] + self.mean_layer[1]).astype(np.float64)
        if self.kind == "categorical":  # ``mean`` holds the logits
            if deterministic:
                choice = mean.argmax(axis=1)
            else:
                probabilities = np.exp(mean - mean.max(axis=1, keepdims=True))
                cumulative = np.cumsum(probabilities, axis=1)
                draws = self.rng.random((len(mean), 1)) * cumulative[:, -1:]
                choice = (cumulative <= draws).sum(axis=1)
            action = (choice + int(self.low)).astype(np.int64)
        elif self.kind == "gaussian":
            action = mean if deterministic else (
                mean + np.exp(self.log_std) * self.rng.standard_normal(mean.shape))
            action = np.clip(action.astype(np.float32), self.low, self.high)
        else:
            if not deterministic:
                log_std = latent @ self.log_std_layer[0] + self.log_std_layer[1]
                std = np.exp(np.clip(log_std.astype(np.float64), *SAC_LOG_STD_RANGE))
                mean = mean + std * self.rng.standard_normal(mean.shape)
            squashed = np.tanh(mean.astype(np.float32))
            action = self.low + 0.5 * (squashed + 1.0) * (self.high - self.low)
        return action[0] if single else action


def load_policy(env_id: str, level: str, seed: int | None = None,
                directory: Path | str = POLICY_DIR) -> StoredPolicy:
    """The committed behaviour policy for ``env_id`` (e.g. ``"Hopper-v5"``) at ``level``.

    :param env_id: Gymnasium id.
    :param level: ``"medium"`` or ``"expert"``.
    :param seed: seed of the stochastic-action generator.
    :param directory: where the policy files are (default: this package).
    :raises FileNotFoundError: if that policy has not been trained and committed.
    """
    stem = policy_stem(env_id, level, directory)
    if not stem.with_suffix(".json").exists():
        raise FileNotFoundError(
            f"no stored {level} policy for {env_id} at {stem}.json; train one with "
            f"`python -m hdt_agent.zoo.behaviour train {env_id} --level {level}`")
    return StoredPolicy.load(stem, seed=seed)
