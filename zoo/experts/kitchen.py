"""FrankaKitchen's scripted expert: an end-effector controller for kitchen-complete's tasks.

:class:`KitchenExpert` completes D4RL's kitchen-complete tasks in their order, microwave,
kettle, light switch, slide cabinet, on Gymnasium-Robotics' ``FrankaKitchen-v1``. It controls
the end effector: each step it moves the Franka's ``end_effector`` site a bounded step toward a
waypoint (position and orientation), maps that 6-D step to the 7 arm joints with a damped
pseudo-inverse of MuJoCo's site Jacobian (``mujoco.mj_jacSite``), and opens or closes the
gripper. Each sub-task is a short list of waypoints, all read from the simulation every step
(handle sites, the microwave hinge, the kettle's handle), so the expert follows the objects as
they move: approach, grasp or contact, pull / carry / push, release and retreat. It moves on
to the next sub-task once the env's own success test for the current one holds (an element's
joints within ``BONUS_THRESH`` of their goal).

The env turns an action ``a`` into a position target ``q_observed + 2 * a * dt`` per joint
(``dt`` = 0.08 s), held by stiff position actuators against joint damping and gravity; the
expert adds each joint's gravity torque over its actuator gain so the arm does not sag.

:mod:`hdt_agent.zoo.datasets.kitchen` plays it into Minari episodes and measures it (see
``zoo/results/kitchen``).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import gymnasium as gym
import mujoco
import numpy as np
from gymnasium_robotics.envs.franka_kitchen.kitchen_env import BONUS_THRESH, OBS_ELEMENT_GOALS

__all__ = ["KITCHEN_TASKS", "KitchenExpert", "Stage", "task_done"]

# D4RL kitchen-complete's tasks, in the order its demonstrations did them.
KITCHEN_TASKS = ("microwave", "kettle", "light switch", "slide cabinet")

OPEN, CLOSED = 1.0, -1.0  # gripper commands: finger velocity toward open / closed
# How far ahead along its arc (rad) the microwave handle is pulled: a fast pull holds the handle
# for fewer steps, and the grip, only friction of soft contacts, slips a little every step.
PULL_LEAD = 0.45
# Fraction of the way back to the start posture asked of the joints per step, in the null space
# of the end-effector task.
POSTURE_GAIN = 0.05


def task_done(observation: dict, task: str, margin: float = 0.0) -> bool:
    """The env's success test for ``task`` on a Dict observation (``margin`` tightens it)."""
    achieved, desired = observation["achieved_goal"][task], observation["desired_goal"][task]
    return bool(np.linalg.norm(achieved - desired) < BONUS_THRESH - margin)


def _rot_z(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _clip_norm(vector: np.ndarray, limit: float) -> np.ndarray:
    norm = np.linalg.norm(vector)
    return vector if norm <= limit else vector * (limit / norm)


# End-effector site frames (columns: the site's x, y, z axes in the world). The site's z axis is
# the approach direction and the fingers close along its y axis. Pointing at the kitchen (+y),
# fingers along x, as the arm starts:
FORWARD = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0]])
# Toward +y with the fingers along z, to close them over a horizontal bar (the kettle's handle);
# rolled this way, not the other, joint 7 stays inside its range.
FORWARD_ROLLED = np.array([[-1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, 1.0, 0.0]])


@dataclass
class Stage:
    """One waypoint of a sub-task, re-evaluated every step so it follows moving objects.

    :param name: for logs.
    :param position: where the end-effector site should go (world frame).
    :param rotation: the site's target frame (3x3, columns are its axes in the world).
    :param gripper: :data:`OPEN` or :data:`CLOSED`.
    :param tolerance: the stage ends within this distance (m) of ``position``...
    :param until: ...or, when given, once this holds instead.
    :param min_steps: the stage lasts at least this many steps (the gripper closing).
    :param max_steps: and at most this many, whatever its end test says.
    :param abort: when given and it holds, the sub-task starts over from its first stage (the
        grasp was lost).
    :param finishes: whether the sub-task's success ends it here (``False`` while carrying
        something that must first be set down).
    """

    name: str
    position: Callable[[], np.ndarray]
    rotation: Callable[[], np.ndarray]
    gripper: float
    tolerance: float = 0.02
    until: Callable[[], bool] | None = None
    min_steps: int = 0
    max_steps: int = 60
    abort: Callable[[], bool] | None = None
    finishes: bool = True


