"""Gymnasium envs the zoo registers on import, and a fix that lets FrankaKitchen-v1 run.

**Maze2D, as D4RL evaluates it.** :class:`PointMazeD4RL` is Gymnasium-Robotics' PointMaze with
D4RL's maze2d task: the observation is only the point's position and velocity (4-D, no goal),
the target is one fixed cell per maze (D4RL's ``G`` cell), the task never terminates and the
time limit is D4RL's (300 / 600 / 800 steps for UMaze / Medium / Large). Reward: sparse 1 within
0.5 of the target, else 0; dense ``exp(-distance)``. Registered ids::

    hdt/PointMazeD4RL_UMaze-v0   hdt/PointMazeD4RL_UMazeDense-v0
    hdt/PointMazeD4RL_Medium-v0  hdt/PointMazeD4RL_MediumDense-v0
    hdt/PointMazeD4RL_Large-v0   hdt/PointMazeD4RL_LargeDense-v0

Their entry point is the string ``"hdt_agent.zoo.envs:PointMazeD4RL"``, so the EnvSpec that
Minari stores in a dataset rebuilds the env in a fresh process (``gym.make`` imports this module).

**FrankaKitchen-v1 on new mujoco.** See :func:`patch_gymnasium_robotics_joint_types`.

**No maze files left in the temp folder.** See :func:`remove_maze_xml_files`.
"""

from __future__ import annotations

import functools
import math
from pathlib import Path
from typing import Any

import gymnasium as gym
import mujoco
import numpy as np
from gymnasium import spaces
from gymnasium_robotics.envs.maze import maps
from gymnasium_robotics.envs.maze.point_maze import PointMazeEnv
from gymnasium_robotics.utils import mujoco_utils

__all__ = ["MAZE2D", "PointMazeD4RL", "d4rl_env_id", "maze2d_reward",
           "patch_gymnasium_robotics_joint_types", "remove_maze_xml_files", "SUCCESS_RADIUS"]

# maze name -> (id stem, layout, D4RL's target cell (row, col), D4RL's episode length)
MAZE2D: dict[str, tuple[str, list, tuple[int, int], int]] = {
    "umaze": ("UMaze", maps.U_MAZE, (1, 1), 300),
    "medium": ("Medium", maps.MEDIUM_MAZE, (6, 6), 600),
    "large": ("Large", maps.LARGE_MAZE, (7, 9), 800),
}
SUCCESS_RADIUS = 0.5  # D4RL maze2d: sparse reward 1 within this distance of the target


def d4rl_env_id(maze: str, reward_type: str = "sparse") -> str:
    """The registered id of the Maze2D eval env, e.g. ``hdt/PointMazeD4RL_MediumDense-v0``.

    :param maze: ``umaze``, ``medium`` or ``large``.
    :param reward_type: ``sparse`` or ``dense``.
    """
    if maze not in MAZE2D:
        raise ValueError(f"unknown maze {maze!r}; choose one of {sorted(MAZE2D)}")
    if reward_type not in ("sparse", "dense"):
        raise ValueError(f"reward_type must be 'sparse' or 'dense', got {reward_type!r}")
    return f"hdt/PointMazeD4RL_{MAZE2D[maze][0]}{'Dense' if reward_type == 'dense' else ''}-v0"


def maze2d_reward(distance: np.ndarray | float, reward_type: str) -> np.ndarray:
    """D4RL maze2d's reward for a distance to the target (any shape).

    :param distance: Euclidean distance(s) from the point to the target.
    :param reward_type: ``sparse`` (1 within :data:`SUCCESS_RADIUS`, else 0) or ``dense``
        (``exp(-distance)``).
    """
    distance = np.asarray(distance, dtype=np.float64)
    if reward_type == "dense":
        return np.exp(-distance)
    return (distance <= SUCCESS_RADIUS).astype(np.float64)


