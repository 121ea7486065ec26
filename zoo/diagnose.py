"""``python -m hdt_agent.zoo diagnose RUN``: why a run's policy does what it does.

Loads a benchmark run's final model and measures, with :mod:`hdt_agent.diagnostics`, which input
families each network relies on, the copycat baseline, how the eval episode sits against the
trained timesteps, and, for HDT on the D4RL-style mazes, the low level driven by oracle
sub-goals instead of its high level:

- ``goal``: the maze's fixed evaluation target at zero velocity;
- ``next-cell``: the centre of the next cell on the shortest path to it, at zero velocity
  (the target itself in its own cell);

and on the MuJoCo locomotion tasks:

- ``LEVEL-lookahead-H``: the state the zoo's stored policy of that level for the env (medium,
  and expert where one is stored; acting deterministically) reaches in H steps from the
  current state, played out in a copy of the simulator; H is the agent's label horizon (its
  ``fixed_horizon`` option, else 10). The medium policy's sub-goals lie inside the data: can
  the low level follow sub-goals at all? The expert's: would better sub-goals pay?

The report is printed as a table and written to ``RUN/diagnose.json``; for HDT on a maze,
``RUN/rollout.png`` draws one episode with the sub-goals its high level proposed, and
``RUN/rollout_oracle-NAME.png`` the same episode driven by each oracle.

``diagnose RUN --swap A B`` asks why a run's return moved between its checkpoints at steps A
and B: it plays every pairing of one checkpoint's high level with another's low level, as
the run's own evaluations play (their episodes, envs and context), so the unmixed pairs are
the run's recorded evaluations; written to ``RUN/swap.json``.
"""

from __future__ import annotations

import argparse
import json
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from hdt_agent.zoo.arguments import add_command, positive_int
from hdt_agent.zoo.datasets import load_dataset
from stable_baselines3.common.evaluation import evaluate_policy

from hdt_agent.diagnostics import (
    OracleSubgoalPolicy,
    input_reliance,
    label_statistics,
    timestep_coverage,
    transplant,
)

__all__ = ["diagnose_run", "level_swaps", "maze_oracles", "locomotion_oracles",
           "format_report", "format_swaps", "plot_maze_rollout"]

# The label horizon the lookahead oracle uses when the agent's labels have none.
DEFAULT_LOOKAHEAD = 10


def maze_oracles(env: Any) -> dict[str, Callable[[np.ndarray], np.ndarray]]:
    """Oracle sub-goals for a :class:`hdt_agent.zoo.envs.PointMazeD4RL` eval env (4-D observations).

    :param env: the eval env (any wrapper depth).
    :return: ``{"goal": ..., "next-cell": ...}``, each a function of one observation.
    """
    from hdt_agent.zoo.experts.pointmaze import MazeExpert

    base = env.unwrapped
    target = np.asarray(base.target, dtype=np.float64)
    expert = MazeExpert(base)

    def goal(observation: np.ndarray) -> np.ndarray:
        return np.r_[target, 0.0, 0.0]

    def next_cell(observation: np.ndarray) -> np.ndarray:
        return np.r_[expert.waypoint(observation[:2], target), 0.0, 0.0]

    return {"goal": goal, "next-cell": next_cell}


def locomotion_oracles(env_id: str, horizon: int) -> dict[str, Callable[[np.ndarray], np.ndarray]]:
    """Oracle sub-goals for a Gymnasium MuJoCo locomotion env (v5, the positions the
    observation skips set to zero: the dynamics do not depend on them).

    :param env_id: e.g. ``"Hopper-v5"``.
    :param horizon: steps the stored policy plays from the current state.
    :return: ``{"LEVEL-lookahead-H": ...}`` for each stored level, functions of one
        observation.
    """
    import gymnasium as gym
    from hdt_agent.zoo.policies import load_policy, policy_stem

    simulator = gym.make(env_id).unwrapped
    structure = simulator.observation_structure
    skipped, n_qpos, n_qvel = structure["skipped_qpos"], structure["qpos"], structure["qvel"]
    simulator.reset(seed=0)

    def oracle(policy: Callable[[np.ndarray], np.ndarray]) -> Callable[[np.ndarray], np.ndarray]:
        def lookahead(observation: np.ndarray) -> np.ndarray:
            qpos = np.r_[np.zeros(skipped), observation[:n_qpos]]
            simulator.set_state(qpos, observation[n_qpos:n_qpos + n_qvel])
            state = np.asarray(observation, dtype=np.float64)
            for _ in range(horizon):
                state, _, terminated, _, _ = simulator.step(policy(state))
                if terminated:
                    break
            return state

        return lookahead

    return {f"{level}-lookahead-{horizon}": oracle(load_policy(env_id, level))
            for level in ("medium", "expert")
            if policy_stem(env_id, level).with_suffix(".json").exists()}


