"""PointMaze's scripted experts: breadth-first search over the maze's cells and a PD controller.

:class:`MazeExpert` plans over maze cells with breadth-first search and steers the point mass
to the centre of the next cell (the goal itself in the last cell) with a PD controller,
``clip(10 * (waypoint - position) - velocity, -1, 1)``, plus Gaussian action noise, as D4RL's
maze2d planner did. :class:`WaypointPlanner` is D4RL maze2d's own data planner on the same
search: jittered waypoints along the path, and its rules for when a waypoint or the target is
reached.
"""

from __future__ import annotations

import math
from collections import deque

import gymnasium as gym
import numpy as np

__all__ = ["MazeExpert", "WaypointPlanner"]


class MazeExpert:
    """BFS over free cells + PD controller toward the next cell's centre.

    :param env: a PointMaze or :class:`hdt_agent.zoo.envs.PointMazeD4RL` env (any wrapper depth).
    :param noise: standard deviation of Gaussian noise added to each action before clipping.
    :param seed: seed of the noise generator.
    :param goal: where to drive for 4-D (goal-less) observations; default the env's fixed
        ``target`` when it has one. Dict observations bring their own ``desired_goal``.
    """

    def __init__(self, env: gym.Env, noise: float = 0.0, seed: int | None = None,
                 goal: np.ndarray | None = None) -> None:
        self.maze = env.unwrapped.maze
        self.noise = noise
        self.rng = np.random.default_rng(seed)
        self.goal = goal if goal is not None else getattr(env.unwrapped, "target", None)
        grid = self.maze.maze_map
        self.free = {(r, c) for r, row in enumerate(grid) for c, cell in enumerate(row)
                     if cell != 1}
        self._centres = {cell: self.maze.cell_rowcol_to_xy(np.array(cell)) for cell in self.free}
        # (cell, goal cell) -> next cell; a maze has at most a few thousand such pairs.
        self._next: dict[tuple[tuple[int, int], tuple[int, int]], tuple[int, int]] = {}

    def _cell(self, xy: np.ndarray) -> tuple[int, int]:
        # Maze.cell_xy_to_rowcol's arithmetic on floats: this runs twice per step.
        scale = self.maze.maze_size_scaling
        return (math.floor((self.maze.y_map_center - float(xy[1])) / scale),
                math.floor((float(xy[0]) + self.maze.x_map_center) / scale))

    def _next_cell(self, start: tuple[int, int], goal: tuple[int, int]) -> tuple[int, int]:
        """The first cell after ``start`` on a shortest path to ``goal`` (``goal`` if there)."""
        key = (start, goal)
        if key not in self._next:
            self._next[key] = self._search(start, goal)
        return self._next[key]

    def _search(self, start: tuple[int, int], goal: tuple[int, int]) -> tuple[int, int]:
        parent = {start: None}
        queue = deque([start])
        while queue:
            cell = queue.popleft()
            if cell == goal:
                break
            r, c = cell
            for nxt in ((r + 1, c), (r - 1, c), (r, c + 1), (r, c - 1)):
                if nxt in self.free and nxt not in parent:
                    parent[nxt] = cell
                    queue.append(nxt)
        if goal not in parent:
            return goal
        cell = goal
        while parent[cell] is not None and parent[cell] != start:
            cell = parent[cell]
        return cell

    def __call__(self, observation: dict | np.ndarray) -> np.ndarray:
        """The expert's action for one PointMaze Dict observation or 4-D observation."""
        if isinstance(observation, dict):
            state, goal = observation["observation"], observation["desired_goal"]
        elif self.goal is None:
            raise ValueError("a 4-D observation has no goal: give MazeExpert a goal")
        else:
            state, goal = observation, self.goal
        return self.act(state[:2], state[2:], np.asarray(goal))

    def waypoint(self, position: np.ndarray, goal: np.ndarray) -> np.ndarray:
        """Where the expert steers from ``position``: the centre of the next cell on a shortest
        path to ``goal``, or ``goal`` itself once in its cell.

        :param position: the point's (x, y).
        :param goal: the (x, y) to reach.
        """
        here, target = self._cell(position), self._cell(goal)
        return goal if here == target else self._centres[self._next_cell(here, target)]

    def act(self, position: np.ndarray, velocity: np.ndarray, goal: np.ndarray) -> np.ndarray:
        """The expert's action at ``position`` / ``velocity`` when driving to ``goal``.

        :param position: the point's (x, y).
        :param velocity: its (vx, vy).
        :param goal: the (x, y) to reach.
        """
        action = 10.0 * (self.waypoint(position, goal) - position) - velocity
        if self.noise:
            action = action + self.rng.normal(0.0, self.noise, size=2)
        return np.minimum(np.maximum(action, -1.0), 1.0).astype(np.float32)


class WaypointPlanner:
    """D4RL maze2d's data planner (``d4rl/pointmaze/waypoint_controller.py``), on our maze.

    For a new target it lays waypoints along a shortest cell path: the centre of each cell after
    the start, shifted by up to 0.2 per axis (one corner's direction, as D4RL's ``- U(0, 1) *
    0.2``), and the target cell's centre exactly. It steers with the PD law ``10 * (waypoint -
    position) - velocity`` and moves on to the next waypoint only within ``solve_thresh`` of the
    current one while slow; the target counts as reached within ``solve_thresh`` of it at a
    displacement below ``vel_thresh`` per step (D4RL's test). With this simulator's step of
    0.01 s that displacement test allows speeds up to 10, so the point passes waypoints and
    reaches its targets at speed (about 3), as it would under D4RL's rules.

    :param expert: the maze's BFS (its cells and shortest paths).
    :param rng: draws the waypoint shifts.
    :param solve_thresh: arrival distance at waypoints and target (D4RL: 0.1).
    :param vel_thresh: largest displacement per step that counts as arrived (D4RL: 0.1).
    """

    def __init__(self, expert: MazeExpert, rng: np.random.Generator, solve_thresh: float = 0.1,
                 vel_thresh: float = 0.1) -> None:
        self.expert = expert
        self.rng = rng
        self.solve_thresh = solve_thresh
        self.vel_thresh = vel_thresh
        self.target = np.zeros(2)
        self.waypoints: list[np.ndarray] = []
        self._previous = np.zeros(2)

    def new_target(self, position: np.ndarray, target_cell: tuple[int, int]) -> None:
        """Plan from ``position`` to the centre of ``target_cell``."""
        expert = self.expert
        self.target = expert._centres[target_cell]
        cell, waypoints = expert._cell(position), []
        while cell != target_cell:
            cell = expert._next_cell(cell, target_cell)
            centre = expert._centres[cell]
            waypoints.append(centre if cell == target_cell
                             else centre + np.array([-1.0, 1.0]) * self.rng.uniform(0, 0.2, 2))
        self.waypoints = waypoints or [self.target]
        self._previous = position.copy()

    def act(self, position: np.ndarray, velocity: np.ndarray) -> tuple[np.ndarray, bool]:
        """The noiseless action and whether the target has been reached (then the action
        holds the point on the target)."""
        slow = np.linalg.norm(position - self._previous) < self.vel_thresh
        self._previous = position.copy()
        solved = np.linalg.norm(position - self.target) < self.solve_thresh and slow
        waypoint = self.target if solved else self.waypoints[0]
        if (not solved and len(self.waypoints) > 1
                and np.linalg.norm(position - waypoint) < self.solve_thresh and slow):
            self.waypoints.pop(0)
        action = 10.0 * (waypoint - position) - velocity
        return np.clip(action, -1.0, 1.0), solved
