"""A scripted demonstrator for ``AdroitHandHammer-v1``: pick the hammer up, swing its head into
the nail until the nail is driven, and hold the hammer clear.

The hand starts palm down right above the hammer, whose handle lies across the palm (along the
world's x axis, head toward the thumb, the head's striking face toward the fingertips). The
nail sticks out horizontally from an upright board, pointing roughly along -x; only the board's
height is drawn at reset (0.1..0.25 m). This hand has no slides: the arm's pitch and yaw
(``ARRx``, ``ARRy``) and the wrist's two joints (``WRJ1``, ``WRJ0``) place the hammer. The env
counts success while the nail's head (site ``S_target``) is within 1 cm of ``nail_goal``, i.e.
once the nail is driven in by 8.1 of its 9 cm.

Each step :class:`HammerExpert` re-reads the simulation and goes through its stages in order:

1. *reach*: the arm pitches down and the wrist flexes, so that the handle lies under the
   fingers' base; the thumb is pre-shaped beside the handle;
2. *close*: the four fingers curl over the handle, then the thumb closes under it;
3. *lift*: the arm pitches up, lifting the hammer off the table;
4. *aim*: the centre of the head's striking face (a point of the hammer, not the env's ``tool``
   site, which lies 4 cm off the head) goes to :data:`BACK_OFF` in front of the nail's head,
   on the nail's axis;
5. *strike*: the face is driven fast through the nail's head, to :data:`DEPTH` behind it;
6. back to *aim* and *strike* again until the nail is in by :data:`DRIVEN` (more than the env
   asks: the nail springs back ~1 mm when the hammer leaves it);
7. *hold*: the hammer goes back to the aiming point and stays there to the end of the episode
   (the nail's friction keeps it in, so success holds).

Strikes seldom drive the nail to :data:`DRIVEN`: it stops where the face reaches the end of its
travel, inside the env's success distance, so without noise the expert goes on striking to the
end of the episode, the nail staying driven; *hold* is reached only where noise helped a strike
go deeper (how far the strikes drive it: ``zoo/results/adroit/README.md``).

The arm and wrist are moved by :func:`point_step`, a damped least-squares step of the face's
position through the palm's Jacobian at that point (the hammer is assumed to move with the
palm), which also leaves out joints at their limits. Unlike ``Hand.reach``, it keeps its own
joint targets and moves them at a bounded rate: the arm's position servos lag about ten steps
behind their targets (joint damping 20 against stiffness 200), so a target set a small step
from the joint's current position barely moves it. A static offset for gravity
(``qfrc_bias / stiffness``) is added to each target.

If the hammer falls out of the hand the plan starts over from *reach*. ``speed`` scales every
stage's pace, the strike's too (a slower strike still drives the nail: the arm pushes it in).
"""

from __future__ import annotations

import gymnasium as gym
import mujoco
import numpy as np
from hdt_agent.zoo.experts.hand import FLEXION, THUMB, Hand
from hdt_agent.zoo.experts.stage import Stage, StagedExpert, near

__all__ = ["BACK_OFF", "DEPTH", "DRIVEN", "HammerExpert", "point_step"]

# The env's success: the nail's head within this distance (m) of its goal.
SUCCESS_DISTANCE = 0.01
# The expert strikes until the nail's head is this close to its goal: the nail springs back up
# to ~1 mm after a strike, and its travel ends 1 mm short of the goal (range 0.09 of 0.091 m).
# Strikes seldom get it there (see the module docstring); a strike that does ends the work.
DRIVEN = 0.006
# Centre of the head's striking face in the hammer's body frame: the head is a cylinder of
# radius 0.02 and half length 0.04 along the body's z axis, centred 0.24 m from the handle.
FACE = np.array([-0.24, 0.0, -0.04])
# The nail head's outer face is this far out from its site ``S_target`` (head 5 mm thick,
# its centre 1 mm inside the site).
NAIL_FACE = 0.004
# The aiming point is this far (m) out from the nail's head along its axis, and a strike
# drives the face to this far behind the nail's head.
BACK_OFF, DEPTH = 0.07, 0.03
# Grasp posture, found by a search over the posture's joints (scored by holding the hammer
# through noisy lifts at three speeds): the arm pitched down 0.2 rad puts the fingers' base
# over the handle, the wrist flexed 0.3 rad points the fingers down in front of it.
REACH_ARRX, REACH_WRJ0 = 0.2, 0.3
THUMB_BESIDE = np.array([1.0, 0.3, 0.2, 0.5, -0.3])  # opposed, beside the handle
THUMB_UNDER = np.array([1.0, 1.3, 0.2, 0.5, -1.0])  # flexed in under the handle
CURL = 1.0  # finger flexion (rad per joint): the tips press the handle against the thumb
LIFT_ARRX = -0.25  # arm pitch (rad) with the hammer off the table, near the nail's heights
# Joint target rates (rad per step at speed 1). Reaching down, the wrist must flex before the
# fingers come down, or they land on the handle: the wrist's servo is twice as quick as the
# arm's, so both targets move fast. The lift is as fast as a grasp holds through noise.
REACH_RATE, LIFT_RATE, FINGER_RATE, AIM_RATE, STRIKE_RATE = 0.05, 0.03, 0.1, 0.01, 0.05
# A strike is over once the face moves toward the nail by less than this (m per step).
STOPPED = 0.001
# The hammer counts as held while its handle is within this distance (m) of the palm.
HOLD_RADIUS = 0.1