def plot_maze_rollout(agent: Any, env: Any, path: str | Path, seed: int = 0,
                      policy: Any = None, label: str = "HDT") -> float:
    """Draw one HDT episode on a D4RL-style maze: walls, the path, and the sub-goal its low
    level followed every 10 steps (a line from the point to it). Returns the episode's return.

    :param agent: a trained :class:`~hdt_agent.HDTAgent` whose sub-goals hold the position
        (its first two entries, with or without ``subgoal_dims``).
    :param env: a :class:`hdt_agent.zoo.envs.PointMazeD4RL` env (not vectorised).
    :param path: the PNG to write.
    :param seed: the episode's reset seed.
    :param policy: what acts (default: ``agent`` with its high level), e.g. an
        :class:`~hdt_agent.diagnostics.OracleSubgoalPolicy` of ``agent``.
    :param label: the policy's name in the title.
    """
    policy = agent if policy is None else policy
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    base = env.unwrapped
    obs, _ = env.reset(seed=seed)
    agent.reset()
    positions, subgoals, total, done, t = [obs[:2]], [], 0.0, False, 0
    while not done:
        action, context = policy.predict(obs, episode_start=np.array([t == 0]))
        goal = context.fields["subgoal"][0, -1] * agent._subgoal_part(agent.state_std)
        subgoals.append((goal + agent._subgoal_part(agent.state_mean)).cpu().numpy()[:2])
        obs, reward, terminated, truncated, _ = env.step(action)
        positions.append(obs[:2])
        total += reward
        done, t = terminated or truncated, t + 1
    positions, subgoals = np.array(positions), np.array(subgoals)
    figure, axis = plt.subplots(figsize=(5, 5))
    scale = base.maze.maze_size_scaling
    for r, row in enumerate(base.maze.maze_map):
        for c, cell in enumerate(row):
            if cell == 1:
                x, y = base.maze.cell_rowcol_to_xy(np.array([r, c]))
                axis.add_patch(plt.Rectangle((x - scale / 2, y - scale / 2), scale, scale,
                                             color="0.35"))
    axis.add_patch(plt.Circle(base.target, 0.5, color="tab:green", alpha=0.25,
                              label="reward region"))
    axis.plot(*positions.T, color="tab:blue", lw=1, label="path")
    for step in range(0, len(subgoals), 10):
        axis.plot(*np.stack([positions[step], subgoals[step]]).T, color="tab:orange", lw=0.6,
                  alpha=0.7)
    axis.scatter(*subgoals[::10].T, color="tab:orange", s=12, label="sub-goal (every 10 steps)")
    axis.scatter(*positions[0], color="black", marker="x", label="start")
    axis.set_aspect("equal")
    axis.autoscale_view()
    axis.set_title(f"{label} on {base.maze_name}, reset seed {seed}: return {total:.0f}")
    axis.legend(loc="upper left", fontsize=7)
    figure.tight_layout()
    figure.savefig(path, dpi=110)
    plt.close(figure)
    return total


