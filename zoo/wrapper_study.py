"""Do HDT's sub-goals help an online learner? PPO and SAC + HER on a dataset's eval env, raw
and wrapped.

``python -m hdt_agent.zoo wrapper-study --dataset pointmaze-medium --high-levels hdt --seeds 0 1
2 --out zoo/results/wrapper/medium`` trains PPO, same seed and budget, under these conditions:

- ``raw``: the dataset's eval env as it is (``recover_environment(eval_env=True)``);
- ``ALGO``: the sub-goal of ALGO's trained high level in the observation
  (:class:`~hdt_agent.wrappers.SubGoalVecEnvWrapper`, ``"dict"`` mode);
- ``ALGO + bonus``: the same, and the sub-goal reaching bonus in the reward;
- ``untrained + bonus``: the first ALGO's network before any training, so that a gain which
  is not there without training is the learned sub-goals', not the extra input's.

With ``--goal-conditions``, SAC with SB3's ``HerReplayBuffer`` (SB3's defaults, HER's 4
``future`` goals) learns to reach goals in three more:

- ``SAC + HER: real goal``: the task's own goal (a goal env's ``desired_goal``; for a Box env
  with a fixed ``target``, such as D4RL's maze2d, the wrapper's goal mode with that target in
  ``--distance-dims`` as the only sub-goal);
- ``SAC + HER: ALGO``: ALGO's sub-goals as the goal (the wrapper's ``"goal"`` mode, reached
  within ``--bonus-threshold`` in ``--distance-dims``), so the learner only has to reach the
  next waypoint;
- ``SAC + HER: untrained``: the same with the first ALGO's untrained network.

Every condition is scored on the real task (Monitor sits inside the wrappers).

Each ALGO is a zoo algorithm; its agent is the benchmark's run of it (seed ``--agent-seed``)
under ``--agents-root``, trained there by :func:`~hdt_agent.zoo.runs.train_run` unless
it has finished already. Every PPO is evaluated every ``--eval-freq`` env steps on the unshaped
env (Monitor sits inside the wrapper, so the bonus never counts) and writes
``OUT/CONDITION/seedN.json``; finished ones are skipped, so a rerun resumes and two processes
with different ``--seeds`` share the work. Every call then rewrites ``OUT/RESULTS.md`` and
``OUT/wrapper.png`` from all the runs in OUT.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import re
import shlex
import sys
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
from gymnasium import spaces
from hdt_agent.wrappers import SubGoalVecEnvWrapper
from hdt_agent.wrappers.goal import ENV_REWARD_KEY
from hdt_agent.zoo.datasets import load_dataset, resolve_dataset_id
from hdt_agent.zoo.identity import RunSpec, run_identity
from hdt_agent.zoo.records import dataset_facts
from hdt_agent.zoo.runs import run_dir, train_run
from hdt_agent.zoo.variants import ALGOS
from stable_baselines3 import PPO, SAC, HerReplayBuffer
from stable_baselines3.common.callbacks import EvalCallback
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.logger import Logger
from stable_baselines3.common.vec_env import VecEnv

from hdt_agent import HDTAgent
from hdt_agent.returns import RewardMemory

__all__ = ["main", "build_parser", "conditions", "run_condition", "study_command",
           "waypoint_statistics", "write_summary"]

EVAL_SEED_OFFSET = 10_000  # evaluation episodes never reuse a training reset seed
UNTRAINED = "untrained + bonus"
GOAL = "SAC + HER: "  # the prefix of the goal-reaching conditions
REAL_GOAL = f"{GOAL}real goal"
UNTRAINED_GOAL = f"{GOAL}untrained"


def build_parser() -> argparse.ArgumentParser:
    """The command's arguments (``python -m hdt_agent.zoo.wrapper_study --help``)."""
    parser = argparse.ArgumentParser(prog="python -m hdt_agent.zoo.wrapper_study",
                                     description=__doc__.splitlines()[0])
    parser.add_argument("--dataset", default="pointmaze-medium",
                        help="a zoo dataset id or alias: its eval env is the task")
    parser.add_argument("--high-levels", nargs="+", default=["hdt"], metavar="ALGO",
                        help="zoo HDT algorithms whose trained high levels give the sub-goals")
    parser.add_argument("--agents-root", default="logs/wrapper-agents",
                        help="benchmark root holding (or receiving) the HDT runs")
    parser.add_argument("--agent-seed", type=int, default=0, help="seed of the HDT runs")
    parser.add_argument("--no-untrained", action="store_true",
                        help="skip the untrained high level's conditions")
    parser.add_argument("--no-bonus", action="store_true",
                        help="skip the reaching bonus's PPO conditions (ALGO + bonus, "
                             "untrained + bonus)")
    parser.add_argument("--only", nargs="+", default=None, metavar="CONDITION",
                        help="run and tabulate only these of the conditions (names as in the "
                             "table, e.g. 'SAC + HER: hdt')")
    parser.add_argument("--goal-conditions", action="store_true",
                        help="add SAC + HER on the real goal and on the sub-goals as goals")
    parser.add_argument("--seeds", type=int, nargs="+", default=[0], help="PPO seeds")
    parser.add_argument("--timesteps", type=int, default=300_000,
                        help="PPO env steps per run (the fixed budget)")
    parser.add_argument("--eval-freq", type=int, default=25_000,
                        help="evaluate every this many env steps")
    parser.add_argument("--eval-episodes", type=int, default=16,
                        help="deterministic evaluation episodes per evaluation")
    parser.add_argument("--n-envs", type=int, default=8, help="parallel envs for PPO")
    parser.add_argument("--bonus-scale", type=float, default=0.1,
                        help="the bonus per step near the sub-goal (the goal pays 1 per step)")
    parser.add_argument("--bonus-threshold", type=float, default=0.5,
                        help="distance to the sub-goal that counts as reached")
    parser.add_argument("--distance-dims", type=int, nargs="+", default=None,
                        help="observation entries the bonus's distance compares (PointMaze: "
                             "0 1, the position; default: all)")
    parser.add_argument("--waypoints", type=int, default=0, metavar="EPISODES",
                        help="also play the first high level's agent in the goal-mode env for "
                             "this many episodes: how far its waypoints lie, how often they "
                             "are reached (OUT/waypoints.json)")
    parser.add_argument("--out", default="logs/wrapper-study", help="results folder")
    return parser


