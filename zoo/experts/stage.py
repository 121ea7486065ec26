"""A stage of an Adroit demonstrator's plan: where to go, the grip, and when it ends.

Door, Hammer and Relocate each run a list of stages in order, re-reading the simulation every
env step; each expert decides what its stages' ``goal`` moves (the palm's grasp site, the
hammer's face) and how.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

__all__ = ["Stage"]


@dataclass
class Stage:
    """One step of a plan, its callables re-evaluated every env step.

    :param name: for logs, and for what an expert does in some stages only.
    :param goal: where the expert's point should go now; ``None``: the arm follows ``posture``.
    :param curl: finger flexion (rad).
    :param thumb: thumb posture.
    :param until: the stage ends once this holds (and ``min_steps`` have passed)...
    :param max_steps: ...or after this many steps at speed 1 (more when slower).
    :param max_step: the stage's fastest move per env step at speed 1: the point's (m) where
        the expert moves it with :meth:`~hdt_agent.zoo.experts.hand.Hand.reach` (Door,
        Relocate), each arm joint target's (rad) where it moves the targets at a bounded rate
        (Hammer).
    :param min_steps: it lasts at least this many steps at speed 1.
    :param posture: arm targets ``{joint: angle}`` for a stage without ``goal``.
    :param paced: whether ``speed`` scales the stage's pace.
    """

    name: str
    goal: Callable[[], np.ndarray] | None
    curl: float
    thumb: np.ndarray
    until: Callable[[], bool]
    max_steps: int
    max_step: float
    min_steps: int = 0
    posture: dict[str, float] | None = None
    paced: bool = True
