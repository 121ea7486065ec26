"""A stage of an Adroit demonstrator's plan: where to go, the grip, and when it ends.

Door, Hammer and Relocate each run a list of stages in order, re-reading the simulation every
env step; each expert decides what its stages' ``goal`` moves (the palm's grasp site, the
hammer's face) and how. :class:`StagedExpert` holds what they share: which stage is driven and
when the next one starts; :func:`grasp_stages` builds the palm's approach and grip that Door
and Relocate start with.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from hdt_agent.zoo.experts.hand import THUMB_OPEN, THUMB_OPPOSED

__all__ = ["Stage", "StagedExpert", "grasp_stages", "near"]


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


def near(goal: Callable[[], np.ndarray], point: Callable[[], np.ndarray],
         tolerance: float) -> Callable[[], bool]:
    """A stage's ``until``: whether ``point()`` is within ``tolerance`` (m) of ``goal()``."""
    return lambda: bool(np.linalg.norm(goal() - point()) < tolerance)


def grasp_stages(above: Callable[[], np.ndarray], grasp: Callable[[], np.ndarray],
                 site: Callable[[], np.ndarray], curl_open: float, curl_closed: float,
                 close_steps: int, max_step: float) -> list[Stage]:
    """The first stages of a grasp with the palm: *above* (to ``above()``, fingers at
    ``curl_open``), *onto* (down to ``grasp()``), *close* (fingers to ``curl_closed`` and the
    thumb opposed, for ``close_steps`` steps at speed 1).

    :param above: the point above the grasp point the palm first comes to.
    :param grasp: where the palm's grasp site goes to close the hand.
    :param site: the grasp site's position, checked against ``above`` (2 cm) and ``grasp`` (1 cm).
    :param curl_open: finger flexion (rad) while the palm comes to the grasp point.
    :param curl_closed: finger flexion (rad) of the grip.
    :param close_steps: how long the fingers take to close (steps at speed 1).
    :param max_step: the palm's fastest move per env step at speed 1 (m).
    """
    return [
        Stage("above", above, curl_open, THUMB_OPEN, near(above, site, 0.02), max_steps=60,
              max_step=max_step),
        Stage("onto", grasp, curl_open, THUMB_OPEN, near(grasp, site, 0.01), max_steps=25,
              max_step=max_step),
        Stage("close", grasp, curl_closed, THUMB_OPPOSED, lambda: True, max_steps=close_steps,
              min_steps=close_steps, max_step=max_step),
    ]


class StagedExpert:
    """The staged controller an Adroit expert builds on: it drives :attr:`stages` in order, a
    stage ending once its ``until`` holds after ``min_steps`` or after ``max_steps`` (both
    divided by the stage's pace, :meth:`pace`), and starts over from the first stage whenever
    the held object leaves the hand (:meth:`holding`) in a stage named in :attr:`held_in`.

    A subclass sets :attr:`stages` and :attr:`speed` before calling :meth:`reset`, and calls
    :meth:`_step_stage` once per env step; it may override :meth:`_jump` and :meth:`_next`.
    """

    stages: list[Stage]
    speed: float
    #: The stages in which the hand must hold the object (checked by :meth:`holding`).
    held_in: tuple[str, ...] = ()

    def reset(self) -> None:
        """Start the plan over (after ``env.reset``)."""
        self.stage_index, self.stage_steps = 0, 0

    def holding(self) -> bool:
        """Whether the object is in the hand (checked in the stages of :attr:`held_in`)."""
        return True

    @property
    def stage(self) -> Stage:
        """The stage being driven."""
        return self.stages[self.stage_index]

    def pace(self, stage: Stage) -> float:
        """How fast ``stage`` runs: ``speed``, or 1 for a stage that is not ``paced``."""
        return self.speed if stage.paced else 1.0

    def _index(self, name: str) -> int:
        return [stage.name for stage in self.stages].index(name)

    def _go_to(self, index: int) -> None:
        self.stage_index, self.stage_steps = index, 0

    def _jump(self, stage: Stage) -> int | None:
        """The stage to go to now regardless of ``stage``'s end, if any (none by default)."""
        return None

    def _next(self, stage: Stage) -> int:
        """The stage that follows ``stage`` once it is over (the next one by default)."""
        return self.stage_index + 1

    def _advance(self) -> None:
        stage = self.stage
        if stage.name in self.held_in and not self.holding():
            self._go_to(0)  # the object left the hand: start over
            return
        jump = self._jump(stage)
        if jump is not None:
            self._go_to(jump)
            return
        pace = self.pace(stage)
        if ((stage.until() and self.stage_steps >= stage.min_steps / pace)
                or self.stage_steps >= stage.max_steps / pace):
            self._go_to(self._next(stage))

    def _step_stage(self) -> Stage:
        """The stage to drive this env step (moving on first if the last one is over)."""
        self._advance()
        self.stage_steps += 1
        return self.stage
