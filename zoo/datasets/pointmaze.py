"""PointMaze demonstrations from a scripted expert, stored as local Minari datasets.

The experts are :class:`hdt_agent.zoo.experts.pointmaze.MazeExpert` (breadth-first search over
the maze's cells, a PD controller toward the next cell's centre, Gaussian action noise, as
D4RL's maze2d planner did; noiseless, it solves PointMaze Medium every time, where random play
rarely does) and :class:`~hdt_agent.zoo.experts.pointmaze.WaypointPlanner`, D4RL maze2d's own
data planner. This module plays them into episodes.

Two kinds of data:

- goal-observed (:func:`expert_episodes`): Gymnasium-Robotics' PointMaze, the goal in the Dict
  observation, an episode per goal. Plain imitation solves it.
- D4RL maze2d (:func:`collect_d4rl_steps`), the paper's setting: one continuing run in which the
  expert drives to random targets one after another, the observation only position and
  velocity, and every reward computed against the one fixed evaluation target of
  :class:`hdt_agent.zoo.envs.PointMazeD4RL`, which is what D4RL's relabelling did. The data
  never aims at that target on purpose.
"""

from __future__ import annotations

import functools
import itertools
from collections.abc import Iterator

import gymnasium as gym
import gymnasium_robotics
import numpy as np
from hdt_agent.zoo.datasets.recipe import play_episodes, take_steps
from hdt_agent.zoo.envs import d4rl_env_id, maze2d_reward
from hdt_agent.zoo.experts.pointmaze import MazeExpert, WaypointPlanner
from hdt_agent.zoo.progress import progress
from minari.data_collector import EpisodeBuffer

__all__ = ["MAZE_ENV_IDS", "REFERENCE_SEED", "collect_d4rl_steps", "collect_expert_episodes",
           "collect_expert_steps", "expert_episodes", "make_env", "reference_distances",
           "reference_scores"]

gym.register_envs(gymnasium_robotics)

MAZE_ENV_IDS = {"umaze": "PointMaze_UMaze-v3", "medium": "PointMaze_Medium-v3",
                "large": "PointMaze_Large-v3"}


# Reference-score episodes reset with REFERENCE_SEED + k, whatever the dataset's seed: the scores
# describe the eval task, so every dataset of a maze shares them.
REFERENCE_SEED = 1_000_000


def make_env(maze: str = "umaze", reward_type: str = "sparse", **kwargs) -> gym.Env:
    """A goal-observed PointMaze env by short name (``umaze``, ``medium``, ``large``).

    :param maze: the maze's short name.
    :param reward_type: ``sparse`` or ``dense``.
    :param kwargs: passed to ``gym.make`` (e.g. ``continuing_task=False``).
    """
    if maze not in MAZE_ENV_IDS:
        raise ValueError(f"unknown maze {maze!r}; choose one of {sorted(MAZE_ENV_IDS)}")
    return gym.make(MAZE_ENV_IDS[maze], reward_type=reward_type, **kwargs)


def expert_episodes(env: gym.Env, noise: float = 0.0, seed: int = 0) -> Iterator[EpisodeBuffer]:
    """Expert episodes one after another, as Minari episode buffers (ids 0, 1, ...).

    :param env: the env to act in (its own termination / time limit end episodes).
    :param noise: action noise of the expert.
    :param seed: episode ``k`` resets with ``seed + k``; the noise generator is seeded once.
    """
    return play_episodes(env, MazeExpert(env, noise=noise, seed=seed), seed)


def collect_expert_episodes(
    env: gym.Env, n_episodes: int, noise: float = 0.0, seed: int = 0
) -> list[EpisodeBuffer]:
    """``n_episodes`` expert episodes (see :func:`expert_episodes`)."""
    return list(itertools.islice(expert_episodes(env, noise, seed), n_episodes))


def collect_expert_steps(
    env: gym.Env, n_steps: int, noise: float = 0.0, seed: int = 0
) -> list[EpisodeBuffer]:
    """Whole expert episodes until at least ``n_steps`` transitions, with a progress bar."""
    return take_steps(expert_episodes(env, noise, seed), n_steps)