# Not Hand.reach: the face is a point of a body, not a site, and the arm's targets persist and
# move at a bounded rate (the stages' paces) instead of being set afresh as a velocity servo.
def point_step(hand: Hand, targets: np.ndarray, point: np.ndarray, goal: np.ndarray,
               joints: np.ndarray, body: str, rate: float, damping: float = 0.05
               ) -> np.ndarray:
    """``targets`` moved (by at most ``rate`` per joint) toward the posture that brings
    ``point``, moving with ``body``, to ``goal``, through the damped pseudo-inverse of the
    body's Jacobian at ``point`` over ``joints``; joints whose targets are at a limit that the
    step would push further are left out and the step solved again.

    :param hand: the hand.
    :param targets: the current joint targets, in action order (not changed).
    :param point: world position of the point to move.
    :param goal: where it should go.
    :param joints: action indices of the joints allowed to move.
    :param body: the body the point moves with (the hammer is held in ``"palm"``).
    :param rate: largest change of a joint's target (rad).
    :param damping: keeps the joint step bounded near singularities.
    """
    model, data = hand.model, hand.data
    dofs = model.jnt_dofadr[model.actuator_trnid[joints, 0]]
    jacp = np.zeros((3, model.nv))
    mujoco.mj_jac(model, data, jacp, None, point, mujoco.mj_name2id(
        model, mujoco.mjtObj.mjOBJ_BODY, body))
    jac = jacp[:, dofs]
    error = goal - point
    low, high = hand.limits[joints, 0], hand.limits[joints, 1]
    free = np.ones(len(joints), dtype=bool)
    for _ in range(len(joints)):
        masked = jac * free
        step = masked.T @ np.linalg.solve(masked @ masked.T + damping**2 * np.eye(3), error)
        blocked = free & (((targets[joints] <= low) & (step < 0))
                          | ((targets[joints] >= high) & (step > 0)))
        if not blocked.any():
            break
        free &= ~blocked
    # Gravity's pull on each joint over its stiffness: the servo holds the joint that far short
    # of its target.
    stiffness = -model.actuator_biasprm[joints, 1]
    wanted = hand.joints()[joints] + step + data.qfrc_bias[dofs] / stiffness
    # A blocked joint keeps its target at the limit (moving it back toward the lagging joint
    # would free it again next step, and the solution would flip between the two each step).
    wanted = np.where(free, wanted, targets[joints])
    moved = targets.copy()
    moved[joints] = np.clip(targets[joints] + np.clip(wanted - targets[joints], -rate, rate),
                            low, high)
    return moved


