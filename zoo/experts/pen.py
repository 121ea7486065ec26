"""An AdroitHandPen demonstrator: sampling-based model-predictive control on a copy of the sim.

:class:`PenExpert` turns the pen, which starts lying across the palm, to the random target
orientation of gymnasium-robotics' ``AdroitHandPen-v1`` with the wrist and fingers, and keeps it
there. No gait is scripted: in-hand rolling is all contacts, so every step the expert asks the
simulator what would happen ("predictive sampling", as in MuJoCo MPC):

1. Read the env's full physics state (``mujoco.mj_getState``; the env's state is never written)
   and the target's axis and position from its sites.
2. Draw :data:`SAMPLES` candidate action sequences over the next :data:`HORIZON` steps: the
   previous best plan shifted by one step, plus Gaussian perturbations of its
   :data:`KNOTS` knots (linear interpolation between them, so candidates are smooth in time).
3. Roll all of them out on a scratch ``MjData`` with ``mujoco.rollout`` on a cheaper copy of the
   model (one 10 ms step per env step instead of five 2 ms steps, no no-slip pass: the pen's
   predicted axis stays within ~3 degrees of the real sim's over 10 steps).
4. Score each by its predicted pen poses: minus the axis' dot product with the target axis, a
   steep penalty once the pen's centre drifts beyond :data:`DRIFT_FREE` of the target position,
   a bonus for every step inside the env's success test and a penalty outside the 0.075 m ball
   (the step rewards that the env pays), and a penalty for a pen near the table.
5. Send the first action of the best candidate and keep it as the next step's nominal plan.

Because it replans from the simulation every step, it recovers from action noise and from
pauses (repeated actions) by itself. ``speed`` limits how far each actuator target may move per
step (:data:`MAX_STEP` times ``speed``), in the rollouts as well as in the action sent.

It fails when the pen rolls off the fingers while being turned, or slides out of the success
ball after success (the planner's 0.2 s horizon sees the slip too late). Its success rates and
cost per step (``python -m hdt_agent.zoo.datasets.adroit pen``) are in
``zoo/results/adroit/README.md``.
"""

from __future__ import annotations

import copy

import gymnasium as gym
import gymnasium_robotics
import mujoco
import numpy as np
from mujoco import rollout

__all__ = ["PenExpert"]

gym.register_envs(gymnasium_robotics)

# Candidates per step. 24 found the reorientation in ~half the episodes and dropped the pen
# often; 64 succeeded in 8 of 8 trial episodes and held success to the end in 7.
SAMPLES = 64
# Planning horizon in env steps (0.2 s): long enough to see a pen starting to roll off.
HORIZON = 20
# Knots of the piecewise-linear action sequence over the horizon.
KNOTS = 4
# Standard deviation of the knot perturbations, in action units ([-1, 1]).
SIGMA = 0.3
# Planning model's time step (s): one step per env step; 5x cheaper than the env's 5 x 2 ms.
PLAN_DT = 0.01
# Pen-centre drift from the target position that costs nothing (m); the env's ball is 0.075.
DRIFT_FREE = 0.04
# Cost per metre of drift beyond DRIFT_FREE, against at most 2 of orientation per step.
DRIFT_WEIGHT = 30.0
# Per-step bonus inside the success region (and penalty outside the position ball): mirrors
# the env's +50 for success, scaled to the dot-product term. Without it the plans reoriented
# the pen but let it slide out of the ball afterwards (success held at the end in 2 of 8).
SUCCESS_WEIGHT = 3.0
# The planner's success region is a little tighter than the env's 0.075 m so it keeps margin.
SUCCESS_RADIUS = 0.06
OUTSIDE_RADIUS = 0.07
ORIENTATION_THRESHOLD = 0.95  # the env's dot-product test
# Pen centre below this height (m) means it has fallen out of the hand (palm at ~0.21).
FALLEN_HEIGHT = 0.15
FALLEN_PENALTY = 5.0
# Largest change of an action component per step at speed 1.0 (action units).
MAX_STEP = 0.3

_STATE = mujoco.mjtState.mjSTATE_FULLPHYSICS


def _axis_rotations(axis: np.ndarray, angles: np.ndarray) -> np.ndarray:
    """``(..., 3, 3)`` rotation matrices by ``angles`` about a unit ``axis``."""
    c, s = np.cos(angles), np.sin(angles)
    x, y, z = axis
    k = 1.0 - c
    return np.stack([np.stack([c + x * x * k, x * y * k - z * s, x * z * k + y * s], -1),
                     np.stack([y * x * k + z * s, c + y * y * k, y * z * k - x * s], -1),
                     np.stack([z * x * k - y * s, z * y * k + x * s, c + z * z * k], -1)], -2)


