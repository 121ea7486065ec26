"""A scripted demonstrator for ``AdroitHandDoor-v1``: grasp the lever, turn it, fling the door
open.

The door's frame is placed at random at each reset; its lever (site ``S_handle``) must be
turned down past about 1.1 rad before the latch clears the frame, and the env counts success
while the door's hinge is at 1.35 rad or more. Each step :class:`DoorExpert` re-reads the
simulation and moves the palm's grasp site (``S_grasp``) with :meth:`Hand.reach` through the
arm and wrist joints, going through its stages in order:

1. *above*: fingers half bent, the palm comes to a point above the lever;
2. *onto*: the palm comes down onto the lever (the bar lies across the fingers near their base);
3. *close*: fingers and thumb close around the bar;
4. *turn*: the grasp point is driven along the lever's arc about the latch's axis while the
   forearm rolls (``ARRz``) with it, until the latch is past :data:`LATCH_OPEN`;
5. *pull*: the grasp point is driven along the door's arc about its hinge, fast;
6. once the door is past :data:`RELEASE_ANGLE` the hand, near the end of its reach (the
   handle's arc leaves it before 1 rad), lets go. The door keeps swinging past 1.35 rad on
   its own: the hinge's friction stops a door let go at 0.9 rad and 2 rad/s at about 1.4 rad;
7. *clear*: at the same time the opening hand races ahead of the swinging door and out of its
   sweep, to a point past the hinge's side (:data:`CLEAR_AHEAD`, :data:`CLEAR_RADIUS`), and
   waits there; nothing holds the door shut, so it stays open to the end of the episode.

The pull is the one stage whose pace ``speed`` does not scale: a slower fling would not swing
the door open. If a grasp slips before the release, the plan starts over from *above*.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
from hdt_agent.zoo.experts.hand import THUMB_OPEN, THUMB_OPPOSED, Hand
from hdt_agent.zoo.experts.stage import Stage, StagedExpert, grasp_stages

__all__ = ["CLEAR_AHEAD", "CLEAR_RADIUS", "DoorExpert", "LATCH_OPEN", "RELEASE_ANGLE"]

# The latch clears the frame once turned past ~1.1 rad (measured: a door pushed with 5 N m
# stays shut at 0.9 rad and opens at 1.2); the turn aims a little past that.
LATCH_OPEN = 1.2
# Door angle (rad) at which the hand lets go: the last ~0.1 rad before the handle leaves the
# arm's reach (its ARRy yaw reaches its limit near 0.95 rad on every door position).
RELEASE_ANGLE = 0.85
# How far along the arcs (rad) the turn and the pull aim ahead of the lever / the door.
TURN_LEAD, PULL_LEAD = 0.6, 0.5
# Palm speed in m per step at speed 1; the pull always runs at PULL_STEP, which swings the
# door at ~2.5 rad/s when let go.
MAX_STEP, PULL_STEP = 0.015, 0.02
# Fraction of the remaining distance the palm is asked to cover per step: high, so that action
# noise (std 0.1 moves an arm joint's target by up to 0.19 rad) is fought back hard and noisy
# grasps stay on the lever (zoo/results/adroit/README.md).
GAIN = 0.5
# Finger flexion (rad per joint): bent enough to clear the door while the palm comes down on
# the lever, and closed far past the bar, for a firm grip from the weak finger springs.
CURL_OPEN, CURL_CLOSED = 0.3, 1.4
# Where the grasp site goes relative to the lever's site, in the palm's frame: 2 cm toward the
# back of the hand (the bar touches the palm) and 1 cm toward the wrist (the bar lies in the
# fingers' crook, not under their tips, which pull off it).
GRASP_BACK, GRASP_WRISTWARD = 0.02, 0.01
# Where the hand waits once it let go, from the hinge: 5 cm past it along the door's closed
# plane (the arm gets as close as it can) and 62 cm in front, beyond the free edge's 56 cm.
CLEAR_AHEAD, CLEAR_RADIUS = 0.05, 0.62
ABOVE = 0.08  # the approach comes down onto the lever from this high above it (m)


def _rotation(axis: np.ndarray, angle: float) -> np.ndarray:
    """Rotation matrix about the unit vector ``axis`` by ``angle`` (Rodrigues)."""
    cross = np.array([[0.0, -axis[2], axis[1]], [axis[2], 0.0, -axis[0]],
                      [-axis[1], axis[0], 0.0]])
    return np.eye(3) + np.sin(angle) * cross + (1.0 - np.cos(angle)) * cross @ cross


class DoorExpert(StagedExpert):
    """Scripted controller for ``AdroitHandDoor-v1`` (see the module docstring).

    Its success, at its own pace, slower and under action noise, is measured in
    ``zoo/results/adroit/README.md``.

    Stateful: call :meth:`reset` after each ``env.reset``.

    :param env: an ``AdroitHandDoor-v1`` env (any wrapper depth).
    :param speed: pace of the palm and the lever's turn (1 = normal); the pull keeps its pace.
    :param seed: unused (the expert has no randomness); kept for the common interface.
    """

    held_in = ("turn", "pull")  # a lever slipping out of the hand then starts the plan over

    def __init__(self, env: gym.Env, speed: float = 1.0, seed: int | None = None) -> None:
        self.hand = Hand(env)
        self.data = self.hand.data
        self.speed = speed
        hand = self.hand
        self._arm = hand.index(["ARTz", "ARRx", "ARRy", "WRJ1", "WRJ0"])  # place the palm
        self._roll = hand.index(["ARRz"])[0]  # rolls the forearm, turning the lever with it
        self.stages = self._plan()
        self.reset()

    def reset(self) -> None:
        """Start the plan over (after ``env.reset``)."""
        super().reset()
        self.targets = self.hand.joints()
        self.roll_target = 0.0

    # ------------------------------------------------------------------ the scene

    def latch(self) -> float:
        """The lever's turn (rad)."""
        return float(self.data.joint("latch").qpos[0])

    def door(self) -> float:
        """The door's opening (rad)."""
        return float(self.data.joint("door_hinge").qpos[0])

    def _palm(self) -> np.ndarray:
        return self.data.body("palm").xmat.reshape(3, 3)

    def _grasp_point(self) -> np.ndarray:
        palm = self._palm()  # columns: across the palm, back of the hand, toward the fingers
        return (self.hand.site("S_handle") - GRASP_BACK * palm[:, 1]
                - GRASP_WRISTWARD * palm[:, 2])

    def _along_arc(self, joint: str, lead: float) -> np.ndarray:
        """The grasp site moved ``lead`` further about ``joint``'s axis."""
        axis_joint = self.data.joint(joint)
        anchor, axis = axis_joint.xanchor.copy(), axis_joint.xaxis.copy()
        grasp = self.hand.site("S_grasp")
        return anchor + _rotation(axis, lead) @ (grasp - anchor)

    def _clear_point(self) -> np.ndarray:
        """Out of the door's way, ahead of where it swings to: past the hinge's side (beyond the
        door's last angle) and further from the hinge than the door's free edge."""
        hinge = self.data.joint("door_hinge").xanchor.copy()
        grasp = self.hand.site("S_grasp")
        return np.array([hinge[0] + CLEAR_AHEAD, hinge[1] - CLEAR_RADIUS, grasp[2]])

    def holding(self) -> bool:
        """Whether the lever is still in the hand (its site within 4 cm of the grasp site)."""
        return bool(np.linalg.norm(self.hand.site("S_handle") - self.hand.site("S_grasp")) < 0.04)

    def _plan(self) -> list[Stage]:
        above = lambda: self._grasp_point() + ABOVE * self._palm()[:, 1]  # noqa: E731
        grasp_site = lambda: self.hand.site("S_grasp")  # noqa: E731
        return [
            *grasp_stages(above, self._grasp_point, grasp_site, CURL_OPEN, CURL_CLOSED,
                          close_steps=8, max_step=MAX_STEP),
            Stage("turn", lambda: self._along_arc("latch", TURN_LEAD), CURL_CLOSED,
                  THUMB_OPPOSED, lambda: self.latch() > LATCH_OPEN, max_steps=80,
                  max_step=MAX_STEP),
            Stage("pull", lambda: self._along_arc("door_hinge", PULL_LEAD), CURL_CLOSED,
                  THUMB_OPPOSED, lambda: self.door() > RELEASE_ANGLE, max_steps=60,
                  max_step=PULL_STEP, paced=False),
            Stage("clear", self._clear_point, 0.0, THUMB_OPEN, lambda: False, max_steps=10**9,
                  max_step=PULL_STEP, paced=False),
        ]

    # ------------------------------------------------------------------ control

    def __call__(self, observation: np.ndarray) -> np.ndarray:
        """The action (28 values in [-1, 1]) for the env's state; ``observation`` is not needed,
        the expert reads the simulation."""
        stage = self._step_stage()
        pace = self.pace(stage)
        hand = self.hand
        targets = hand.reach(self.targets, "S_grasp", stage.goal(), self._arm,
                             max_step=stage.max_step * pace, gain=GAIN)
        if stage.name == "turn":  # roll the forearm with the lever, the grip turning with it
            self.roll_target = hand.joints()[self._roll] + TURN_LEAD * pace
        elif stage.name in ("above", "onto"):
            self.roll_target = 0.0
        targets[self._roll] = self.roll_target + hand.sag()[self._roll]
        self.targets = hand.grip(targets, stage.curl, stage.thumb)
        return hand.action(self.targets).astype(np.float32)
