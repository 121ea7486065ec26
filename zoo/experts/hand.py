"""What every Adroit demonstrator shares: the hand's actuators as joint targets, and moving a
site of the hand toward a point through MuJoCo's site Jacobian.

The Adroit envs (gymnasium-robotics ``AdroitHand*-v1``) map an action ``a`` in [-1, 1] to a
control ``act_mean + a * act_rng`` of position actuators, one per actuated joint. A position
actuator pushes with ``gain * ctrl + bias * q``, so it holds its joint where that is zero:
``q = -gain / bias * ctrl`` (1 for the fingers, 2.5 for the arm's joints). A demonstrator
therefore keeps a target for each actuated joint and :meth:`Hand.action` turns the targets
into the action that asks for them; gravity and contacts leave a small offset, which the
demonstrators close by feeding back what they read from the simulation.
"""

from __future__ import annotations

from collections.abc import Sequence

import gymnasium as gym
import mujoco
import numpy as np

__all__ = ["FLEXION", "Hand", "THUMB", "THUMB_OPEN", "THUMB_OPPOSED", "VELOCITY_LAG"]

# Seconds within which :meth:`Hand.drive` brings a joint to the velocity asked for: three env
# steps, short next to the ~20 steps a reach takes to settle, so the two loops do not ring.
VELOCITY_LAG = 0.03

# How near its limit (rad or m) a joint counts as at it, for :meth:`Hand.reach`: a joint held
# at its limit stalls a step that leans on it (Relocate's hand starts with ARTy at its lowest).
LIMIT_MARGIN = 0.01

#: the flexion joints of the four fingers (their spread joints, ``*J3`` and ``LFJ4``, stay put)
FLEXION = tuple(f"{finger}J{joint}" for finger in ("FF", "MF", "RF", "LF") for joint in (2, 1, 0))
#: the thumb's joints, base to tip
THUMB = ("THJ4", "THJ3", "THJ2", "THJ1", "THJ0")
#: thumb straight, beside the palm
THUMB_OPEN = np.zeros(len(THUMB))
#: thumb swung under the palm and bent toward the fingers, to close a grasp from the other side
THUMB_OPPOSED = np.array([0.4, 1.1, 0.2, 0.4, -0.6])


