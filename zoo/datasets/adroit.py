"""Adroit "human" datasets made here: 25 demonstrations of Door, Hammer, Pen and Relocate.

D4RL's ``*-human`` sets hold 25 people's demonstrations each, recorded in the gymnasium-robotics
envs ``AdroitHand{Door,Hammer,Pen,Relocate}-v1`` that Minari's ``D4RL/*/human-v2`` keep. The
files cannot be fetched here, so ``hdt/<task>/human-v0`` holds demonstrations of the same tasks
by the zoo's scripted demonstrators (:mod:`hdt_agent.zoo.experts`), played the way a person
drives a glove: :class:`HumanStyle` draws a pace per episode, stops now and then (the last
action repeated, the hand held still) and adds slowly varying noise, which the demonstrator
then corrects. Episode lengths vary around the paper's averages, as D4RL's do, and run past
the eval env's horizon on the slow tasks (the demonstration goes on holding the success until
its drawn length). Every demonstration succeeds: one whose success never came by its drawn
length is replaced by the next reset seed's, and the dataset's metadata counts them.

Layout as ``D4RL/*/human-v2``: the env's Box observation and action, its dense reward, no
terminations, the last step of each episode truncated; env spec and eval env spec are the
registered env with the eval horizon (200 steps; Pen 100, as D4RL's). ``ref_min_score`` is
the mean return of uniform random actions and ``ref_max_score`` the demonstrator's at its own
pace without noise, each over 100 eval episodes (Pen 20) reset with seeds ``REFERENCE_SEED + k``.

``python -m hdt_agent.zoo.datasets.adroit`` measures a demonstrator (``zoo/results/adroit``).
"""

from __future__ import annotations

import argparse
import importlib
import time
from collections.abc import Callable
from dataclasses import dataclass

import gymnasium as gym
import gymnasium_robotics
import minari
import numpy as np
from hdt_agent.zoo.datasets.recipe import AUTHOR, DatasetRecipe, make_command, record_command
from hdt_agent.zoo.progress import progress
from minari.data_collector import EpisodeBuffer

__all__ = ["ADROIT_DATASETS", "ADROIT_TASKS", "AdroitTask", "HumanStyle", "demonstrations",
           "eval_env", "make_expert", "reference_scores"]

gym.register_envs(gymnasium_robotics)

REFERENCE_EPISODES = 100
REFERENCE_SEED = 10_000  # reference episodes never reuse a demonstration's reset seed
DEMONSTRATIONS = 25  # D4RL's human sets


@dataclass(frozen=True)
class HumanStyle:
    """How the demonstrations vary, drawn afresh for each episode.

    :param speed: bounds of the demonstrator's pace (1: its own), which follows the episode's
        drawn length.
    :param noise: range of the action noise's standard deviation, per dimension.
    :param noise_steps: correlation time of the noise (steps): a drift the demonstrator
        notices and corrects, not a tremor that averages away.
    :param pause_rate: chance per step that a pause begins.
    :param pause_steps: range of a pause's length; the last action is repeated meanwhile.
    :param length: range of an episode's length, as a multiple of the task's average.
    :param hold: range of the steps an episode goes on after its success.
    """

    speed: tuple[float, float] = (0.3, 1.2)
    noise: tuple[float, float] = (0.02, 0.1)
    noise_steps: float = 10.0
    pause_rate: float = 1 / 60
    pause_steps: tuple[int, int] = (3, 15)
    length: tuple[float, float] = (0.6, 1.4)
    hold: tuple[int, int] = (10, 60)


@dataclass(frozen=True)
class AdroitTask:
    """One Adroit task.

    :param env_id: the gymnasium-robotics id.
    :param horizon: steps of an evaluation episode (D4RL's).
    :param expert: ``"module:Class"`` of its demonstrator under ``hdt_agent.zoo.experts``.
    :param mean_length: the paper's data, average demonstration length (its Table 3).
    :param success_step: the step of the demonstrator's first success at its own pace, on
        average (measured, ``zoo/results/adroit/``): what sets a demonstration's pace.
    :param style: how its demonstrations vary.
    :param reference_episodes: episodes the reference scores average over.
    """

    env_id: str
    horizon: int
    expert: str
    mean_length: int
    success_step: int
    style: HumanStyle = HumanStyle()
    reference_episodes: int = REFERENCE_EPISODES