def _slug(condition: str) -> str:
    """A folder name for a condition: ``hdt + bonus`` becomes ``hdt-bonus``."""
    return re.sub(r"[^A-Za-z0-9_.-]+", "-", condition).strip("-")


def conditions(args: argparse.Namespace) -> list[str]:
    """The study's condition names, in the order they run and plot."""
    names = ["raw"]
    for algo in args.high_levels:
        names += [algo] if args.no_bonus else [algo, f"{algo} + bonus"]
    if not (args.no_untrained or args.no_bonus):
        names.append(UNTRAINED)
    if args.goal_conditions:
        names += [REAL_GOAL, *(f"{GOAL}{algo}" for algo in args.high_levels)]
        if not args.no_untrained:
            names.append(UNTRAINED_GOAL)
    if args.only is not None:
        unknown = sorted(set(args.only) - set(names))
        if unknown:
            raise ValueError(f"--only names conditions this study does not have: {unknown}; "
                             f"it has {names}")
        names = [name for name in names if name in args.only]
    return names


def _high_level(condition: str, args: argparse.Namespace, dataset: Any) -> HDTAgent | None:
    """The HDT agent whose high level a condition's wrapper uses (``None``: the raw env, or
    the real goal)."""
    if condition in ("raw", REAL_GOAL):
        return None
    untrained = condition in (UNTRAINED, UNTRAINED_GOAL)
    algo = args.high_levels[0] if untrained else condition.removeprefix(GOAL).removesuffix(
        " + bonus")
    if algo not in ALGOS or ALGOS[algo].agent_class is not HDTAgent:
        raise ValueError(f"--high-levels takes HDT algorithms of the zoo, not {algo!r}")
    spec = RunSpec(algo, args.dataset, seed=args.agent_seed)
    if untrained:
        return HDTAgent(dataset, seed=args.agent_seed,
                        **run_identity(spec, dataset)["hyperparameters"])
    train_run(spec, root=args.agents_root)
    folder = run_dir(args.agents_root, algo, args.dataset, args.agent_seed)
    return HDTAgent.load(folder / "final_model.zip", dataset=dataset, device="cpu")