def collect_d4rl_steps(env: gym.Env, n_steps: int, noise: float = 0.5,
                       seed: int = 0) -> list[EpisodeBuffer]:
    """D4RL maze2d-style data: one continuing run to random targets, cut into episodes.

    :class:`WaypointPlanner` drives to the centre of a random free cell (D4RL: a random empty
    cell, jittered by 0.1 and then rounded back to the cell by its planner); on arrival a new
    target is drawn and the point goes on from where it is, as D4RL's generator did. Actions get
    Gaussian noise and are clipped to [-1, 1]. An episode of the data ends at each arrival, or
    after the env's time limit without one (D4RL's timeouts); both are truncations, never
    terminations, since the task itself never ends. Rewards are the env's, i.e. against its
    fixed evaluation target, not the target the planner was driving to.

    :param env: a :class:`hdt_agent.zoo.envs.PointMazeD4RL` made with ``gym.make`` (its time
        limit sets the longest episode; the run itself ignores it).
    :param n_steps: transitions in total (the last episode is cut there).
    :param noise: the planner's Gaussian action noise (D4RL used 0.5).
    :param seed: seeds the one reset, the targets, the waypoints and the action noise.
    """
    base = env.unwrapped
    longest = env.spec.max_episode_steps if env.spec is not None else None
    rng = np.random.default_rng(seed)
    expert = MazeExpert(base)
    planner = WaypointPlanner(expert, rng)
    noise_rng = np.random.default_rng(seed + 1)
    cells = sorted(expert.free)
    obs, _ = base.reset(seed=seed)
    buffers: list[EpisodeBuffer] = []
    total = 0
    with progress(total=n_steps, desc="collecting", unit="step") as bar:
        while total < n_steps:
            planner.new_target(obs[:2], cells[rng.integers(len(cells))])
            observations, actions, rewards = [obs], [], []
            while True:
                action, reached = planner.act(obs[:2], obs[2:])
                if reached and actions:
                    break
                action = np.clip(action + noise_rng.normal(0.0, noise, 2), -1.0, 1.0)
                obs, reward, _, _, _ = base.step(action.astype(np.float32))
                observations.append(obs)
                actions.append(action.astype(np.float32))
                rewards.append(reward)
                if len(actions) == longest or total + len(actions) == n_steps:
                    break
            steps = len(actions)
            buffers.append(EpisodeBuffer(
                id=len(buffers),
                seed=seed if not buffers else None,  # only the first episode starts at a reset
                observations=np.stack(observations),
                actions=np.stack(actions),
                rewards=rewards,
                terminations=[False] * steps,
                truncations=[False] * (steps - 1) + [True],
                infos={},
            ))
            total += steps
            bar.update(steps)
    return buffers


def reference_distances(maze: str, policy: str, n_episodes: int = 100,
                        seed: int = REFERENCE_SEED) -> np.ndarray:
    """Distance to the target after every step of eval episodes of a reference policy.

    The eval env's dynamics and episodes do not depend on its reward type, so one set of
    rollouts gives both the sparse and the dense reference scores (and is cached per process).

    :param maze: ``umaze``, ``medium`` or ``large``.
    :param policy: ``random`` (uniform actions) or ``expert`` (the noiseless planner).
    :param n_episodes: episodes; episode ``k`` resets with ``seed + k``.
    :param seed: see ``n_episodes``; the random policy's generator is seeded with it too.
    :return: read-only ``(n_episodes, episode_length)`` float64 array.
    """
    return _reference_distances(maze, policy, n_episodes, seed)  # one cache key per rollout set


@functools.cache
def _reference_distances(maze: str, policy: str, n_episodes: int, seed: int) -> np.ndarray:
    if policy not in ("random", "expert"):
        raise ValueError(f"policy must be 'random' or 'expert', got {policy!r}")
    env = gym.make(d4rl_env_id(maze))
    target = env.unwrapped.target
    rng = np.random.default_rng(seed)
    if policy == "expert":
        act = MazeExpert(env)
    else:
        def act(_: np.ndarray) -> np.ndarray:
            return rng.uniform(-1.0, 1.0, 2).astype(np.float32)
    episodes = []
    for episode in range(n_episodes):
        obs, _ = env.reset(seed=seed + episode)
        distances, done = [], False
        while not done:
            obs, _, terminated, truncated, _ = env.step(act(obs))
            distances.append(np.linalg.norm(obs[:2] - target))
            done = terminated or truncated
        episodes.append(distances)
    env.close()
    result = np.array(episodes, dtype=np.float64)
    result.setflags(write=False)
    return result


def reference_scores(maze: str, reward_type: str, n_episodes: int = 100,
                     seed: int = REFERENCE_SEED) -> tuple[float, float]:
    """``(ref_min_score, ref_max_score)``: mean return of the random policy and of the noiseless
    expert on the eval env, over ``n_episodes`` episodes (see :func:`reference_distances`).

    :param maze: ``umaze``, ``medium`` or ``large``.
    :param reward_type: ``sparse`` or ``dense``.
    :param n_episodes: evaluation episodes per policy.
    :param seed: first reset seed.
    """
    return tuple(
        float(maze2d_reward(reference_distances(maze, policy, n_episodes, seed),
                            reward_type).sum(axis=1).mean())
        for policy in ("random", "expert"))
