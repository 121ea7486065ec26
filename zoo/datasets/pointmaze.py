"""PointMaze demonstrations from a scripted expert, stored as local Minari datasets.

The expert plans over maze cells with breadth-first search and steers the point mass to the
centre of the next cell (the goal itself in the last cell) with a PD controller,
``clip(10 * (waypoint - position) - velocity, -1, 1)``, plus Gaussian action noise, as D4RL's
maze2d planner did. Noiseless, it solves PointMaze Medium every time; random play rarely does.
"""

from __future__ import annotations

import itertools
from collections import deque
from collections.abc import Iterator

import gymnasium as gym
import gymnasium_robotics
import numpy as np
from minari.data_collector import EpisodeBuffer

__all__ = ["MAZE_ENV_IDS", "MazeExpert", "collect_expert_episodes", "collect_expert_steps",
           "expert_episodes", "make_env"]

gym.register_envs(gymnasium_robotics)

MAZE_ENV_IDS = {"umaze": "PointMaze_UMaze-v3", "medium": "PointMaze_Medium-v3",
                "large": "PointMaze_Large-v3"}


def make_env(maze: str = "umaze", reward_type: str = "sparse", **kwargs) -> gym.Env:
    """A PointMaze env by short name (``umaze``, ``medium``, ``large``)."""
    if maze not in MAZE_ENV_IDS:
        raise ValueError(f"unknown maze {maze!r}; choose one of {sorted(MAZE_ENV_IDS)}")
    return gym.make(MAZE_ENV_IDS[maze], reward_type=reward_type, **kwargs)


class MazeExpert:
    """BFS over free cells + PD controller toward the next cell's centre.

    :param env: a PointMaze env (any wrapper depth).
    :param noise: standard deviation of Gaussian noise added to each action before clipping.
    :param seed: seed of the noise generator.
    """

    def __init__(self, env: gym.Env, noise: float = 0.0, seed: int | None = None) -> None:
        self.maze = env.unwrapped.maze
        self.noise = noise
        self.rng = np.random.default_rng(seed)
        grid = self.maze.maze_map
        self.free = {(r, c) for r, row in enumerate(grid) for c, cell in enumerate(row)
                     if cell != 1}

    def _cell(self, xy: np.ndarray) -> tuple[int, int]:
        row, col = self.maze.cell_xy_to_rowcol(np.asarray(xy))
        return int(row), int(col)

    def _next_cell(self, start: tuple[int, int], goal: tuple[int, int]) -> tuple[int, int]:
        """The first cell after ``start`` on a shortest path to ``goal`` (``goal`` if there)."""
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

    def __call__(self, observation: dict) -> np.ndarray:
        """The expert's action for one PointMaze Dict observation."""
        position, velocity = observation["observation"][:2], observation["observation"][2:]
        goal = np.asarray(observation["desired_goal"])
        here, target = self._cell(position), self._cell(goal)
        waypoint = goal if here == target else self.maze.cell_rowcol_to_xy(
            np.array(self._next_cell(here, target)))
        action = 10.0 * (waypoint - position) - velocity
        if self.noise:
            action = action + self.rng.normal(0.0, self.noise, size=2)
        return np.clip(action, -1.0, 1.0).astype(np.float32)


def expert_episodes(env: gym.Env, noise: float = 0.0, seed: int = 0) -> Iterator[EpisodeBuffer]:
    """Expert episodes one after another, as Minari episode buffers (ids 0, 1, ...).

    :param env: the env to act in (its own termination / time limit end episodes).
    :param noise: action noise of the expert.
    :param seed: episode ``k`` resets with ``seed + k``; the noise generator is seeded once.
    """
    expert = MazeExpert(env, noise=noise, seed=seed)
    for index in itertools.count():
        obs, _ = env.reset(seed=seed + index)
        observations, actions, rewards, terminations, truncations = [obs], [], [], [], []
        done = False
        while not done:
            action = expert(obs)
            obs, reward, terminated, truncated, _ = env.step(action)
            observations.append(obs)
            actions.append(action)
            rewards.append(float(reward))
            terminations.append(bool(terminated))
            truncations.append(bool(truncated))
            done = terminated or truncated
        yield EpisodeBuffer(
            id=index,
            seed=seed + index,
            observations={k: np.stack([o[k] for o in observations]) for k in obs},
            actions=np.stack(actions),
            rewards=rewards,
            terminations=terminations,
            truncations=truncations,
            infos={},
        )


def collect_expert_episodes(
    env: gym.Env, n_episodes: int, noise: float = 0.0, seed: int = 0
) -> list[EpisodeBuffer]:
    """``n_episodes`` expert episodes (see :func:`expert_episodes`)."""
    return list(itertools.islice(expert_episodes(env, noise, seed), n_episodes))


def collect_expert_steps(
    env: gym.Env, n_steps: int, noise: float = 0.0, seed: int = 0
) -> list[EpisodeBuffer]:
    """Whole expert episodes until at least ``n_steps`` transitions, with a progress bar."""
    from tqdm.auto import tqdm

    buffers: list[EpisodeBuffer] = []
    total = 0
    with tqdm(total=n_steps, desc="collecting", unit="step") as bar:
        for episode in expert_episodes(env, noise, seed):
            buffers.append(episode)
            total += len(episode.rewards)
            bar.update(len(episode.rewards))
            if total >= n_steps:
                break
    return buffers