def _envs(dataset: Any, agent: HDTAgent | None, bonus_scale: float,
          args: argparse.Namespace, n_envs: int, seed: int, goal: bool = False) -> VecEnv:
    """``n_envs`` Monitor-ed eval envs, wrapped with ``agent``'s high level unless ``None``;
    with ``goal``, its sub-goals as the goal (``agent`` ``None``: the real goal)."""
    venv = _monitored_envs(dataset, n_envs, seed)
    if goal:
        if agent is None:
            space = venv.observation_space
            if isinstance(space, spaces.Dict) and "desired_goal" in space.spaces:
                return venv  # a goal env's own goal
            return SubGoalVecEnvWrapper(venv, _target(venv, args.distance_dims), mode="goal",
                                        bonus_threshold=args.bonus_threshold,
                                        distance_indices=args.distance_dims)
        return SubGoalVecEnvWrapper(venv, agent, mode="goal",
                                    bonus_threshold=args.bonus_threshold,
                                    distance_indices=args.distance_dims)
    if agent is None:
        return venv
    return SubGoalVecEnvWrapper(venv, agent, bonus_scale=bonus_scale,
                                bonus_threshold=args.bonus_threshold,
                                distance_indices=args.distance_dims)


def _monitored_envs(dataset: Any, n_envs: int, seed: int) -> VecEnv:
    """``n_envs`` Monitor-ed copies of the dataset's eval env."""
    return make_vec_env(lambda: dataset.recover_environment(eval_env=True), n_envs=n_envs,
                        seed=seed)


def _target(venv: VecEnv, dims: list[int] | None) -> Any:
    """A high level whose only sub-goal is the env's fixed ``target`` (D4RL maze2d's), in the
    observation entries ``dims``: the real goal of a Box env, for goal mode."""
    target = np.asarray(venv.get_attr("target")[0], np.float32)
    if dims is None or len(dims) != len(target):
        raise ValueError(f"the real goal of a Box env is its target {target.tolist()}: give "
                         f"--distance-dims, the {len(target)} observation entries it is in")
    width = spaces.flatdim(venv.observation_space)
    subgoal = np.zeros(width, np.float32)
    subgoal[dims] = target

    def high_level(observations: Any, state: Any, episode_start: np.ndarray) -> Any:
        return np.tile(subgoal, (len(episode_start), 1)), None

    return high_level


def _learner(condition: str, env: VecEnv, seed: int) -> Any:
    """SAC with HER for the goal conditions, else PPO (n_steps 256, batch 256); SB3's
    defaults otherwise, except that SAC starts learning once every env has ended an episode
    (HER samples only from finished episodes)."""
    policy = "MultiInputPolicy" if isinstance(env.observation_space, spaces.Dict) else "MlpPolicy"
    if condition.startswith(GOAL):
        episode = env.get_attr("spec")[0].max_episode_steps
        return SAC(policy, env, replay_buffer_class=HerReplayBuffer,
                   replay_buffer_kwargs=dict(n_sampled_goal=4, goal_selection_strategy="future"),
                   learning_starts=max(100, episode * env.num_envs), seed=seed, verbose=0)
    return PPO(policy, env, n_steps=256, batch_size=256, seed=seed, verbose=0)