class KitchenExpert:
    """Scripted end-effector controller for FrankaKitchen's microwave, kettle, light switch and
    slide cabinet tasks (see the module docstring).

    Stateful: call :meth:`reset` after each ``env.reset``
    (:func:`hdt_agent.zoo.datasets.kitchen.kitchen_episodes` does).

    :param env: a ``FrankaKitchen-v1`` env (any wrapper depth).
    :param noise: standard deviation of Gaussian noise added to each action before clipping.
    :param seed: seed of the noise generator.
    :param tasks: the sub-tasks to do, in order.
    :param margin: a sub-task counts as done for the expert once its distance to the goal is
        below ``BONUS_THRESH - margin``: a little past the env's threshold, so later bumps do not
        undo it.
    :param max_step: largest end-effector displacement asked for in one step (m).
    :param max_turn: largest rotation asked for in one step (rad).
    :param gain: fraction of the remaining error asked for in one step.
    :param damping: damping of the pseudo-inverse (keeps joint steps bounded near
        singularities).
    """

    def __init__(self, env: gym.Env, noise: float = 0.0, seed: int | None = None,
                 tasks: Sequence[str] = KITCHEN_TASKS, margin: float = 0.05,
                 max_step: float = 0.05, max_turn: float = 0.15, gain: float = 0.8,
                 damping: float = 0.05) -> None:
        unknown = set(tasks) - set(_PLANS)
        if unknown:
            raise ValueError(f"no plan for {sorted(unknown)}; choose from {sorted(_PLANS)}")
        base = env.unwrapped
        self.model, self.data = base.model, base.data
        self.dt = base.robot_env.dt
        self.noise = noise
        self.rng = np.random.default_rng(seed)
        self.tasks = tuple(tasks)
        self.margin = margin
        self.max_step, self.max_turn, self.gain, self.damping = max_step, max_turn, gain, damping
        model = self.model
        self._ee = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, "end_effector")
        self._kp = model.actuator_gainprm[:7, 0].copy()
        self._rest = base.robot_env.init_qpos[:7].copy()  # posture the null space drifts to
        # Joint limits less a margin: the model's, narrowed by the env's own clipping of the
        # targets (it keeps joint 6 above 0, where the model allows -1.66). The arm starts with
        # joint 2 at its lower limit.
        bounds = base.robot_env.robot_pos_bound[:7]
        self._low = np.maximum(model.jnt_range[:7, 0], bounds[:, 0]) + 0.03
        self._high = np.minimum(model.jnt_range[:7, 1], bounds[:, 1]) - 0.03
        self._jacp = np.zeros((3, model.nv))
        self._jacr = np.zeros((3, model.nv))
        self.observation: dict | None = None
        self.reset()

    # ------------------------------------------------------------------ sim read-outs

    def site(self, name: str) -> np.ndarray:
        """World position of a site of the kitchen model (a copy)."""
        return self.data.site(name).xpos.copy()

    def body_frame(self, name: str) -> tuple[np.ndarray, np.ndarray]:
        """World position and rotation matrix of a body."""
        body = self.data.body(name)
        return body.xpos.copy(), body.xmat.reshape(3, 3).copy()

    def done(self, task: str, margin: float | None = None) -> bool:
        """The env's success test for ``task`` on the last observation (tightened by
        ``margin``, default the expert's)."""
        if self.observation is None:
            return False
        return task_done(self.observation, task, self.margin if margin is None else margin)

    def grasp_lost(self) -> bool:
        """Whether the closed fingers met nothing: the object slipped out of the gripper."""
        return bool(self.data.qpos[7:9].sum() < 0.01)

    # ------------------------------------------------------------------ plan bookkeeping

    def reset(self) -> None:
        """Start over from the first sub-task (after ``env.reset``)."""
        self.task_index = 0
        self._hold: np.ndarray | None = None
        self._start_task()

    def _start_task(self) -> None:
        self.stages: list[Stage] = []
        self.retreat: list[Stage] = []
        if self.task_index < len(self.tasks):
            self.stages, self.retreat = _PLANS[self.tasks[self.task_index]](self)
        self.stage_index, self.stage_steps, self.retreating = 0, 0, False

    @property
    def task(self) -> str | None:
        """The sub-task being done (``None`` once all are)."""
        return self.tasks[self.task_index] if self.task_index < len(self.tasks) else None

    @property
    def stage(self) -> Stage | None:
        """The waypoint being driven to (``None`` once all sub-tasks are done)."""
        stages = self.retreat if self.retreating else self.stages
        return stages[self.stage_index] if self.stage_index < len(stages) else None

    def _advance(self) -> None:
        """Move through stages: to the retreat once the sub-task is done, to the next sub-task
        once retreated, back to the first stage if the stages ran out without success."""
        task = self.task
        if task is None:
            return
        stage = self.stage
        if not self.retreating and stage is not None and stage.finishes and self.done(task):
            self.retreating, self.stage_index, self.stage_steps = True, 0, 0
            stage = self.stage
        if stage is not None and stage.abort is not None and stage.abort():
            self.stage_index, self.stage_steps = 0, 0
            return
        while stage is not None:
            reached = (stage.until() if stage.until is not None
                       else np.linalg.norm(stage.position() - self.site_position) < stage.tolerance)
            if not ((reached and self.stage_steps >= stage.min_steps)
                    or self.stage_steps >= stage.max_steps):
                return
            self.stage_index, self.stage_steps = self.stage_index + 1, 0
            stage = self.stage
        if self.retreating:
            self.task_index += 1
            self._start_task()
        elif self.done(task):  # the last work stage finished it (the kettle set down)
            self.retreating, self.stage_index = True, 0
        else:
            self.stage_index = 0  # the sub-task is not done: try it again from the approach

    # ------------------------------------------------------------------ control

    @property
    def site_position(self) -> np.ndarray:
        """World position of the end-effector site."""
        return self.data.site_xpos[self._ee]

    def __call__(self, observation: dict) -> np.ndarray:
        """The expert's action (9 values in [-1, 1]) for a FrankaKitchen Dict observation."""
        self.observation = observation
        self._advance()
        stage = self.stage
        if stage is None:  # every sub-task done: hold still where the last one left off
            if self._hold is None:
                self._hold = self.site_position.copy()
            position, rotation, gripper = self._hold, None, OPEN
        else:
            position, rotation, gripper = stage.position(), stage.rotation(), stage.gripper
            self.stage_steps += 1
        action = np.empty(9)
        action[:7] = self.arm_action(position, rotation)
        action[7:] = gripper
        if self.noise:
            action = action + self.rng.normal(0.0, self.noise, size=9)
        return np.clip(action, -1.0, 1.0)

    def arm_action(self, position: np.ndarray, rotation: np.ndarray | None) -> np.ndarray:
        """Joint-velocity action moving the end-effector site a bounded step toward
        ``position`` / ``rotation`` (``None``: keep the current orientation)."""
        model, data = self.model, self.data
        mujoco.mj_jacSite(model, data, self._jacp, self._jacr, self._ee)
        jac = np.vstack([self._jacp[:, :7], self._jacr[:, :7]])  # (6, 7): arm joints only
        step = np.zeros(6)
        step[:3] = _clip_norm(self.gain * (position - data.site_xpos[self._ee]), self.max_step)
        if rotation is not None:
            current = data.site_xmat[self._ee].reshape(3, 3)
            # Small-angle rotation vector taking the current frame to the target frame.
            error = 0.5 * np.cross(current.T, rotation.T).sum(axis=0)
            step[3:] = _clip_norm(self.gain * error, self.max_turn)
        else:
            jac = jac[:3]
            step = step[:3]
        q = data.qpos[:7]
        free = np.ones(7, dtype=bool)
        for _ in range(3):  # joints pushed into their limits are taken out and the step re-solved
            dq = self._solve(jac * free, step, q)
            blocked = free & (((q < self._low) & (dq < 0)) | ((q > self._high) & (dq > 0)))
            if not blocked.any():
                break
            free &= ~blocked
        dq = dq * free
        # The actuators' targets are held against gravity: add the sag each target would see.
        dq = dq + data.qfrc_bias[:7] / self._kp
        return dq / (2.0 * self.dt)  # the env moves each target by 2 * action * dt

    def _solve(self, jac: np.ndarray, step: np.ndarray, q: np.ndarray) -> np.ndarray:
        """Damped least squares ``J^T (J J^T + lambda^2 I)^-1 step``, plus a drift toward the
        rest posture in the Jacobian's null space."""
        inverse = jac.T @ np.linalg.inv(jac @ jac.T + self.damping**2 * np.eye(len(step)))
        null = np.eye(7) - inverse @ jac
        return inverse @ step + null @ (POSTURE_GAIN * (self._rest - q))