ADROIT_TASKS = {
    # Under drifting noise above 0.05 Door's grasp of the lever and Hammer's of its handle
    # miss, and Relocate's ball creeps out of the hand (zoo/results/adroit/).
    "door": AdroitTask("AdroitHandDoor-v1", 200, "door:DoorExpert", 269, 110,
                       HumanStyle(noise=(0.01, 0.05))),
    "hammer": AdroitTask("AdroitHandHammer-v1", 200, "hammer:HammerExpert", 452, 165,
                         HumanStyle(noise=(0.01, 0.05))),
    # Pen's planner cannot turn the pen at a slow pace (zoo/results/adroit/README.md): its
    # demonstrations vary by noise and pauses, and hold the pose after success. It plans
    # slowly, so its reference scores average 20 episodes.
    "pen": AdroitTask("AdroitHandPen-v1", 100, "pen:PenExpert", 200, 25,
                      HumanStyle(speed=(0.9, 1.2)), reference_episodes=20),
    "relocate": AdroitTask("AdroitHandRelocate-v1", 200, "relocate:RelocateExpert", 398, 68,
                           HumanStyle(noise=(0.01, 0.05))),
}


def eval_env(task: str, max_episode_steps: int | None = None) -> gym.Env:
    """The env an agent of ``task`` is scored on: the registered env, D4RL's horizon (or
    ``max_episode_steps``)."""
    spec = ADROIT_TASKS[task]
    return gym.make(spec.env_id, max_episode_steps=max_episode_steps or spec.horizon)


def make_expert(task: str, env: gym.Env, speed: float = 1.0, seed: int | None = None):
    """``task``'s demonstrator acting in ``env`` (``reset()`` after each reset, then call it
    with observations for actions)."""
    module, name = ADROIT_TASKS[task].expert.split(":")
    expert_class = getattr(importlib.import_module(f"hdt_agent.zoo.experts.{module}"), name)
    return expert_class(env, speed=speed, seed=seed)


def _play(env: gym.Env, task: str, style: HumanStyle, length: int, index: int, reset_seed: int,
          rng: np.random.Generator) -> EpisodeBuffer | None:
    """Demonstration ``index``, of about ``length`` steps, or ``None`` when it never
    succeeded.

    The pace is chosen so that success comes ``hold`` steps before ``length`` (a person
    finishes near the end of a recording and holds it a moment); a slower episode runs on to
    ``hold`` steps past its success, up to twice ``length``.
    """
    spec = ADROIT_TASKS[task]
    hold = int(rng.integers(style.hold[0], style.hold[1] + 1))
    speed = float(np.clip(spec.success_step / max(length - hold, 1), *style.speed))
    expert = make_expert(task, env, speed=speed, seed=int(rng.integers(2**31)))
    obs, _ = env.reset(seed=reset_seed)
    expert.reset()
    noise_std = rng.uniform(*style.noise)
    keep = np.exp(-1.0 / style.noise_steps)  # an Ornstein-Uhlenbeck drift of std noise_std
    drift = np.zeros(env.action_space.shape)
    observations, actions, rewards = [obs], [], []
    success_step, pause, action = None, 0, None
    end = 2 * length  # until success; then its hold, and at least ``length`` in all
    while len(actions) < end:
        drift = keep * drift + np.sqrt(1 - keep**2) * rng.normal(0.0, noise_std, drift.shape)
        if pause == 0 and action is not None and rng.random() < style.pause_rate:
            pause = int(rng.integers(style.pause_steps[0], style.pause_steps[1] + 1))
        if pause > 0:
            pause -= 1
        else:
            action = np.clip(expert(obs) + drift, -1.0, 1.0).astype(np.float32)
        obs, reward, _, _, info = env.step(action)
        observations.append(obs)
        actions.append(action)
        rewards.append(float(reward))
        if success_step is None and info["success"]:
            success_step = len(actions)
            end = max(length, success_step + hold)
    if success_step is None:
        return None
    steps = len(actions)
    return EpisodeBuffer(id=index, seed=reset_seed, observations=np.stack(observations),
                         actions=np.stack(actions), rewards=rewards,
                         terminations=[False] * steps,
                         truncations=[False] * (steps - 1) + [True], infos={})