def run_condition(condition: str, seed: int, args: argparse.Namespace,
                  dataset: Any) -> dict[str, Any]:
    """Train one run (PPO, or SAC + HER for a goal condition) and return (and write) its
    evaluation curve.

    :param condition: one of :func:`conditions`.
    :param seed: PPO's seed (and its envs').
    :param args: parsed :func:`build_parser` arguments.
    :param dataset: the loaded Minari dataset.
    :return: ``{"condition", "seed", "curve": [[env_steps, mean_return, success], ...],
        "train_seconds"}``.
    """
    agent = _high_level(condition, args, dataset)
    bonus = args.bonus_scale if condition.endswith("+ bonus") else 0.0
    goal = condition.startswith(GOAL)
    env = _envs(dataset, agent, bonus, args, args.n_envs, seed, goal)
    eval_env = _envs(dataset, agent, 0.0, args, args.n_envs, seed + EVAL_SEED_OFFSET, goal)
    model = _learner(condition, env, seed)
    # A logger that drops the records: SB3's default makes an empty SB3-<time> folder in the
    # temp root for every learn.
    model.set_logger(Logger(folder=None, output_formats=[]))
    start = time.perf_counter()
    with tempfile.TemporaryDirectory() as scratch:  # EvalCallback keeps results with a log_path
        evaluation = EvalCallback(eval_env, n_eval_episodes=args.eval_episodes,
                                  eval_freq=max(1, args.eval_freq // args.n_envs),
                                  log_path=scratch, verbose=0)
        model.learn(args.timesteps, callback=evaluation, progress_bar=True)
    results = [np.asarray(r, float) for r in evaluation.evaluations_results]
    curve = [[int(t), float(r.mean()), float((r > 0).mean())]
             for t, r in zip(evaluation.evaluations_timesteps, results, strict=True)]
    record = {"condition": condition, "seed": seed, "curve": curve,
              "train_seconds": round(time.perf_counter() - start, 1),
              "options": _options(args)}
    path = _record_path(condition, seed, args)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(record, indent=2))
    return record


def waypoint_statistics(args: argparse.Namespace, dataset: Any, episodes: int,
                        seed: int = EVAL_SEED_OFFSET) -> dict[str, Any]:
    """Whether HDT's waypoints can be reached: the first ``--high-levels`` agent acts with its
    own low level in the goal-mode env (its high level proposing the ``desired_goal``) and
    every step's distance from the state it reached to the waypoint it pursued is recorded.

    :param args: parsed :func:`build_parser` arguments (the agent, threshold and dims).
    :param dataset: the loaded Minari dataset.
    :param episodes: real-task episodes to play.
    :param seed: the envs' seed.
    :return: ``{"episodes", "return" (mean real-task return), "threshold", "all_steps",
        "on_the_way"}``, the last two for every step and for the steps the real task does not
        pay (before the goal): their number, the distance's mean, median and 90th percentile,
        and ``within_threshold``, the share whose goal reward is 0 (SAC's goal reached); also
        written to ``OUT/waypoints.json``.
    """
    agent = _high_level(args.high_levels[0], args, dataset)
    assert agent is not None  # an algorithm's name, never "raw"
    # The agent acts on the env's own observations (a goal env's real desired_goal), which
    # a RewardMemory under the goal-mode wrapper keeps.
    own = RewardMemory(_monitored_envs(dataset, args.n_envs, seed))
    env = SubGoalVecEnvWrapper(own, agent, mode="goal", bonus_threshold=args.bonus_threshold,
                               distance_indices=args.distance_dims)
    env.reset()
    starts, state = np.ones(env.num_envs, bool), None
    distances: list[np.ndarray] = []
    reached: list[np.ndarray] = []
    away: list[np.ndarray] = []  # steps the real task does not pay: on the way to its goal
    returns: list[float] = []
    while len(returns) < episodes:
        actions, state = agent.predict(own.last_observation, state=state,
                                       episode_start=starts, deterministic=True)
        _, rewards, starts, infos = env.step(actions)
        # From the state each action led to, to the waypoint that action pursued.
        distances.append(np.array([info["subgoal_distance"] for info in infos]))
        reached.append(rewards == 0.0)
        away.append(np.array([info[ENV_REWARD_KEY] <= 0 for info in infos]))
        returns += [float(info["episode"]["r"]) for info in infos if "episode" in info]
    distance, within, on_the_way = (np.concatenate(x) for x in (distances, reached, away))

    def summary(steps: np.ndarray) -> dict[str, float]:
        return {"steps": int(steps.sum()), "distance_mean": float(distance[steps].mean()),
                "distance_median": float(np.median(distance[steps])),
                "distance_90%": float(np.quantile(distance[steps], 0.9)),
                "within_threshold": float(within[steps].mean())}

    record = {"episodes": len(returns), "return": float(np.mean(returns)),
              "threshold": args.bonus_threshold, "all_steps": summary(np.ones_like(within)),
              "on_the_way": summary(on_the_way) if on_the_way.any() else None}
    path = Path(args.out) / "waypoints.json"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(record, indent=2) + "\n")
    return record