class HammerExpert(StagedExpert):
    """Scripted controller for ``AdroitHandHammer-v1`` (see the module docstring).

    Its success, at its own pace, slower and under action noise, is measured in
    ``zoo/results/adroit/README.md``.

    Stateful: call :meth:`reset` after each ``env.reset``.

    :param env: an ``AdroitHandHammer-v1`` env (any wrapper depth).
    :param speed: pace of every stage (1 = normal, 0.5 = half as fast).
    :param seed: unused (the expert has no randomness); kept for the common interface.
    """

    held_in = ("aim", "strike", "hold")  # the hammer falling then starts the plan over

    def __init__(self, env: gym.Env, speed: float = 1.0, seed: int | None = None) -> None:
        self.hand = Hand(env)
        self.model, self.data = self.hand.model, self.hand.data
        self.speed = speed
        hand = self.hand
        self._arm = hand.index(["ARRx", "ARRy", "WRJ1", "WRJ0"])
        self._fingers = hand.index(FLEXION)
        self._thumb = hand.index(THUMB)
        self.stages = self._plan()
        self.reset()

    def reset(self) -> None:
        """Start the plan over (after ``env.reset``)."""
        super().reset()
        self.targets = self.hand.joints()
        self.strikes = 0
        self._last_face = self.face()
        self.face_speed = 0.0  # the face's speed toward the nail (m per step)

    # ------------------------------------------------------------------ the scene

    def face(self) -> np.ndarray:
        """World position of the centre of the hammer head's striking face."""
        hammer = self.data.body("Object")
        return hammer.xpos + hammer.xmat.reshape(3, 3) @ FACE

    def nail_axis(self) -> np.ndarray:
        """Unit vector along which the nail goes in."""
        axis = self.hand.site("nail_goal") - self.hand.site("S_target")
        return axis / np.linalg.norm(axis)

    def nail_face(self) -> np.ndarray:
        """World position of the centre of the nail head's outer face."""
        return self.hand.site("S_target") - NAIL_FACE * self.nail_axis()

    def nail_left(self) -> float:
        """Distance (m) of the nail's head from its goal: the env's success test."""
        return float(np.linalg.norm(self.hand.site("S_target") - self.hand.site("nail_goal")))

    def holding(self) -> bool:
        """Whether the hammer's handle is still in the hand."""
        return bool(np.linalg.norm(self.data.body("Object").xpos - self.hand.site("S_grasp"))
                    < HOLD_RADIUS)

    def _stopped(self) -> bool:
        """Whether the head's face has stopped moving toward the nail (the strike is over)."""
        return bool(self.face_speed < STOPPED)

    def _plan(self) -> list[Stage]:
        def aim() -> np.ndarray:
            return self.nail_face() - BACK_OFF * self.nail_axis()

        def through() -> np.ndarray:
            return self.nail_face() + DEPTH * self.nail_axis()

        never = lambda: False  # noqa: E731
        down = {"ARRx": REACH_ARRX, "ARRy": 0.0, "WRJ1": 0.0, "WRJ0": REACH_WRJ0}
        # max_step is the arm targets' rate (rad per step at speed 1).
        return [
            Stage("reach", None, 0.0, THUMB_BESIDE, never, max_steps=25, max_step=REACH_RATE,
                  posture=down),
            Stage("close fingers", None, CURL, THUMB_BESIDE, never, max_steps=10,
                  max_step=AIM_RATE, posture=down),
            Stage("close thumb", None, CURL, THUMB_UNDER, never, max_steps=15,
                  max_step=AIM_RATE, posture=down),
            Stage("lift", None, CURL, THUMB_UNDER, never, max_steps=15, max_step=LIFT_RATE,
                  posture={**down, "ARRx": LIFT_ARRX}),
            Stage("aim", aim, CURL, THUMB_UNDER, near(aim, self.face, 0.015), max_steps=60,
                  max_step=AIM_RATE),
            Stage("strike", through, CURL, THUMB_UNDER, self._stopped, max_steps=40,
                  min_steps=10, max_step=STRIKE_RATE),
            Stage("hold", aim, CURL, THUMB_UNDER, never, max_steps=10**9, max_step=AIM_RATE),
        ]

    # ------------------------------------------------------------------ control

    def _jump(self, stage: Stage) -> int | None:
        """To *hold* once the nail is driven, from *aim* or *strike*."""
        if stage.name in ("aim", "strike") and self.nail_left() < DRIVEN:
            return self._index("hold")
        return None

    def _next(self, stage: Stage) -> int:
        """After a *strike*, *aim* again (counting the strike); else the next stage."""
        if stage.name == "strike":
            self.strikes += 1
            return self._index("aim")  # draw back and strike again
        return super()._next(stage)

    def __call__(self, observation: np.ndarray) -> np.ndarray:
        """The action (26 values in [-1, 1]) for the env's state; ``observation`` is not needed,
        the expert reads the simulation."""
        face = self.face()
        self.face_speed = float((face - self._last_face) @ self.nail_axis())
        self._last_face = face
        stage = self._step_stage()
        rate = stage.max_step * self.speed
        targets = self.targets
        if stage.goal is not None:
            targets = point_step(self.hand, targets, self.face(), stage.goal(), self._arm,
                                 "palm", rate)
        else:
            wanted = np.array([stage.posture[name] for name in ("ARRx", "ARRy", "WRJ1", "WRJ0")])
            targets = targets.copy()
            targets[self._arm] += np.clip(wanted - targets[self._arm], -rate, rate)
        finger_rate = FINGER_RATE * self.speed
        targets[self._fingers] += np.clip(stage.curl - targets[self._fingers],
                                          -finger_rate, finger_rate)
        targets[self._thumb] += np.clip(stage.thumb - targets[self._thumb],
                                        -finger_rate, finger_rate)
        self.targets = targets
        return self.hand.action(targets).astype(np.float32)