class PenExpert:
    """Predictive-sampling controller for ``AdroitHandPen-v1`` (see the module docstring):
    each step, sample action sequences around the last plan, roll them out on a copy of the
    sim, send the first action of the best.

    Stateful: call :meth:`reset` after each ``env.reset``.

    :param env: an ``AdroitHandPen-v1`` env (any wrapper depth).
    :param speed: scales the largest per-step change of the actuator targets (1.0 = normal).
    :param seed: seed of the candidate sampler.
    """

    def __init__(self, env: gym.Env, speed: float = 1.0, seed: int | None = None) -> None:
        base = env.unwrapped
        self._env = base
        self.model, self.data = base.model, base.data
        self.speed = speed
        self._rng = np.random.default_rng(seed)
        # The planning model: the env's model, coarser in time and without the no-slip pass.
        self._plan_model = copy.deepcopy(self.model)
        self._plan_model.opt.timestep = PLAN_DT
        self._plan_model.opt.noslip_iterations = 0
        self._scratch = mujoco.MjData(self._plan_model)
        self._state = np.zeros(mujoco.mj_stateSize(self.model, _STATE))
        self._act_mean = np.asarray(base.act_mean, dtype=float)
        self._act_rng = np.asarray(base.act_rng, dtype=float)
        # The pen is a body with three slides then three hinges about its own axes; its pose
        # follows from those six joints (MuJoCo composes a body's joints in order).
        pen = base.obj_body_id
        rest = np.zeros(9)
        mujoco.mju_quat2Mat(rest, self.model.body_quat[pen])
        self._pen_rest = rest.reshape(3, 3)
        self._pen_origin = self.model.body_pos[pen].copy()
        joints = [self.model.joint(name) for name in
                  ("OBJTx", "OBJTy", "OBJTz", "OBJRx", "OBJRy", "OBJRz")]
        first = int(joints[0].qposadr[0])
        if [int(j.qposadr[0]) for j in joints] != list(range(first, first + 6)):
            raise ValueError("expected the pen's six joints to be consecutive in qpos")
        self._pen_qpos = slice(1 + first, 1 + first + 6)  # in the state vector: time, qpos...
        self._hinge_axes = [self.model.jnt_axis[j.id].copy() for j in joints[3:]]
        self._target = base.target_obj_body_id
        # Weights of the knots at each step of the horizon (linear interpolation).
        times = np.linspace(0, HORIZON - 1, KNOTS)
        self._blend = np.stack([np.interp(np.arange(HORIZON), times, np.eye(KNOTS)[k])
                                for k in range(KNOTS)], axis=1)
        self._knot_times = times
        self.reset()

    def reset(self) -> None:
        """Start over: the env re-drew the target (copied into the planning model) and the
        nominal plan goes back to the open hand."""
        self._plan_model.body_quat[self._target] = self.model.body_quat[self._target]
        self._nominal = np.zeros((KNOTS, self.model.nu))

    def _pen_poses(self, qpos: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Pen centre positions and unit axes for ``(..., 6)`` pen joint values."""
        rotation = self._pen_rest
        for axis, k in zip(self._hinge_axes, range(3, 6), strict=True):
            rotation = rotation @ _axis_rotations(axis, qpos[..., k])
        return self._pen_origin + qpos[..., :3] @ self._pen_rest.T, rotation[..., :, 2]

    def _rate_limited(self, actions: np.ndarray) -> np.ndarray:
        """``actions`` ``(n, HORIZON, nu)`` with each step's change from the previous one
        (from the action now applied, for the first) clipped to ``MAX_STEP * speed``."""
        limit = MAX_STEP * self.speed
        previous = np.broadcast_to((self.data.ctrl - self._act_mean) / self._act_rng,
                                   actions[:, 0].shape)
        out = np.empty_like(actions)
        for t in range(actions.shape[1]):
            previous = out[:, t] = previous + np.clip(actions[:, t] - previous, -limit, limit)
        return out

    def __call__(self, observation: np.ndarray) -> np.ndarray:
        """The action for the current sim state (``observation`` is not needed: the expert
        reads the simulation)."""
        base, data = self._env, self.data
        goal_axis = data.site_xpos[base.tar_t_site_id] - data.site_xpos[base.tar_b_site_id]
        goal_axis = goal_axis / np.linalg.norm(goal_axis)
        goal_position = data.site_xpos[base.eps_ball_site_id].copy()
        mujoco.mj_getState(self.model, data, self._state, _STATE)

        noise = self._rng.normal(0.0, SIGMA, (SAMPLES, KNOTS, self.model.nu))
        noise[0] = 0.0  # the nominal plan itself is always a candidate
        knots = np.clip(self._nominal + noise, -1.0, 1.0)
        actions = self._rate_limited(np.einsum("tk,nkj->ntj", self._blend, knots))
        states, _ = rollout.rollout(self._plan_model, self._scratch, self._state,
                                    self._act_mean + actions * self._act_rng,
                                    initial_warmstart=data.qacc_warmstart)
        position, axis = self._pen_poses(states[..., self._pen_qpos])
        drift = np.linalg.norm(position - goal_position, axis=-1)
        similarity = axis @ goal_axis
        cost = (-similarity + DRIFT_WEIGHT * np.maximum(drift - DRIFT_FREE, 0.0)
                + FALLEN_PENALTY * (position[..., 2] < FALLEN_HEIGHT)
                - SUCCESS_WEIGHT * ((drift < SUCCESS_RADIUS)
                                    & (similarity > ORIENTATION_THRESHOLD))
                + SUCCESS_WEIGHT * (drift > OUTSIDE_RADIUS))
        best = int(np.argmin(cost.sum(axis=1)))
        plan = actions[best]
        # Next step's nominal: this plan one step further on (its last step held).
        steps = np.arange(HORIZON)
        self._nominal = np.stack([np.interp(self._knot_times + 1, steps, plan[:, j])
                                  for j in range(self.model.nu)], axis=1)
        return plan[0].astype(np.float32)