def _options(args: argparse.Namespace) -> dict[str, Any]:
    """What makes a run of a condition and seed comparable: a changed option reruns it."""
    keys = ("dataset", "agents_root", "agent_seed", "high_levels", "timesteps", "eval_freq",
            "eval_episodes", "n_envs", "bonus_scale", "bonus_threshold", "distance_dims")
    return {key: getattr(args, key) for key in keys}


def _record_path(condition: str, seed: int, args: argparse.Namespace) -> Path:
    return Path(args.out) / _slug(condition) / f"seed{seed}.json"


def _finished(condition: str, seed: int, args: argparse.Namespace) -> bool:
    path = _record_path(condition, seed, args)
    return path.exists() and json.loads(path.read_text())["options"] == _options(args)


@contextlib.contextmanager
def _claim(record: Path) -> Iterator[bool]:
    """Whether this process may run ``record``'s run: a ``.claim`` file holding its pid, so
    that two processes of one study never run the same one (a dead process's claim lapses)."""
    claim = record.with_suffix(".claim")
    claim.parent.mkdir(parents=True, exist_ok=True)
    for _ in range(2):
        try:
            descriptor = os.open(claim, os.O_CREAT | os.O_EXCL | os.O_WRONLY)
        except FileExistsError:
            if _alive(claim.read_text().strip()):
                yield False
                return
            claim.unlink(missing_ok=True)
            continue
        os.write(descriptor, str(os.getpid()).encode())
        os.close(descriptor)
        try:
            yield True
        finally:
            claim.unlink(missing_ok=True)
        return
    yield False


def _alive(pid: str) -> bool:
    """Whether the process ``pid`` (text, as a claim holds it) still runs."""
    try:
        os.kill(int(pid), 0)
    except (ValueError, ProcessLookupError):
        return False
    except PermissionError:
        return True
    return True


def _runs(out: Path) -> dict[str, list[dict[str, Any]]]:
    """Every finished run under ``out``, by condition."""
    runs: dict[str, list[dict[str, Any]]] = {}
    for path in sorted(out.glob("*/seed*.json")):
        record = json.loads(path.read_text())
        runs.setdefault(record["condition"], []).append(record)
    return runs


def _mean_std(values: list[float], digits: int = 1) -> str:
    return f"{np.mean(values):.{digits}f} ± {np.std(values):.{digits}f}"


def _at(curve: np.ndarray, steps: int) -> np.ndarray:
    """The evaluation of ``curve`` (rows of env steps, return, success) nearest ``steps``."""
    return curve[int(np.argmin(np.abs(curve[:, 0] - steps)))]


def study_command(args: argparse.Namespace, seeds: list[int]) -> str:
    """The command that makes a study of ``seeds``: every option away from its default."""
    defaults = vars(build_parser().parse_args([]))
    words = ["python -m hdt_agent.zoo wrapper-study"]
    for key, value in vars(args).items():
        if key == "seeds" or value == defaults[key] or (key == "dataset" and value ==
                                                        resolve_dataset_id(defaults[key])):
            continue
        flag = "--" + key.replace("_", "-")
        if value is True:
            words.append(flag)
        else:
            values = value if isinstance(value, list) else [value]
            words.append(" ".join([flag, *(shlex.quote(str(v)) for v in values)]))
    return " ".join([*words, "--seeds", *map(str, seeds)])


