"""A scripted demonstrator for ``AdroitHandRelocate-v1``: pick the ball up off the table and
hold it inside the green target.

The ball (radius 3.5 cm, 0.18 kg) is placed at random on the table at each reset and the
target site ``target`` at random above it; the env counts success while the ball's centre is
within 0.1 m of the target's. The hand starts palm down, fingers pointing along +y, with its
lift ``ARTy`` resting on its lower limit. Each step :class:`RelocateExpert` re-reads the
simulation and moves the palm's grasp site (``S_grasp``, the point under the palm where a held
ball's centre sits) with :meth:`Hand.reach` through the arm's forward slide, its pitch and yaw
and the wrist, going through its stages in order:

1. *above*: fingers slightly bent, thumb straight beside the palm, the grasp site comes to a
   point above the grasp point, :data:`GRASP_BEHIND` behind the ball's centre (toward the
   wrist) so that the ball lies under the fingers' base rather than under the palm's heel;
2. *onto*: the hand comes down (pitching forward: the lift is already at its lowest) until
   the grasp site is on the grasp point, the palm resting on the ball's top;
3. *close*: fingers curl past where they meet the ball and the thumb swings under the palm;
   the curling fingers roll the ball back into the palm, off the table, and cage it there;
4. *lift*: the hand rises straight up until the ball is :data:`LIFT_HEIGHT` above the table,
   so that it is not dragged over the table toward the target;
5. *carry*: the grasp site is driven by where the ball is from the target (the ball rides in
   the hand) until the ball's centre is on the target's, and kept there to the episode's end.

While the ball is carried (*lift*, *carry*) the wrist's flexion ``WRJ0`` leaves the reach and
instead keeps the fingers :data:`CARRY_PITCH` below the horizontal; in every stage the
forearm's roll ``ARRz`` is servoed back to level. Both only matter under action noise, which
otherwise tips or rolls the ball out of the cage.

If the ball leaves the hand during *lift* or *carry* (its centre more than
:data:`HOLD_RADIUS` from the grasp site), the plan starts over from *above*.
"""

from __future__ import annotations

from collections.abc import Callable

import gymnasium as gym
import numpy as np
from hdt_agent.zoo.experts.hand import THUMB_OPPOSED, Hand
from hdt_agent.zoo.experts.stage import Stage, StagedExpert, grasp_stages

__all__ = ["GRASP_BEHIND", "HOLD_RADIUS", "LIFT_HEIGHT", "RelocateExpert"]

# Where the grasp site goes, behind the ball's centre along the fingers (m): the fingers then
# close on the ball's far side and roll it into the palm. With the grasp site on the ball's
# centre the ball sits under the palm's heel, and the curling fingers push it out toward the
# wrist instead (how far behind lifts the ball: zoo/results/adroit/README.md).
GRASP_BEHIND = 0.03
ABOVE = 0.08  # the approach comes down onto the ball from this high above it (m)
# Finger flexion (rad per joint): bent a little so the tips do not stub the table as the hand
# pitches down; closed near the joints' 1.57 limit, for a firm cage from the weak finger
# springs (the fingers stop on the ball near 1.0-1.4 rad).
CURL_OPEN, CURL_CLOSED = 0.3, 1.45
# Steps the fingers take to close on the ball and roll it into the palm (it stops rising
# off the table after ~8).
CLOSE_STEPS = 12
LIFT_HEIGHT = 0.1  # how high the ball's centre is lifted before the carry (m)
# The ball counts as held while its centre is this close to the grasp site (m); a held ball
# sits within ~1.5 cm of it.
HOLD_RADIUS = 0.05
# Palm speed in m per step at speed 1: a 35 cm carry takes ~25 steps.
MAX_STEP = 0.015
# Fraction of the remaining distance (or angle) the palm is asked to cover per step: high, so
# that action noise is fought back hard (as in :class:`~hdt_agent.zoo.experts.door.DoorExpert`).
GAIN = 0.5
# How far the fingers point below the horizontal while the ball is carried (rad). Held, the
# ball creeps toward the wrist, the cage's open side, and falls out there; a carry to a high
# target pitches the arm nose-up and speeds that; the wrist levelling the palm keeps the ball
# in more often under action noise (zoo/results/adroit/README.md).
CARRY_PITCH = 0.1