def demonstrations(task: str, steps: int, seed: int = 0, style: HumanStyle | None = None,
                   max_attempts: int = 100) -> tuple[list[EpisodeBuffer], int]:
    """Human-like demonstrations of ``task``, about ``steps`` transitions in all, and how many
    failed attempts were replaced.

    The number of demonstrations is ``steps`` over the paper's average length (25 at the
    default size); each one's length is drawn from ``style.length`` (times that average),
    and its pace follows, so that its success comes near its end.
    Attempt ``k`` resets with seed ``seed + k``.

    :param task: a key of :data:`ADROIT_TASKS`.
    :param steps: transitions in all, about.
    :param seed: seeds the resets, the lengths and the style's draws.
    :param style: how the demonstrations vary (default: the task's).
    :param max_attempts: attempts at one demonstration before giving up.
    :raises RuntimeError: if ``max_attempts`` attempts in a row never succeeded.
    """
    spec = ADROIT_TASKS[task]
    style = style or spec.style
    rng = np.random.default_rng(seed)
    count = max(1, round(steps / spec.mean_length))
    lengths = np.round(rng.uniform(*style.length, count) * steps / count).astype(int)
    longest = 2 * int(lengths.max()) + style.hold[1]
    env = gym.make(spec.env_id, max_episode_steps=longest)
    buffers, failed, attempt = [], 0, 0
    with progress(total=count, desc=f"{task} demonstrations", unit="episode") as bar:
        for length in lengths:
            tries = 0
            while (buffer := _play(env, task, style, max(int(length), 1), len(buffers),
                                   seed + attempt, rng)) is None:
                failed, attempt, tries = failed + 1, attempt + 1, tries + 1
                if tries == max_attempts:
                    raise RuntimeError(
                        f"no demonstration of {task} succeeded in {max_attempts} attempts "
                        f"(resets seeded up to {seed + attempt - 1}); the style asks too much "
                        "of the demonstrator")
            buffers.append(buffer)
            attempt += 1
            bar.update(1)
    env.close()
    return buffers, failed


def _returns(env: gym.Env, act: Callable[[np.ndarray], np.ndarray],
             on_reset: Callable[[], None] | None, episodes: int,
             seed: int) -> dict[str, np.ndarray]:
    """Over ``episodes`` episodes reset with seeds ``seed + k``: each one's ``return``,
    whether it succeeded at some step (``ever``) and at its last (``last``), and the step of
    its first success (``first``, NaN if none)."""
    returns, ever, last, first = [], [], [], []
    for k in range(episodes):
        obs, _ = env.reset(seed=seed + k)
        if on_reset is not None:
            on_reset()
        total, step, hit, done, info = 0.0, 0, np.nan, False, {"success": False}
        while not done:
            obs, reward, terminated, truncated, info = env.step(act(obs))
            total += float(reward)
            step += 1
            if info["success"] and np.isnan(hit):
                hit = step
            done = terminated or truncated
        returns.append(total)
        ever.append(not np.isnan(hit))
        last.append(bool(info["success"]))
        first.append(hit)
    return {"return": np.array(returns), "ever": np.array(ever), "last": np.array(last),
            "first": np.array(first)}


def _reference_episodes(task: str) -> int:
    """The task's ``reference_episodes``, at most :data:`REFERENCE_EPISODES`."""
    return min(ADROIT_TASKS[task].reference_episodes, REFERENCE_EPISODES)


def reference_scores(task: str, episodes: int | None = None) -> tuple[float, float]:
    """``(ref_min_score, ref_max_score)`` of ``task``: the mean return on :func:`eval_env` of
    uniform random actions and of the demonstrator at its own pace without noise, over
    ``episodes`` episodes (default: the task's ``reference_episodes``, at most
    :data:`REFERENCE_EPISODES`)."""
    episodes = episodes or _reference_episodes(task)
    env = eval_env(task)
    rng = np.random.default_rng(REFERENCE_SEED)
    shape = env.action_space.shape
    random = _returns(env, lambda _: rng.uniform(-1.0, 1.0, shape), None, episodes,
                      REFERENCE_SEED)
    expert = make_expert(task, env)
    demonstrator = _returns(env, expert, expert.reset, episodes, REFERENCE_SEED)
    env.close()
    return float(random["return"].mean()), float(demonstrator["return"].mean())