def write_summary(args: argparse.Namespace, dataset: Any) -> str:
    """``OUT/RESULTS.md`` (final and best evaluation per condition, mean ± std over seeds) and
    ``OUT/wrapper.png`` (mean evaluation return against env steps, ± std shaded).

    :param args: parsed :func:`build_parser` arguments.
    :param dataset: the loaded Minari dataset (its reference scores).
    :return: the table's markdown.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(args.out)
    runs = _runs(out)
    early = args.timesteps // 3
    seeds = sorted({r["seed"] for records in runs.values() for r in records})
    order = [c for c in conditions(args) if c in runs] + sorted(set(runs) - set(conditions(args)))
    learners = "PPO and SAC + HER" if args.goal_conditions else "PPO"
    lines = [f"# {learners} with and without HDT's sub-goals on `{args.dataset}`", "",
             f"`{study_command(args, seeds)}`", "",
             f"PPO (SB3 defaults, n_steps 256, batch 256, {args.n_envs} envs)"
             + (", and for the `SAC + HER` conditions SAC with HER (SB3 defaults, 4 future "
                "goals, learning from the end of every env's first episode on)"
                if args.goal_conditions else "")
             + f", {args.timesteps:,} env steps; every {args.eval_freq:,} steps "
             f"{args.eval_episodes} deterministic episodes of the unshaped eval env. "
             "Return: mean ± std over seeds; success: share of episodes with any reward; "
             f"early: the evaluation nearest a third of the budget ({early:,} env steps), the "
             "harder setting of fewer steps.", "",
             "| condition | seeds | final return | best return | final success "
             "| early return | early success |",
             "|---|---:|---:|---:|---:|---:|---:|"]
    fig, ax = plt.subplots(figsize=(10, 4))
    for condition in order:
        curves = [np.asarray(r["curve"]) for r in runs[condition]]
        lines.append(f"| {condition} | {len(curves)} | {_mean_std([c[-1, 1] for c in curves])} "
                     f"| {_mean_std([c[:, 1].max() for c in curves])} "
                     f"| {_mean_std([c[-1, 2] for c in curves], 2)} "
                     f"| {_mean_std([_at(c, early)[1] for c in curves])} "
                     f"| {_mean_std([_at(c, early)[2] for c in curves], 2)} |")
        length = min(len(c) for c in curves)
        steps = curves[0][:length, 0]
        returns = np.stack([c[:length, 1] for c in curves])
        ax.plot(steps, returns.mean(0), label=f"{condition} ({len(curves)} seeds)")
        ax.fill_between(steps, returns.mean(0) - returns.std(0),
                        returns.mean(0) + returns.std(0), alpha=0.2)
    for value, name in zip(dataset_facts(dataset)["reference_scores"] or [],
                           ("random", "expert"), strict=False):
        ax.axhline(value, color="grey", linestyle=":", linewidth=1)
        ax.annotate(name, (0.01, value), xycoords=("axes fraction", "data"), fontsize=8,
                    color="grey", va="bottom")
    for algo in args.high_levels:
        result = run_dir(args.agents_root, algo, args.dataset, args.agent_seed) / "result.json"
        if result.exists():
            own = json.loads(result.read_text())["final_return"]
            ax.axhline(own, color="black", linestyle="--", linewidth=1)
            ax.annotate(f"{algo} itself (offline)", (0.01, own),
                        xycoords=("axes fraction", "data"), fontsize=8, va="bottom")
            lines += ["", f"`{algo}` itself (the high levels' agent, offline, seed "
                          f"{args.agent_seed}): final return {own:.1f}."]
    ax.set_xlabel("env steps")
    ax.set_ylabel("evaluation return")
    ax.set_title(f"{learners} on {args.dataset}: raw env against HDT's sub-goals")
    ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    fig.tight_layout()
    fig.savefig(out / "wrapper.png", dpi=120)
    plt.close(fig)
    table = "\n".join(lines) + "\n"
    (out / "RESULTS.md").write_text(table)
    return table


def main(argv: list[str] | None = None) -> str:
    """Entry point of ``python -m hdt_agent.zoo.wrapper_study``: run what is not finished, then
    write and return the summary.

    :param argv: command-line arguments (``None``: ``sys.argv[1:]``).
    """
    import torch

    argv = sys.argv[1:] if argv is None else argv
    args = build_parser().parse_args(argv)
    args.dataset = resolve_dataset_id(args.dataset)
    torch.set_num_threads(1)  # small networks: one thread is as fast, and leaves cores free
    dataset = load_dataset(args.dataset)
    for condition in conditions(args):
        for seed in args.seeds:
            if _finished(condition, seed, args):
                continue
            with _claim(_record_path(condition, seed, args)) as claimed:
                if claimed:
                    print(f"PPO, {condition}, seed {seed}: {args.timesteps:,} env steps",
                          flush=True)
                    run_condition(condition, seed, args, dataset)
    if args.waypoints:
        print(json.dumps(waypoint_statistics(args, dataset, args.waypoints), indent=2))
    table = write_summary(args, dataset)
    print(table)
    return table


if __name__ == "__main__":
    main()