def diagnose_run(folder: str | Path, episodes: int = 10, seed: int = 0,
                 n_windows: int = 1024, n_envs: int = 10) -> dict[str, Any]:
    """Diagnose a run written by :func:`hdt_agent.zoo.runs.train_run`; writes
    ``diagnose.json``.

    :param folder: the run folder (``logs/ALGO/DATASET_seedN``).
    :param episodes: evaluation episodes for the agent and for each oracle.
    :param seed: seeds the windows and the evaluation env.
    :param n_windows: training windows for the input-reliance losses.
    :param n_envs: parallel evaluation envs.
    :return: the report.
    """
    from hdt_agent.zoo.evaluation import evaluation_env
    from hdt_agent.zoo.variants import ALGOS

    folder = Path(folder)
    if not (folder / "final_model.zip").exists():
        raise FileNotFoundError(f"{folder} holds no final_model.zip: train it first "
                                "(python -m hdt_agent.zoo train ...)")
    spec = json.loads((folder / "config.json").read_text())["spec"]
    dataset = load_dataset(spec["dataset"])
    agent = ALGOS[spec["algo"]].agent_class.load(folder / "final_model.zip", dataset=dataset)
    env = evaluation_env(dataset, n_envs, agent)
    # The registered time limit, else an env's own (MiniGrid counts its max_steps itself).
    episode_length = (env.get_attr("spec")[0].max_episode_steps
                      or getattr(env.envs[0].unwrapped, "max_steps", None)
                      or int(agent.data_stats.max_episode_length))
    report: dict[str, Any] = {"run": str(folder), "algo": spec["algo"],
                              "dataset": spec["dataset"], "steps": agent.num_timesteps}
    if hasattr(agent, "_level_batches"):
        report["reliance"] = input_reliance(agent, n_windows=n_windows, seed=seed)
        labels = label_statistics(agent)
        if labels is not None:
            report["labels"] = labels
        report["timesteps"] = timestep_coverage(agent, episode_length)
    policies: dict[str, Any] = {"agent": agent}
    base = env.envs[0].unwrapped
    maze = hasattr(base, "target")  # a D4RL-style PointMaze, which also gets rollout pictures
    if OracleSubgoalPolicy.drives(agent):
        if maze:
            oracles = maze_oracles(env.envs[0])
        elif hasattr(base, "observation_structure"):  # Gymnasium's MuJoCo locomotion envs
            method, options, _ = agent.subgoal_rule
            horizon = (options.get("horizon", DEFAULT_LOOKAHEAD)
                       if method == "fixed_horizon" else DEFAULT_LOOKAHEAD)
            oracles = locomotion_oracles(base.spec.id, horizon)
        else:
            oracles = {}
        for name, subgoal in oracles.items():
            policies[f"oracle:{name}"] = OracleSubgoalPolicy(agent, subgoal)
    report["returns"] = {}
    for name, policy in policies.items():
        env.seed(seed)
        returns, _ = evaluate_policy(policy, env, n_eval_episodes=episodes,
                                     return_episode_rewards=True)
        report["returns"][name] = {"mean": float(np.mean(returns)),
                                   "std": float(np.std(returns)), "episodes": episodes}
    if policies.keys() > {"agent"} and maze:
        single = dataset.recover_environment(eval_env=True)
        report["rollout_return"] = plot_maze_rollout(agent, single, folder / "rollout.png", seed)
        for name, policy in policies.items():
            if name != "agent":
                plot_maze_rollout(agent, single, folder / f"rollout_{name.replace(':', '-')}.png",
                                  seed, policy=policy, label=name)
    (folder / "diagnose.json").write_text(json.dumps(report, indent=2))
    return report


def level_swaps(folder: str | Path, steps: Sequence[int]) -> dict[str, Any]:
    """Play every pairing of one checkpoint's high level with another's low level of an HDT
    run, as its evaluations play; writes ``swap.json``.

    Between two checkpoints whose returns differ, the pairing that keeps one level and swaps
    the other tells which level's change moved the return: the high level's proposals, or
    how the low level follows them.

    :param folder: the run folder, with ``checkpoints/model_<step>_steps.zip``.
    :param steps: two or more checkpoint steps.
    :return: ``{"run", "steps", "returns": {"high A, low B": mean return, ...}}``.
    :raises FileNotFoundError: for a step without a checkpoint.
    :raises ValueError: for fewer than two steps, or an agent without two levels.
    """
    from hdt_agent.zoo.evaluation import evaluate_agent, evaluation_env
    from hdt_agent.zoo.variants import ALGOS

    folder = Path(folder)
    if len(steps) < 2:
        raise ValueError(f"--swap needs two or more checkpoint steps, got {list(steps)}")
    config = json.loads((folder / "config.json").read_text())
    spec = config["spec"]
    dataset = load_dataset(spec["dataset"])
    precision = config["hyperparameters"].get("precision", "fp32")

    def checkpoint(step: int) -> Any:
        path = folder / "checkpoints" / f"model_{step}_steps.zip"
        if not path.exists():
            kept = sorted(int(p.name.split("_")[1]) for p in (folder / "checkpoints").glob(
                "model_*_steps.zip"))
            raise FileNotFoundError(f"{folder} has no checkpoint at step {step} (it has "
                                    f"{kept or 'none'})")
        return ALGOS[spec["algo"]].agent_class.load(path, dataset=dataset, precision=precision)

    agents = {step: checkpoint(step) for step in steps}
    if not all({"high_level", "low_level"} <= set(a.networks) for a in agents.values()):
        raise ValueError(f"{spec['algo']} has no high and low level to swap")
    episodes = config["eval_episodes"]
    env = evaluation_env(dataset, config["eval_envs"], agents[steps[0]])
    seed = config.get("eval_seed", spec["seed"])
    returns = {}
    for high in steps:
        for low in steps:
            pair = checkpoint(low)  # a fresh copy: the transplant changes it
            transplant(pair, agents[high], "high_level")
            played, _ = evaluate_agent(pair, env, episodes, seed, config["eval_context_keep"])
            returns[f"high {high}, low {low}"] = float(np.mean(played))
    report = {"run": str(folder), "steps": list(steps), "returns": returns}
    (folder / "swap.json").write_text(json.dumps(report, indent=2))
    return report


