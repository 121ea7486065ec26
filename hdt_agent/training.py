"""The pieces of :meth:`OfflineAgent.learn <hdt_agent.base.OfflineAgent.learn>`'s loop: its
step count checked, the callbacks SB3 accepts made one (with a progress bar counted in gradient
steps), the optimizers and one clipped step of one, the logger it writes to when none is set,
and the losses it logs kept on the device between dumps."""

from __future__ import annotations

import math
import numbers
import sys
from collections.abc import Iterable, Mapping
from typing import Any

import torch
from stable_baselines3.common.callbacks import (
    BaseCallback,
    CallbackList,
    ConvertCallback,
    ProgressBarCallback,
)
from stable_baselines3.common.logger import HumanOutputFormat, Logger
from stable_baselines3.common.type_aliases import MaybeCallback
from stable_baselines3.common.utils import configure_logger

__all__ = ["GradientStepProgressBar", "LogSums", "check_gradient_steps", "clipped_step",
           "default_logger", "fused_adamw", "init_callback", "make_optimizers"]


def check_gradient_steps(total_timesteps: Any) -> int:
    """``learn``'s ``total_timesteps`` as an int; whole floats pass, as in SB3, where
    ``learn(1e5)`` is common.

    :param total_timesteps: the gradient steps asked for.
    :raises ValueError: if it is not a whole number >= 0.
    """
    if (not isinstance(total_timesteps, numbers.Real) or isinstance(total_timesteps, bool)
            or not float(total_timesteps).is_integer() or total_timesteps < 0):
        raise ValueError(f"total_timesteps (gradient steps) must be an integer >= 0, got "
                         f"{total_timesteps!r}")
    if isinstance(total_timesteps, numbers.Integral):
        return int(total_timesteps)
    return int(float(total_timesteps))  # a whole float, e.g. 1e5


class GradientStepProgressBar(ProgressBarCallback):
    """SB3's progress bar, advancing by one gradient step (not by the number of envs)."""

    def _on_step(self) -> bool:
        self.pbar.update(1)
        return True


def init_callback(callback: MaybeCallback, progress_bar: bool, agent: Any) -> BaseCallback:
    """``callback`` as one SB3 callback, initialised for ``agent``.

    :param callback: a ``BaseCallback``, a list of them, a callable ``(locals, globals) ->
        bool``, or ``None``.
    :param progress_bar: add a :class:`GradientStepProgressBar` after ``callback``.
    :param agent: the agent that trains (SB3 calls it the model and types it
        ``BaseAlgorithm``, which an offline agent is not, hence ``Any``).
    :return: the callback to call ``on_step`` on.
    """
    if isinstance(callback, list):
        callback = CallbackList(callback)
    if not isinstance(callback, BaseCallback):
        callback = ConvertCallback(callback)
    if progress_bar:
        callback = CallbackList([callback, GradientStepProgressBar()])
    callback.init_callback(agent)
    return callback


def fused_adamw(device: torch.device) -> bool | None:
    """``fused=`` for AdamW on ``device``: True on CPU and CUDA, where one kernel updates every
    parameter (on CPU the default loops over them in Python: HDT's two maze networks took 3.6
    against 1.0 ms a step, ``benchmarks/profile_step.py``); elsewhere torch's default."""
    return True if device.type in ("cpu", "cuda") else None


def make_optimizers(networks: Mapping[str, torch.nn.Module], learning_rate: float,
                    weight_decay: float, device: torch.device) -> dict[str, torch.optim.AdamW]:
    """One AdamW per network (the learning rate is the warm-up's start; :func:`clipped_step`
    sets each step's)."""
    return {name: torch.optim.AdamW(net.parameters(), lr=learning_rate,
                                    weight_decay=weight_decay, fused=fused_adamw(device))
            for name, net in networks.items()}


def clipped_step(optimizer: torch.optim.Optimizer, parameters: Iterable[torch.nn.Parameter],
                 loss: torch.Tensor, learning_rate: float,
                 grad_clip: float | None) -> torch.Tensor:
    """Backward ``loss``, clip the gradient norm of ``parameters`` to ``grad_clip`` and step
    ``optimizer`` at ``learning_rate``.

    :param optimizer: the optimizer of ``parameters``.
    :param parameters: one network's parameters.
    :param loss: a scalar that depends on them.
    :param learning_rate: this step's learning rate (the warm-up schedule's).
    :param grad_clip: the largest gradient norm (``None``: no clipping).
    :return: the gradient norm before clipping, a tensor on the device (reading it would wait
        for the device).
    """
    for group in optimizer.param_groups:
        group["lr"] = learning_rate
    optimizer.zero_grad(set_to_none=True)
    loss.backward()
    norm = torch.nn.utils.clip_grad_norm_(parameters, math.inf if grad_clip is None else grad_clip)
    optimizer.step()
    return norm


def default_logger(verbose: int, tensorboard_log: str | None, tb_log_name: str,
                   reset_num_timesteps: bool) -> Logger:
    """The logger an agent without :meth:`set_logger <hdt_agent.base.OfflineAgent.set_logger>`
    writes to: SB3's for ``verbose`` and ``tensorboard_log``; without TensorBoard one that
    prints (verbose) or drops the records, with no folder: SB3's ``configure`` would make an
    empty ``SB3-<time>`` folder in the temp root for every ``learn``."""
    if tensorboard_log is not None:
        return configure_logger(verbose, tensorboard_log, tb_log_name, reset_num_timesteps)
    return Logger(folder=None, output_formats=[HumanOutputFormat(sys.stdout)] if verbose else [])


class LogSums:
    """Sums of a training loop's logged values between dumps, kept as tensors on the device so
    that a step never waits for it (a ``.item()`` per value per step would)."""

    def __init__(self) -> None:
        self.sums: dict[str, torch.Tensor | float] = {}
        self.count = 0

    def add(self, logs: Mapping[str, torch.Tensor | float]) -> None:
        """Add one step's values (detached tensors or numbers)."""
        for key, value in logs.items():
            value = value.detach() if isinstance(value, torch.Tensor) else value
            self.sums[key] = self.sums[key] + value if key in self.sums else value
        self.count += 1

    def means(self) -> dict[str, float]:
        """The mean of every value since the last call, as Python floats; then start again."""
        means = {key: float(value) / max(1, self.count) for key, value in self.sums.items()}
        self.sums, self.count = {}, 0
        return means

    def dump(self, logger: Logger, step: int, **values: float) -> None:
        """Record the means since the last dump, then ``values``, as ``train/<key>`` and dump
        ``logger`` at ``step``."""
        for key, value in {**self.means(), **values}.items():
            logger.record(f"train/{key}", value)
        logger.dump(step)