class PointMazeD4RL(gym.Env):
    """PointMaze with D4RL maze2d's evaluation task: 4-D observation, one fixed target.

    Resets follow D4RL's ``reset_model`` (``d4rl/pointmaze/maze_model.py``): a random free cell,
    the target's own cell included, its centre plus uniform noise of up to 0.1 per axis, and a
    velocity drawn from N(0, 0.1). The episode never terminates; the registered time limit ends
    it.
    ``info["success"]`` says whether the point is within :data:`SUCCESS_RADIUS` of the target.

    :param maze: ``umaze``, ``medium`` or ``large``.
    :param reward_type: ``sparse`` or ``dense``.
    :param render_mode: as for PointMaze (``human``, ``rgb_array``, ``depth_array``).
    """

    metadata = PointMazeEnv.metadata

    def __init__(self, maze: str = "umaze", reward_type: str = "sparse",
                 render_mode: str | None = None) -> None:
        d4rl_env_id(maze, reward_type)  # validates both names
        _, layout, target_cell, _ = MAZE2D[maze]
        self.maze_name = maze
        self.reward_type = reward_type
        self.render_mode = render_mode
        # continuing_task and no target resampling: this class decides rewards and episode ends.
        self.maze_env = PointMazeEnv(maze_map=layout, render_mode=render_mode,
                                     reward_type=reward_type, continuing_task=True,
                                     reset_target=False)
        self.maze = self.maze_env.maze
        self.target_cell = np.array(target_cell)
        self.target = self.maze.cell_rowcol_to_xy(self.target_cell)
        self.free_cells = [np.array((r, c)) for r, row in enumerate(layout)
                           for c, cell in enumerate(row) if cell != 1]
        self.observation_space = spaces.Box(-np.inf, np.inf, shape=(4,), dtype=np.float64)
        self.action_space = self.maze_env.action_space

    def reset(self, *, seed: int | None = None,
              options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict]:
        """Start near the centre of a random free cell (or of ``options["reset_cell"]``), at a
        small random velocity, as D4RL's maze2d; the target stays fixed."""
        super().reset(seed=seed)
        reset_cell = (options or {}).get("reset_cell")
        if reset_cell is None:
            reset_cell = self.free_cells[self.np_random.integers(len(self.free_cells))]
        self.maze_env.reset(
            seed=seed, options={"goal_cell": self.target_cell, "reset_cell": reset_cell})
        # PointMaze jitters its goal; D4RL's evaluation target is the cell centre exactly.
        self.maze_env.goal = self.target.copy()
        self.maze_env.update_target_site_pos()
        point = self.maze_env.point_env
        position = self.maze.cell_rowcol_to_xy(np.asarray(reset_cell))
        point.set_state(position + self.np_random.uniform(-0.1, 0.1, 2),
                        self.np_random.normal(0.0, 0.1, 2))
        obs, _ = point._get_obs()
        return obs, {"success": self._distance(obs) <= SUCCESS_RADIUS}

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict]:
        """Move the point; reward against the fixed target; never terminates."""
        # The bare point-mass env skips PointMaze's Dict observation and goal bookkeeping.
        obs, _, _, _, _ = self.maze_env.point_env.step(action)
        distance = self._distance(obs)
        reward = float(maze2d_reward(distance, self.reward_type))
        return obs, reward, False, False, {"success": distance <= SUCCESS_RADIUS}

    def _distance(self, observation: np.ndarray) -> float:
        return math.hypot(observation[0] - self.target[0], observation[1] - self.target[1])

    def render(self) -> np.ndarray | None:
        """Render through PointMaze (the target is drawn at the fixed goal)."""
        return self.maze_env.render()

    def close(self) -> None:
        """Close the underlying PointMaze env."""
        self.maze_env.close()


def _register_maze2d() -> None:
    for maze, (_, _, _, episode_steps) in MAZE2D.items():
        for reward_type in ("sparse", "dense"):
            env_id = d4rl_env_id(maze, reward_type)
            if env_id not in gym.registry:
                gym.register(env_id, entry_point="hdt_agent.zoo.envs:PointMazeD4RL",
                             max_episode_steps=episode_steps,
                             kwargs={"maze": maze, "reward_type": reward_type})