class Hand:
    """The actuated joints of an Adroit env, read and commanded by name.

    :param env: an ``AdroitHand*-v1`` env (any wrapper depth).
    """

    def __init__(self, env: gym.Env) -> None:
        base = env.unwrapped
        self.model, self.data = base.model, base.data
        model = self.model
        self.act_mean = np.asarray(base.act_mean, dtype=float)
        self.act_rng = np.asarray(base.act_rng, dtype=float)
        joint_ids = model.actuator_trnid[:, 0]
        #: names of the actuated joints, in action order
        self.joint_names = [mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, j)
                            for j in joint_ids]
        self._qpos = model.jnt_qposadr[joint_ids]
        self._dof = model.jnt_dofadr[joint_ids]
        self._ctrl_per_q = -model.actuator_biasprm[:, 1] / model.actuator_gainprm[:, 0]
        #: how hard each actuator pushes per unit of its joint's distance from the target
        self.stiffness = -model.actuator_biasprm[:, 1].copy()
        #: joint limits of the actuated joints, ``(n, 2)``
        self.limits = model.jnt_range[joint_ids].copy()
        self._jacp = np.zeros((3, model.nv))
        self._inertia = np.zeros((model.nv, model.nv))
        self._flexion, self._thumb = self.index(FLEXION), self.index(THUMB)
        #: seconds of simulated time per env step
        self.dt = float(base.dt)

    def index(self, names: Sequence[str]) -> np.ndarray:
        """Action indices of the named joints (``"ARTz"``, ``"FFJ2"``, ...)."""
        missing = [name for name in names if name not in self.joint_names]
        if missing:
            raise KeyError(f"no actuated joints {missing}; this hand has {self.joint_names}")
        return np.array([self.joint_names.index(name) for name in names])

    def joints(self) -> np.ndarray:
        """Positions of the actuated joints, in action order (a copy)."""
        return self.data.qpos[self._qpos].copy()

    def action(self, targets: np.ndarray) -> np.ndarray:
        """The action whose actuators hold each joint at ``targets`` (clipped to the joints'
        limits and the action space)."""
        targets = np.clip(targets, self.limits[:, 0], self.limits[:, 1])
        ctrl = targets * self._ctrl_per_q
        return np.clip((ctrl - self.act_mean) / self.act_rng, -1.0, 1.0)

    def site(self, name: str) -> np.ndarray:
        """World position of a site (a copy)."""
        return self.data.site(name).xpos.copy()

    def jacobian(self, site: str, joints: np.ndarray) -> np.ndarray:
        """``(3, len(joints))``: how the site's world position moves per unit of each joint."""
        mujoco.mj_jacSite(self.model, self.data, self._jacp, None,
                          mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_SITE, site))
        return self._jacp[:, self._dof[joints]].copy()

    def sag(self) -> np.ndarray:
        """How far past each joint its target must be for the actuator to hold it still against
        gravity (and the arm's other bias forces): ``qfrc_bias / stiffness``, in action order.
        Adding it to the targets removes the steady offset without integrating the error, which
        oscillates against the actuators' lag."""
        return self.data.qfrc_bias[self._dof] / self.stiffness

    def reach(self, targets: np.ndarray, site: str, goal: np.ndarray, joints: np.ndarray,
              max_step: float = 0.01, gain: float = 0.15, damping: float = 0.05) -> np.ndarray:
        """``targets`` moved so that ``site`` moves this step toward ``goal`` by ``gain`` of the
        way, at most ``max_step`` (m), through the damped pseudo-inverse of its Jacobian over
        ``joints`` only.

        The arm's actuators are stiff springs against heavy joint damping, so a target only a
        little ahead of the joint barely moves it. The targets are therefore set as a velocity
        servo: far enough ahead that the spring pushes the joint's damping at the wanted joint
        velocity, plus what brings the joint's inertia to that velocity within
        :data:`VELOCITY_LAG`, plus :meth:`sag`. The site then follows ``goal`` with no steady
        offset and no overshoot (a goal 35 cm away is reached within 1 cm in 25-45 steps).

        :param targets: the current joint targets, in action order.
        :param site: a site of the hand (``"S_grasp"``, the palm).
        :param goal: world position to move the site toward.
        :param joints: action indices of the joints allowed to move (see :meth:`index`).
        :param max_step: fastest the site is moved, in m per env step.
        :param gain: fraction of the remaining distance asked for in one step (0.15: the site
            settles in about 20 steps once within ``max_step / gain`` of the goal).
        :param damping: keeps the joint step bounded near singularities.
        """
        error = gain * (goal - self.site(site))
        norm = np.linalg.norm(error)
        if norm > max_step:
            error *= max_step / norm
        jac = self.jacobian(site, joints)
        position = self.joints()[joints]
        low, high = self.limits[joints, 0] + LIMIT_MARGIN, self.limits[joints, 1] - LIMIT_MARGIN
        free = np.ones(len(joints), dtype=bool)
        for _ in range(3):  # joints a step would push past their limits are left out, re-solved
            part = jac * free
            step = part.T @ np.linalg.solve(part @ part.T + damping**2 * np.eye(3), error)
            blocked = free & (((position <= low) & (step < 0)) | ((position >= high) & (step > 0)))
            if not blocked.any():
                break
            free &= ~blocked
        step = step * free
        moved = targets.copy()
        moved[joints] = self.joints()[joints] + self.drive(joints, step / self.dt)
        return moved

    def drive(self, joints: np.ndarray, velocity: np.ndarray) -> np.ndarray:
        """How far ahead of the named joints their targets must be for them to move at
        ``velocity`` (rad/s or m/s) against damping, inertia and gravity."""
        dofs = self._dof[joints]
        mujoco.mj_fullM(self.model, self.data, self._inertia)
        inertia = self._inertia[dofs, dofs]
        force = (self.model.dof_damping[dofs] * velocity
                 + inertia * (velocity - self.data.qvel[dofs]) / VELOCITY_LAG)
        return force / self.stiffness[joints] + self.sag()[joints]

    def grip(self, targets: np.ndarray, curl: float, thumb: np.ndarray) -> np.ndarray:
        """``targets`` with every finger's three flexion joints at ``curl`` (rad; 0 is straight)
        and the thumb's five joints at ``thumb`` (:data:`THUMB_OPEN`, :data:`THUMB_OPPOSED`).
        The fingers' actuators are weak springs (1 N m per rad), so the grip's strength is how
        far ``curl`` lies past where the fingers meet the object."""
        gripped = targets.copy()
        gripped[self._flexion] = curl
        gripped[self._thumb] = thumb
        return gripped