# ---------------------------------------------------------------------- sub-task plans
#
# Each plan returns (work stages, retreat stages) of callables over the live simulation.


def _constant(value: np.ndarray) -> Callable[[], np.ndarray]:
    """A stage target that does not move (a fixed point, a fixed frame)."""
    return lambda: value


def _microwave(expert: KitchenExpert) -> tuple[list[Stage], list[Stage]]:
    """Grasp the door's vertical handle, swing it open along its arc, let go, back off."""

    def door() -> tuple[np.ndarray, np.ndarray]:
        return expert.body_frame("microdoorroot")  # hinge point, door frame

    def grasp() -> np.ndarray:  # just behind the handle's axis: the fingertips clear the door
        _, frame = door()
        return expert.site("microhandle_site") + 0.005 * frame[:, 1]

    def before() -> np.ndarray:  # 10 cm in front of the handle
        _, frame = door()
        return grasp() - 0.10 * frame[:, 1]

    def pull() -> np.ndarray:  # the grasp point further along the opening arc
        hinge, _ = door()
        return hinge + _rot_z(-PULL_LEAD) @ (grasp() - hinge)

    def clear() -> np.ndarray:  # away from the open door, toward the middle of the kitchen
        return expert.site("microhandle_site") + np.array([0.05, -0.10, 0.03])

    def facing() -> np.ndarray:  # approach along the door's normal, fingers along the door
        return door()[1] @ FORWARD

    return (
        [Stage("before handle", before, facing, OPEN, tolerance=0.03),
         Stage("at handle", grasp, facing, OPEN, tolerance=0.01, max_steps=30),
         Stage("close", grasp, facing, CLOSED, min_steps=4, max_steps=4),
         Stage("pull", pull, facing, CLOSED, until=lambda: expert.done("microwave"),
               abort=expert.grasp_lost, max_steps=35)],
        [Stage("release", grasp, facing, OPEN, min_steps=3, max_steps=3),
         Stage("clear", clear, facing, OPEN, tolerance=0.04, max_steps=20)],
    )