def _human_recipe(task: str) -> DatasetRecipe:
    spec = ADROIT_TASKS[task]

    def make(dataset_id: str, steps: int, seed: int) -> minari.MinariDataset:
        buffers, failed = demonstrations(task, steps, seed)
        episodes = _reference_episodes(task)
        ref_min, ref_max = reference_scores(task, episodes)
        env = eval_env(task)
        dataset = minari.create_dataset_from_buffers(
            dataset_id, buffers, env=env.spec, eval_env=env.spec,
            algorithm_name=(f"scripted demonstrator (zoo/experts/{spec.expert.split(':')[0]}"
                            ".py) played human-like: pace, pauses, drifting noise"),
            code_permalink="zoo/datasets/adroit.py", **AUTHOR,
            ref_min_score=ref_min, ref_max_score=ref_max,
            num_episodes_average_score=episodes,
            description=(
                f"{spec.env_id} demonstrations in D4RL/{task}/human-v2's layout, made "
                f"locally: {len(buffers)} successful demonstrations by the zoo's scripted "
                "demonstrator, lengths drawn around the paper's average "
                f"({spec.mean_length} steps), each at the pace that brings its success near "
                "its end, with pauses and slowly drifting action noise; "
                f"{failed} attempts that never succeeded were replaced by the next reset "
                "seed's. Dense reward of the env; no terminations, "
                "the last step truncated. ref_min_score: uniform random actions; "
                "ref_max_score: the demonstrator at its own pace without noise; each the mean "
                f"return of {episodes} eval episodes ({spec.horizon} steps, resets "
                f"seeded {REFERENCE_SEED} + k). Made by: {make_command(dataset_id, steps, seed)}."),
            data_format="hdf5",
        )
        dataset.storage.update_metadata({"zoo_failed_attempts": failed})
        return record_command(dataset, dataset_id, steps, seed)

    return DatasetRecipe(
        description=(f"Adroit {task}: {DEMONSTRATIONS} human-like demonstrations by a "
                     "scripted demonstrator (D4RL human's layout)"),
        default_steps=DEMONSTRATIONS * spec.mean_length, make=make)


ADROIT_DATASETS = {f"hdt/{task}/human-v0": _human_recipe(task) for task in ADROIT_TASKS}


def main(argv: list[str] | None = None) -> None:
    """Play seeded episodes of a demonstrator and print its success and return."""
    parser = argparse.ArgumentParser(prog="python -m hdt_agent.zoo.datasets.adroit",
                                     description=main.__doc__)
    parser.add_argument("task", choices=sorted(ADROIT_TASKS))
    parser.add_argument("--episodes", type=int, default=100)
    parser.add_argument("--speed", type=float, default=1.0, help="the demonstrator's pace")
    parser.add_argument("--noise", type=float, default=0.0, help="Gaussian action noise std")
    parser.add_argument("--max-steps", type=int, default=None,
                        help="episode length (default: the eval horizon)")
    parser.add_argument("--seed", type=int, default=0, help="episode k resets with seed + k")
    args = parser.parse_args(argv)
    env = eval_env(args.task, args.max_steps)
    expert = make_expert(args.task, env, speed=args.speed, seed=args.seed)
    rng = np.random.default_rng(args.seed)

    def act(obs: np.ndarray) -> np.ndarray:
        action = expert(obs)
        return action + rng.normal(0.0, args.noise, action.shape) if args.noise else action

    start = time.perf_counter()
    played = _returns(env, act, expert.reset, args.episodes, args.seed)
    wall = time.perf_counter() - start
    returns, first = played["return"], played["first"]
    print(f"{args.task}: {args.episodes} episodes of {env.spec.max_episode_steps} steps, "
          f"speed {args.speed}, noise {args.noise}, resets seeded {args.seed} + k")
    print(f"  success at some step {played['ever'].mean():.2f}, at the last step "
          f"{played['last'].mean():.2f}"
          + (f"; first at step {np.nanmean(first):.0f} on average" if played["ever"].any()
             else ""))
    print(f"  return {returns.mean():.1f} ± {returns.std():.1f}")
    print(f"  wall time {wall:.1f} s ({wall / args.episodes:.2f} s per episode)")


if __name__ == "__main__":
    main()