class RelocateExpert(StagedExpert):
    """Scripted controller for ``AdroitHandRelocate-v1`` (see the module docstring).

    Its success, at its own pace, slower and under action noise, is measured in
    ``zoo/results/adroit/README.md``.

    Stateful: call :meth:`reset` after each ``env.reset``.

    :param env: an ``AdroitHandRelocate-v1`` env (any wrapper depth).
    :param speed: pace of the palm and of the stages' step counts (1 = normal).
    :param seed: unused (the expert has no randomness); kept for the common interface.
    """

    held_in = ("lift", "carry")  # the ball falling out of the hand then starts the plan over

    def __init__(self, env: gym.Env, speed: float = 1.0, seed: int | None = None) -> None:
        self.hand = Hand(env)
        self.data = self.hand.data
        self.speed = speed
        # place the palm: forward by the slide ARTz, sideways and up by the arm's yaw and pitch,
        # and the wrist (Door's joints). The lift ARTy is left out: gravity holds it on its lower
        # limit, as the target that would hold the arm up (0.24 m above it, Hand.sag) lies past
        # the joint's 0.2 m range, to which Hand.action clips it. The slide ARTx is left out
        # as the yaw ARRy covers the table's width; with it the ball slipped out more often.
        self._arm = self.hand.index(["ARTz", "ARRx", "ARRy", "WRJ1", "WRJ0"])
        self._roll = self.hand.index(["ARRz"])[0]
        self._pitch = self.hand.index(["WRJ0"])[0]
        self._carry_arm = self._arm[self._arm != self._pitch]
        self.stages = self._plan()
        self.reset()

    def reset(self) -> None:
        """Start the plan over (after ``env.reset``)."""
        super().reset()
        self.targets = self.hand.joints()

    # ------------------------------------------------------------------ the scene

    def ball(self) -> np.ndarray:
        """The ball's centre."""
        return self.data.body("Object").xpos.copy()

    def _grasp_point(self) -> np.ndarray:
        fingers = self.data.body("palm").xmat.reshape(3, 3)[:, 2]  # toward the fingertips
        return self.ball() - GRASP_BEHIND * fingers

    def _lift_point(self) -> np.ndarray:
        """The grasp site moved straight up by what the ball still lacks of the lift."""
        rise = max(LIFT_HEIGHT + 0.01 - self.ball()[2], 0.0)  # aims 1 cm past, to get there
        return self.hand.site("S_grasp") + np.array([0.0, 0.0, rise])

    def _carry_point(self) -> np.ndarray:
        """The grasp site moved by where the ball is from the target."""
        return self.hand.site("S_grasp") + self.hand.site("target") - self.ball()

    def holding(self) -> bool:
        """Whether the ball is in the hand."""
        return bool(np.linalg.norm(self.ball() - self.hand.site("S_grasp")) < HOLD_RADIUS)

    def _plan(self) -> list[Stage]:
        above: Callable[[], np.ndarray] = lambda: (  # noqa: E731
            self._grasp_point() + np.array([0.0, 0.0, ABOVE]))
        grasp_site = lambda: self.hand.site("S_grasp")  # noqa: E731
        return [
            *grasp_stages(above, self._grasp_point, grasp_site, CURL_OPEN, CURL_CLOSED,
                          close_steps=CLOSE_STEPS, max_step=MAX_STEP),
            Stage("lift", self._lift_point, CURL_CLOSED, THUMB_OPPOSED,
                  lambda: self.ball()[2] > LIFT_HEIGHT, max_steps=40, max_step=MAX_STEP),
            Stage("carry", self._carry_point, CURL_CLOSED, THUMB_OPPOSED, lambda: False,
                  max_steps=10**9, max_step=MAX_STEP),
        ]

    # ------------------------------------------------------------------ control

    def _servo(self, joint: int, error: float) -> float:
        """The target that moves ``joint`` by :data:`GAIN` of ``error`` (rad) this step."""
        hand = self.hand
        velocity = np.array([GAIN * error / hand.dt])
        return float(hand.joints()[joint] + hand.drive(np.array([joint]), velocity)[0])

    def __call__(self, observation: np.ndarray) -> np.ndarray:
        """The action (30 values in [-1, 1]) for the env's state; ``observation`` is not needed,
        the expert reads the simulation."""
        stage = self._step_stage()
        hand = self.hand
        carrying = stage.name in ("lift", "carry")  # the wrist then levels the palm instead
        targets = hand.reach(self.targets, "S_grasp", stage.goal(),
                             self._carry_arm if carrying else self._arm,
                             max_step=stage.max_step * self.speed, gain=GAIN)
        if carrying:  # the wrist holds the fingers CARRY_PITCH below the horizontal
            fingers = self.data.body("palm").xmat.reshape(3, 3)[:, 2]
            targets[self._pitch] = self._servo(self._pitch, np.arcsin(fingers[2]) + CARRY_PITCH)
        # The forearm's roll is servoed back to level, the palm facing down: left to a fixed
        # target, action noise drifts it and tips the ball out.
        targets[self._roll] = self._servo(self._roll, -hand.joints()[self._roll])
        self.targets = hand.grip(targets, stage.curl, stage.thumb)
        return hand.action(self.targets).astype(np.float32)