def _kettle(expert: KitchenExpert) -> tuple[list[Stage], list[Stage]]:
    """Grasp the kettle's handle bar from the front, carry it over to the top-left burner, set it
    down, let go, back off."""
    start = expert.site("kettle_site")  # the handle bar's centre, where the kettle stands now
    # Where the bar's centre is once the kettle stands at its goal (the site sits 0.259 above the
    # kettle's origin, the goal's position).
    goal = OBS_ELEMENT_GOALS["kettle"][:3] + np.array([0.0, 0.0, 0.259])
    lift = np.array([0.0, 0.0, 0.10])

    def bar() -> np.ndarray:
        return expert.site("kettle_site")

    rolled = _constant(FORWARD_ROLLED)
    back = np.array([0.0, -0.12, 0.0])
    return (
        [Stage("before bar", lambda: bar() + back, rolled, OPEN, tolerance=0.03),
         Stage("at bar", bar, rolled, OPEN, tolerance=0.01, max_steps=30),
         Stage("close", bar, rolled, CLOSED, min_steps=5, max_steps=5, finishes=False),
         Stage("lift", _constant(start + lift), rolled, CLOSED, tolerance=0.03, finishes=False),
         Stage("carry", _constant(goal + lift), rolled, CLOSED, tolerance=0.03, finishes=False),
         Stage("lower", _constant(goal + np.array([0.0, 0.0, 0.01])), rolled, CLOSED,
               tolerance=0.015, max_steps=30, finishes=False)],
        [Stage("release", bar, rolled, OPEN, min_steps=4, max_steps=4),
         Stage("back off", _constant(goal + back), rolled, OPEN, tolerance=0.04, max_steps=20),
         Stage("up", _constant(goal + back + np.array([0.0, 0.0, 0.15])), rolled, OPEN,
               tolerance=0.05, max_steps=20)],
    )


