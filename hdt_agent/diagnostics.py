"""Why a sequence policy fails: which inputs it uses, and what it does with a perfect sub-goal.

Three measurements, each cheap next to training:

- :func:`input_reliance`: every network's loss on a fixed set of windows, then again with one
  token family (sub-goal, state, past actions, returns, timesteps) shuffled across the batch.
  A family whose shuffling leaves the loss unchanged is ignored. For networks that predict
  actions, the *copycat* baseline (predict ``a_{t-1}`` for ``a_t``) says whether the policy
  is doing more than repeating itself; for HDT's high level, the same losses on the steps
  where the label changes (where copying the previous sub-goal cannot be right) say whether
  it reads the state to choose the next one.
- :func:`label_statistics`: how far ahead an agent's sub-goal labels lie, how often they are
  "the next state", and how often they change: what the high level must learn to predict.
- :func:`timestep_coverage`: the share of an evaluation episode's steps whose episode timestep
  lies beyond every training episode, and what the networks embed there.
- :class:`OracleSubgoalPolicy`: HDT's low level acting on sub-goals from a function of the
  observation instead of its high level; with ``evaluate_policy`` it tells whether the low
  level can follow sub-goals at all.
- :func:`transplant`: one agent's network put into another, e.g. one checkpoint's high level
  beside another's low level: which level's change moves the return between checkpoints.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
import torch

from hdt_agent.data import DatasetLike, TrajectoryDataset, WindowSampler
from hdt_agent.hdt import HDTAgent
from hdt_agent.models import masked_mse
from hdt_agent.rollout import RolloutContext
from hdt_agent.sequence import LevelBatch, SequenceAgent

__all__ = ["OracleSubgoalPolicy", "input_reliance", "label_statistics", "reward_ahead",
           "timestep_coverage", "transplant"]

ACTION_TARGETS = ("low_level", "policy")  # networks whose target is the action


def _data(agent: SequenceAgent, dataset: DatasetLike | None) -> TrajectoryDataset:
    """``dataset`` read and checked as the agent reads data to train on, or (``None``) the
    agent's own training data."""
    if dataset is not None:
        return agent._read_dataset(dataset)
    if agent.dataset is None:
        raise ValueError(f"this {type(agent).__name__} has no dataset (a loaded agent): pass "
                         "dataset=...")
    return agent.dataset


def _shuffled(level: LevelBatch, family: str, permutation: torch.Tensor) -> LevelBatch:
    if family == "timesteps":
        return level._replace(timesteps=level.timesteps[permutation])
    return level._replace(inputs={**level.inputs, family: level.inputs[family][permutation]})


def input_reliance(agent: SequenceAgent, dataset: DatasetLike | None = None,
                   n_windows: int = 1024, seed: int = 0) -> dict[str, dict[str, float]]:
    """Each network's loss with each input family shuffled across windows (the networks as
    the agent acts with them: their weight average when it has one).

    :param agent: a trained HDT or DT agent.
    :param dataset: the windows' source, anything the agent trains on (a Minari dataset id or
        dataset, a :class:`TrajectoryDataset`, trajectories); default the agent's own dataset
        (pass data made with another seed for held-out windows). Sub-goals are labelled as the
        agent labels them.
    :param n_windows: windows in the fixed evaluation batch.
    :param seed: draws the windows and the permutations.
    :return: per network, ``{"loss": ..., "shuffled:<family>": ..., "copycat": ...}`` (copycat
        for the action networks of Box actions only: the loss of predicting the previous
        action, over the steps that have one in their window, beside ``"loss_with_previous"``,
        the network's loss on those same steps). The high level's row also holds
        ``"label_changes"``: the share of steps (with a previous one in their window) whose
        label differs from the previous step's, and ``"changed"``, its loss and shuffled
        losses on those steps alone (absent when no step of the windows changes label).
    """
    sampler: WindowSampler = agent._make_sampler(_data(agent, dataset))
    sampler.rng = np.random.default_rng(seed)
    batch = sampler.sample(n_windows)
    permutation = torch.as_tensor(np.random.default_rng(seed + 1).permutation(n_windows),
                                  device=batch.mask.device)
    for net in agent.networks.values():
        net.eval()
    report: dict[str, dict[str, float]] = {}
    with torch.inference_mode():
        for name, level in agent._level_batches(batch, training=False).items():
            net = agent._acting_network(name)  # the weights that act, averaged or not
            prediction = net(level.inputs, level.timesteps, level.padding)
            row = {"loss": float(agent._loss_function(name)(prediction, level.target,
                                                            level.mask))}
            for family in [*level.inputs, "timesteps"]:
                row[f"shuffled:{family}"] = float(
                    agent._level_loss(name, _shuffled(level, family, permutation), net))
            if name == "high_level":
                row.update(_on_label_changes(agent, name, level, net, permutation))
            if name in ACTION_TARGETS and not agent.discrete_actions:
                previous = level.mask[:, 1:] & level.mask[:, :-1]
                row["loss_with_previous"] = float(masked_mse(
                    prediction[:, 1:], level.target[:, 1:], previous))
                row["copycat"] = float(masked_mse(level.target[:, :-1], level.target[:, 1:],
                                                  previous))
            report[name] = row
    return report


