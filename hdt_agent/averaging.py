"""Acting with an exponential moving average of the trained weights (Polyak averaging).

Offline evaluations of sequence policies swing from one checkpoint to the next (measured in
``zoo/results/hierarchy/``). An average of the recent weights acts with what those
checkpoints share; the networks that train are left as they are, so a run's
training is the same with or without the average.
"""

from __future__ import annotations

import copy
from collections.abc import Mapping

import torch

__all__ = ["WeightAverage", "average_rate", "AVERAGE_PREFIX"]

AVERAGE_PREFIX = "average_"  # a network's average is saved under this prefix and its name


def average_rate(decay: float, n_updates: int) -> float:
    """The averaging rate of update ``n_updates`` (from 1): ``min(decay, (1 + n) / (10 + n))``,
    TensorFlow's ``ExponentialMovingAverage`` with ``num_updates``, so that the first steps'
    averages are not dominated by the initial weights."""
    return min(decay, (1 + n_updates) / (10 + n_updates))


class WeightAverage:
    """Frozen copies of networks whose weights follow the trained ones'.

    After update ``n``: ``w_avg <- d * w_avg + (1 - d) * w`` with ``d = average_rate(decay,
    n)``; buffers (action bounds) are copied. The copies stay in eval mode.

    :param networks: the trained networks, copied as they are now.
    :param decay: the largest averaging rate, in (0, 1). The rate reaches it after
        ``(10 * decay - 1) / (1 - decay)`` updates (890 for 0.99, 8,990 for 0.999); until then
        the average's mean age is about a tenth of the updates made (300 after 3,000), and
        after it about ``1 / (1 - decay)``.
    """

    def __init__(self, networks: Mapping[str, torch.nn.Module], decay: float) -> None:
        self.decay = decay
        self.networks = {name: copy.deepcopy(net).requires_grad_(False).eval()
                         for name, net in networks.items()}

    @torch.no_grad()
    def update(self, networks: Mapping[str, torch.nn.Module], n_updates: int) -> None:
        """Move the averages towards ``networks`` after their update number ``n_updates``."""
        weight = 1.0 - average_rate(self.decay, n_updates)
        for name, net in networks.items():
            average = self.networks[name]
            # One call per network, not one per tensor.
            torch._foreach_lerp_(list(average.parameters()), list(net.parameters()), weight)
            buffers = list(average.buffers())
            if buffers:
                torch._foreach_copy_(buffers, list(net.buffers()))

    def saved(self) -> dict[str, torch.nn.Module]:
        """The copies under the names they are saved with (``average_<network>``)."""
        return {AVERAGE_PREFIX + name: net for name, net in self.networks.items()}