def _light_switch(expert: KitchenExpert) -> tuple[list[Stage], list[Stage]]:
    """Come in beside the switch's lever, on its right, and push it left, gripper closed."""

    def lever() -> np.ndarray:  # the lever's tip
        return expert.site("light_site")

    forward = _constant(FORWARD)
    return (
        [Stage("before lever", lambda: lever() + np.array([0.07, -0.12, 0.0]), forward, CLOSED,
               tolerance=0.03),
         Stage("beside lever", lambda: lever() + np.array([0.06, -0.02, 0.0]), forward, CLOSED,
               tolerance=0.015, max_steps=30),
         Stage("push", lambda: lever() + np.array([-0.08, -0.02, 0.0]), forward, CLOSED,
               until=lambda: expert.done("light switch"), max_steps=40)],
        [Stage("back off", lambda: lever() + np.array([0.0, -0.12, 0.0]), forward, CLOSED,
               tolerance=0.04, max_steps=20)],
    )


def _slide_cabinet(expert: KitchenExpert) -> tuple[list[Stage], list[Stage]]:
    """Grasp the cabinet door's vertical handle low down and slide the door to the right."""

    def grasp() -> np.ndarray:  # the lower part of the handle: easier to reach than its middle
        return expert.site("slide_site") + np.array([0.0, 0.0, -0.08])

    forward = _constant(FORWARD)
    back = np.array([0.0, -0.12, 0.0])
    return (
        [Stage("before handle", lambda: grasp() + back, forward, OPEN, tolerance=0.03),
         Stage("at handle", grasp, forward, OPEN, tolerance=0.012, max_steps=30),
         Stage("close", grasp, forward, CLOSED, min_steps=4, max_steps=4),
         Stage("slide", lambda: grasp() + np.array([0.15, 0.0, 0.0]), forward, CLOSED,
               until=lambda: expert.done("slide cabinet"), max_steps=40)],
        [Stage("release", grasp, forward, OPEN, min_steps=3, max_steps=3),
         Stage("back off", lambda: grasp() + back, forward, OPEN, tolerance=0.04, max_steps=20)],
    )


_PLANS: dict[str, Callable[[KitchenExpert], tuple[list[Stage], list[Stage]]]] = {
    "microwave": _microwave,
    "kettle": _kettle,
    "light switch": _light_switch,
    "slide cabinet": _slide_cabinet,
}