# ---------------------------------------------------------------------------- FrankaKitchen fix
#
# Cause: gymnasium-robotics' joint helpers (`gymnasium_robotics.utils.mujoco_utils`:
# get_joint_qpos / get_joint_qvel / set_joint_qpos / set_joint_qvel) read `model.jnt_type[id]`,
# a numpy int32, and end with `assert joint_type in (mujoco.mjtJoint.mjJNT_HINGE,
# mujoco.mjtJoint.mjJNT_SLIDE)`. `x in (a, b)` evaluates `a == x`, and the enum types of newer
# mujoco bindings compare equal only to Python ints and to themselves, so
# `mjJNT_HINGE == np.int32(3)` is False and the assertion fails for every hinge joint: making
# FrankaKitchen-v1 fails in `robot_get_obs`. (The `joint_type == mjJNT_FREE` tests before it
# still work, because numpy's own `==` runs first there.) The fix converts the joint type to a
# Python int before comparing, replacing the four helpers in their module so that every caller
# (`robot_get_obs` looks them up there at call time) gets them.

_JOINT_WIDTHS = {  # joint type -> (qpos entries, qvel entries)
    int(mujoco.mjtJoint.mjJNT_FREE): (7, 6),
    int(mujoco.mjtJoint.mjJNT_BALL): (4, 3),
    int(mujoco.mjtJoint.mjJNT_SLIDE): (1, 1),
    int(mujoco.mjtJoint.mjJNT_HINGE): (1, 1),
}


def _joint_slice(model: mujoco.MjModel, name: str, velocity: bool) -> slice:
    joint_id = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name)
    assert joint_id != -1, f"Joint with name '{name}' is not part of the model!"
    width = _JOINT_WIDTHS[int(model.jnt_type[joint_id])][int(velocity)]
    start = int((model.jnt_dofadr if velocity else model.jnt_qposadr)[joint_id])
    return slice(start, start + width)


def _get_joint_qpos(model, data, name):
    return data.qpos[_joint_slice(model, name, velocity=False)].copy()


def _get_joint_qvel(model, data, name):
    return data.qvel[_joint_slice(model, name, velocity=True)].copy()


def _set_joint_qpos(model, data, name, value):
    data.qpos[_joint_slice(model, name, velocity=False)] = value


def _set_joint_qvel(model, data, name, value):
    data.qvel[_joint_slice(model, name, velocity=True)] = value


def patch_gymnasium_robotics_joint_types() -> bool:
    """Make gymnasium-robotics' joint helpers work with mujoco's int-only enum comparison.

    Applied when ``zoo`` is imported, and only where the bindings need it (so an older mujoco, or
    a gymnasium-robotics that fixed the comparison, is left alone). It makes ``FrankaKitchen-v1``
    (and so ``D4RL/kitchen/*`` datasets' ``recover_environment``) work without pinning mujoco.

    :return: whether the helpers were replaced.
    """
    hinge = mujoco.mjtJoint.mjJNT_HINGE
    if hinge == np.int32(int(hinge)):
        return False
    mujoco_utils.get_joint_qpos = _get_joint_qpos
    mujoco_utils.get_joint_qvel = _get_joint_qvel
    mujoco_utils.set_joint_qpos = _set_joint_qpos
    mujoco_utils.set_joint_qvel = _set_joint_qvel
    return True


# ---------------------------------------------------------------------------- maze XML files
#
# gymnasium-robotics' maze envs write their MJCF model, the maze's walls added to the agent's
# XML, to `<temp root>/ant_maze<time>.xml` (`envs/maze/maze_v4.py`, `Maze.make_maze`, PointMaze
# too) and never remove it: the zoo makes one env per evaluation episode, so a grid left
# hundreds in /tmp. MuJoCo has read the file once the env's __init__ returns.


def remove_maze_xml_files() -> bool:
    """Make every ``PointMazeEnv`` remove its temporary MJCF file once it is built (applied when
    ``zoo`` is imported; :class:`PointMazeD4RL`, the goal-observed PointMaze ids and the envs
    Minari recovers for the zoo's datasets all build one).

    :return: whether ``PointMazeEnv.__init__`` was wrapped now (``False``: it already was).
    """
    build = PointMazeEnv.__init__
    if getattr(build, "removes_xml_file", False):
        return False

    @functools.wraps(build)
    def __init__(self: PointMazeEnv, *args: Any, **kwargs: Any) -> None:
        build(self, *args, **kwargs)
        Path(self.tmp_xml_file_path).unlink(missing_ok=True)

    __init__.removes_xml_file = True
    PointMazeEnv.__init__ = __init__
    return True


_register_maze2d()
patch_gymnasium_robotics_joint_types()
remove_maze_xml_files()