def _on_label_changes(agent: SequenceAgent, name: str, level: LevelBatch, net: Any,
                      permutation: torch.Tensor) -> dict[str, Any]:
    """The high level's losses on the steps whose label differs from the previous step's."""
    has_previous = torch.zeros_like(level.mask)
    has_previous[:, 1:] = level.mask[:, 1:] & level.mask[:, :-1]
    changed = torch.zeros_like(level.mask)
    changed[:, 1:] = (level.target[:, 1:] != level.target[:, :-1]).any(dim=-1)
    changed &= has_previous
    out: dict[str, Any] = {"label_changes": float(changed.sum() / has_previous.sum().clamp(min=1))}
    if changed.any():
        on_changes = level._replace(mask=changed)
        out["changed"] = {"loss": float(agent._level_loss(name, on_changes, net)), **{
            f"shuffled:{family}": float(agent._level_loss(
                name, _shuffled(on_changes, family, permutation), net))
            for family in [*level.inputs, "timesteps"]}}
    return out


def label_statistics(agent: SequenceAgent,
                     dataset: DatasetLike | None = None) -> dict[str, float] | None:
    """The sub-goal labels an agent trains on, summarised over every step of the data.

    :param agent: a trained agent (``None`` is returned for one without sub-goals).
    :param dataset: as for :func:`input_reliance`; default the agent's own.
    :return: ``mean_ahead`` / ``median_ahead`` (steps from a state to its sub-goal),
        ``next_state`` (share labelled with the very next state), ``changes`` (share of steps,
        after an episode's first, whose label differs from the previous step's) and
        ``mean_segment`` (steps per held label).
    """
    data = _data(agent, dataset)
    labels = agent._subgoal_labels(data)
    if labels is None:
        return None
    ahead = labels - data.observation_rows()
    first = np.zeros(len(data), dtype=np.bool_)
    first[data.step_starts[:-1]] = True
    changed = np.r_[False, labels[1:] != labels[:-1]] & ~first
    segments = int(changed.sum()) + data.num_episodes
    return {"mean_ahead": float(ahead.mean()), "median_ahead": float(np.median(ahead)),
            "next_state": float(np.mean(ahead == 1)),
            "changes": float(changed.sum() / max(1, len(data) - data.num_episodes)),
            "mean_segment": len(data) / segments}


def reward_ahead(dataset: TrajectoryDataset,
                 horizons: tuple[int, ...] = (100, 300, 1000)) -> dict[str, float]:
    """How many steps of the data have reward still ahead: what a high level trained only there
    (``high_level_steps="rewarded"``) learns from.

    :param dataset: the data.
    :param horizons: also count reward within this many steps of the stream of all episodes in
        their stored order (data cut from one continuing run, as maze2d's, continues across the
        cuts), whatever the episode.
    :return: ``rewarded`` (share of steps with a positive reward), ``in_episode`` (share with a
        positive reward at or after them in their episode) and ``within_H`` per horizon.
    """
    positive = np.asarray(dataset.rewards) > 0
    steps = np.arange(len(positive))
    rewarded = np.flatnonzero(positive)
    following = np.searchsorted(rewarded, steps)
    distance = np.full(len(positive), np.inf)
    has_next = following < len(rewarded)
    distance[has_next] = rewarded[following[has_next]] - steps[has_next]
    episode_end = np.repeat(dataset.step_starts[1:], dataset.episode_lengths)
    result = {"rewarded": float(positive.mean()),
              "in_episode": float(np.mean(steps + distance < episode_end))}
    return {**result, **{f"within_{h}": float(np.mean(distance < h)) for h in horizons}}