def format_swaps(report: dict[str, Any]) -> str:
    """:func:`level_swaps`' returns as a table: a row per high level, a column per low."""
    steps = report["steps"]
    lines = [f"{report['run']}: mean return, high level (rows) from one checkpoint, low level "
             "(columns) from another",
             "high \\ low " + "".join(f"{step:>10}" for step in steps)]
    for high in steps:
        lines.append(f"{high:>10}  " + "".join(
            f"{report['returns'][f'high {high}, low {low}']:10.1f}" for low in steps))
    return "\n".join(lines)


def format_report(report: dict[str, Any]) -> str:
    """The report as plain-text tables."""
    lines = [f"{report['algo']} on {report['dataset']} after {report['steps']} steps"]
    for name, row in report.get("reliance", {}).items():
        lines += ["", f"{name}: loss {row['loss']:.4f} on training windows"]
        for key, value in row.items():
            if key.startswith("shuffled:"):
                lines.append(f"  {key[9:]:<10} shuffled  {value:.4f}  "
                             f"({value / max(row['loss'], 1e-12):.2f}x)")
        if "label_changes" in row:
            lines.append(f"  labels change on {row['label_changes']:.1%} of steps")
        if "changed" in row:
            changed = row["changed"]
            lines.append(f"  on those steps: loss {changed['loss']:.4f}")
            for key, value in changed.items():
                if key.startswith("shuffled:"):
                    lines.append(f"    {key[9:]:<8} shuffled  {value:.4f}  "
                                 f"({value / max(changed['loss'], 1e-12):.2f}x)")
        if "copycat" in row:
            lines.append(f"  copycat (previous action) {row['copycat']:.4f}; the network on "
                         f"the same steps {row['loss_with_previous']:.4f}")
    if "labels" in report:
        lab = report["labels"]
        lines += ["", f"labels: {lab['mean_ahead']:.1f} steps ahead on average (median "
                  f"{lab['median_ahead']:.0f}), the next state on {lab['next_state']:.1%} of "
                  f"steps, changing on {lab['changes']:.1%} ({lab['mean_segment']:.1f} steps "
                  "per label)"]
    if "timesteps" in report:
        t = report["timesteps"]
        lines += ["", f"timesteps ({t['timestep_mode']}): {t['fraction_beyond']:.0%} of a "
                  f"{t['episode_length']}-step eval episode lies beyond the longest training "
                  f"episode ({t['longest_training_episode']}); largest embedded "
                  f"{t['largest_embedded']}"]
    lines += ["", "returns"]
    lines += [f"  {name:<18} {r['mean']:8.2f} ± {r['std']:.2f}  ({r['episodes']} episodes)"
              for name, r in report["returns"].items()]
    return "\n".join(lines)


def _diagnose_command(args: argparse.Namespace) -> None:
    if args.swap:
        swaps = level_swaps(args.run, args.swap)
        print(format_swaps(swaps))
        print(f"written to {Path(args.run) / 'swap.json'}")
        return
    report = diagnose_run(args.run, episodes=args.episodes, seed=args.seed,
                          n_windows=args.windows)
    print(format_report(report))
    print(f"written to {Path(args.run) / 'diagnose.json'}")


def add_commands(commands: Any) -> None:
    """Add ``diagnose`` to the zoo's command line."""
    parser = add_command(
        commands, "diagnose", _diagnose_command,
        "which inputs a run's networks use, copycat baseline, oracle sub-goals",
        errors=(FileNotFoundError, ValueError))
    parser.add_argument("run", help="a run folder, e.g. logs/hdt/hdt_pointmaze_medium-v0_seed0")
    parser.add_argument("--episodes", type=positive_int, default=10, help="per policy evaluated")
    parser.add_argument("--windows", type=positive_int, default=1024,
                        help="windows for the losses")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--swap", type=int, nargs="+", metavar="STEP",
                        help="instead: pair each of these checkpoints' high level with each "
                             "one's low level, played as the run's evaluations")