def timestep_coverage(agent: SequenceAgent, episode_length: int) -> dict[str, Any]:
    """How an evaluation episode of ``episode_length`` steps sits against the trained range.

    :param agent: a trained sequence agent.
    :param episode_length: steps of one evaluation episode (e.g. the env's time limit).
    :return: ``longest_training_episode``, ``fraction_beyond`` (share of the episode's steps at
        or past the longest training episode's length), the ``timestep_mode`` and
        ``largest_embedded`` (the largest timestep the networks embed over such an episode:
        never beyond the trained range).
    """
    longest = int(agent.data_stats.max_episode_length)
    K = agent.config.context_length
    steps = torch.arange(episode_length, device=agent.device)
    # The context at each step: the last K episode steps, left-padded.
    windows = steps[:, None] + torch.arange(-K + 1, 1, device=agent.device)
    mask = windows >= 0
    embedded = agent._model_timesteps(windows.clamp(min=0) * mask, mask)
    return {"episode_length": episode_length, "longest_training_episode": longest,
            "fraction_beyond": max(0, episode_length - longest) / episode_length,
            "timestep_mode": agent.config.timestep_mode,
            "largest_embedded": int(embedded[mask].max())}


def transplant(agent: SequenceAgent, donor: SequenceAgent, name: str) -> None:
    """Give ``agent`` the ``donor``'s network ``name`` in place: its trained weights and, with
    ``ema_decay``, their average (the weights that act). Both must be built alike (the same
    config and data, e.g. two checkpoints of one run).

    :raises ValueError: when the two differ in that network's layout or in averaging.
    """
    if (agent.average is None) != (donor.average is None):
        raise ValueError("one agent averages its weights (ema_decay) and the other does not")
    pairs = [(agent.networks[name], donor.networks[name])]
    if agent.average is not None and donor.average is not None:
        pairs.append((agent.average.networks[name], donor.average.networks[name]))
    for mine, theirs in pairs:
        try:
            mine.load_state_dict(theirs.state_dict())
        except RuntimeError as error:  # torch's message names the mismatched tensors
            raise ValueError(f"{name} is built differently in the two agents: {error}") from None
    agent.reset()  # no context cached by the old network


class OracleSubgoalPolicy:
    """HDT's low level driven by given sub-goals: an SB3-style policy for ``evaluate_policy``.

    :param agent: a trained :class:`~hdt_agent.HDTAgent` whose low level reads no returns.
    :param subgoal: maps one flat observation (the dataset's units) to the state to reach, a
        flat observation-space vector, e.g. the maze's goal at zero velocity (an agent with
        ``subgoal_dims`` reads only those dimensions of it).

    Example::

        oracle = OracleSubgoalPolicy(agent, lambda obs: np.r_[goal_xy, 0.0, 0.0])
        evaluate_policy(oracle, agent.get_env(), n_eval_episodes=10)
    """

    @staticmethod
    def drives(agent: Any) -> bool:
        """Whether an oracle can drive ``agent``: it has a low level that reads no returns
        (its high level may)."""
        return ("low_level" in getattr(agent, "networks", {})
                and "rtg" not in agent._token_model("low_level").token_names)

    def __init__(self, agent: HDTAgent, subgoal: Callable[[np.ndarray], np.ndarray]) -> None:
        if "low_level" not in getattr(agent, "networks", {}):
            raise TypeError(f"an oracle sub-goal drives HDT's low level; "
                            f"{type(agent).__name__} has none")
        if not self.drives(agent):
            raise ValueError("the oracle policy drives a low level without returns-to-go "
                             "tokens (use_returns=False; the high level may read them)")
        self.agent = agent
        self.subgoal = subgoal
        self.observation_space = agent.observation_space
        self.action_space = agent.action_space

    def _act(self, context: RolloutContext, states: torch.Tensor) -> torch.Tensor:
        agent = self.agent
        raw = (states * agent.state_std + agent.state_mean).cpu().numpy()
        goals = torch.as_tensor(np.stack([np.asarray(self.subgoal(o), dtype=np.float32)
                                          for o in raw]), device=states.device)
        if goals.shape != states.shape:
            raise ValueError(f"the sub-goal function must return a vector of {states.shape[1]} "
                             f"numbers, got shape {tuple(goals.shape[1:])}")
        goals = agent._subgoal_part((goals - agent.state_mean) / agent.state_std)
        context.push(state=states, subgoal=goals)
        return agent._follow_subgoal(context)

    def predict(self, observation: Any, state: RolloutContext | None = None,
                episode_start: np.ndarray | None = None,
                deterministic: bool = True) -> tuple[np.ndarray, RolloutContext]:
        """As :meth:`HDTAgent.predict`, with the oracle's sub-goals."""
        return self.agent._predict_with(self._act, observation, state, episode_start,
                                        deterministic)
