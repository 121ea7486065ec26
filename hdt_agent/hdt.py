"""HDTAgent: the Hierarchical Decision Transformer (Correia & Alexandre), SB3-style.

Training (the paper's Algorithm 1): label every step with its sub-goal offline, then on each
sampled batch update the high level (predict the sub-goal from the states so far) and the low
level (predict the action from sub-goals and states so far), each with its own AdamW. At test
time the high level predicts a sub-goal every step from its own past predictions, and the low
level acts on them; no reward or target return is needed.

:class:`HDTConfig`'s defaults are the values that work across the zoo's tasks at budgets of a
few thousand steps, :meth:`HDTConfig.paper` the paper's. Why each default and option is what it
is, with its measurements: ``zoo/results/README.md``, "Why HDT's defaults are what they are".
"""

from __future__ import annotations

import dataclasses
import functools
import inspect
from typing import Any

import numpy as np
import torch

from hdt_agent.config import DataStats
from hdt_agent.data import Batch, TrajectoryDataset, WindowSampler
from hdt_agent.models import TokenSequenceModel
from hdt_agent.rollout import RolloutContext
from hdt_agent.sequence import PAST_ACTIONS, LevelBatch, SequenceAgent, SequenceConfig
from hdt_agent.spaces import action_bounds, action_width
from hdt_agent.subgoals import SELECTORS, auto_labels, varied_reward_share

__all__ = ["HDTConfig", "HDTAgent", "rewarded_goal"]


HIGH_LEVEL_STEPS = ("all", "rewarded", "auto")


@dataclasses.dataclass
class HDTConfig(SequenceConfig):
    """HDT's hyper-parameters. The defaults work across the zoo's tasks at budgets of a few
    thousand gradient steps (``zoo/results/defaults/``); :meth:`paper` gives the paper's."""

    # The maze entries' model and schedule (zoo/configs/hdt.yml): a 10k-step warm-up at 1e-4
    # would never end in a short run.
    batch_size: int = 64
    context_length: int = 5
    learning_rate: float = 1e-3
    warmup_steps: int = 200
    ema_decay: float = 0.99
    embed_dim: int = 64
    n_layers: int = 2
    # Past action tokens let the low level copy them instead of following its sub-goal.
    past_actions: str = "remove"
    # Steps since the context's start: evaluation episodes may outlast every training episode.
    timestep_mode: str = "window"
    # A selector name (see hdt_agent.subgoals.SELECTORS), or "auto": chosen from the data's
    # rewards (hdt_agent.subgoals.auto_labels), with subgoal_options updating its options.
    subgoal_method: str = "auto"
    subgoal_options: dict[str, Any] = dataclasses.field(default_factory=dict)  # e.g. hold=False
    # "rewarded": the high level learns only from steps with reward still to come, the low
    # level from every step (with "reward_rate_hindsight" labels: reach any labelled state);
    # "auto": "rewarded" on sparse rewards, "all" on dense ones.
    high_level_steps: str = "auto"
    # The low level sees the sub-goal as its offset from the current state (g - s): reaching
    # a state then looks the same wherever it is, e.g. braking onto a sub-goal from any side.
    relative_subgoal: bool = True
    # The state dimensions a sub-goal holds (None: all), e.g. [0, 1] for PointMaze's position:
    # the velocity a planner happened to pass a state with is no part of where to go.
    subgoal_dims: list[int] | None = None
    # State dimensions of the sub-goal the low level is asked, when acting, to reach at zero
    # rather than at the high level's guess, e.g. [2, 3], PointMaze's velocity, with
    # subgoal_dims=None: trained on the labels' real velocities, the low level then arrives at
    # the proposed positions at rest (the data never shows the high level how to hold still).
    rest_dims: list[int] | None = None
    # State dimensions of a goal the high level is conditioned on (None: no goal), e.g. [0, 1]
    # for PointMaze's position; trained on each episode's final state as its goal, for data
    # whose reward lies in few episodes (zoo/results/hierarchy/goal/).
    goal_dims: list[int] | None = None
    # With goal_dims: the goal to act toward, in the data's units (None: where the data's
    # reward was earned).
    goal: list[float] | None = None
    # With goal_dims, acting: the goal is the sub-goal wherever it is nearer than the high
    # level's proposal (in goal_dims; the labels never lie beyond their episode's goal).
    snap_to_goal: bool = False
    # "keep" (the paper) or "remove" the high level's own past sub-goals from its context.
    past_subgoals: str = "keep"
    # The high level also reads returns-to-go (trained on the data's, acting from
    # target_return down), so that on mixed data its sub-goals can follow the better
    # demonstrations; the low level stays return-free unless use_returns says otherwise.
    high_level_returns: bool = False
    # The share of the training episodes, best by return, that the high level learns from
    # (1.0: all); the low level learns from every episode. On mixed data the sub-goals then
    # come from the better demonstrations alone, while reaching a sub-goal is learnt from all.
    high_level_top_share: float = 1.0

    def __post_init__(self) -> None:
        for name in ("subgoal_dims", "rest_dims", "goal_dims"):
            dims = getattr(self, name)
            if dims is not None and (not dims or len(set(dims)) != len(dims) or not all(
                    isinstance(d, int) and d >= 0 for d in dims)):
                raise ValueError(f"bad hyper-parameters for HDTConfig: {name} must be "
                                 f"distinct state indices >= 0, got {dims!r}")
        if self.rest_dims is not None and self.subgoal_dims is not None and not set(
                self.rest_dims) <= set(self.subgoal_dims):
            raise ValueError(f"bad hyper-parameters for HDTConfig: rest_dims {self.rest_dims} "
                             f"must be sub-goal dimensions (subgoal_dims {self.subgoal_dims})")
        if self.goal is not None and (self.goal_dims is None or len(self.goal) != len(
                self.goal_dims) or not all(np.isfinite(v) for v in self.goal)):
            raise ValueError(f"bad hyper-parameters for HDTConfig: goal {self.goal!r} needs "
                             f"goal_dims of its length (goal_dims {self.goal_dims})")
        if self.snap_to_goal and (self.goal_dims is None or (
                self.subgoal_dims is not None and not set(self.goal_dims) <= set(
                    self.subgoal_dims))):
            raise ValueError("bad hyper-parameters for HDTConfig: snap_to_goal needs goal_dims "
                             "within the sub-goal's dimensions")
        if self.past_subgoals not in PAST_ACTIONS:
            raise ValueError(f"bad hyper-parameters for HDTConfig: past_subgoals must be one "
                             f"of {PAST_ACTIONS}, got {self.past_subgoals!r}")
        if not 0.0 < self.high_level_top_share <= 1.0:
            raise ValueError(f"bad hyper-parameters for HDTConfig: high_level_top_share must "
                             f"be in (0, 1], got {self.high_level_top_share!r}")
        if self.high_level_steps not in HIGH_LEVEL_STEPS:
            raise ValueError(f"bad hyper-parameters for HDTConfig: high_level_steps must be one "
                             f"of {HIGH_LEVEL_STEPS}, got {self.high_level_steps!r}")
        super().__post_init__()

    @classmethod
    def paper(cls, **overrides: Any) -> HDTConfig:
        """The paper's HDT, every value written out so that it stays the paper's whatever the
        defaults become: batches of 64, learning rate 1e-4 and 20-token sequences (the HDT
        paper, section 5), the original DT's model and schedule for the rest, the paper's
        reward-rate sub-goals, absolute and whole, and every later option off. Use it as
        ``HDTAgent(dataset, config=HDTConfig.paper())``.

        :param overrides: fields to change, e.g. ``warmup_steps`` for a short budget.
        """
        paper: dict[str, Any] = dict(batch_size=64, learning_rate=1e-4, context_length=20,
                     weight_decay=1e-4, warmup_steps=10_000, decay_steps=None, grad_clip=0.25,
                     sampling="length", max_timestep=None, ema_decay=0.0, embed_dim=128,
                     n_layers=3, n_heads=1, dropout=0.1, past_actions="keep",
                     action_dropout=0.0, timestep_mode="episode", use_returns=False,
                     target_return="max", rtg_scale=None, subgoal_method="reward_rate",
                     subgoal_options={}, high_level_steps="all", relative_subgoal=False,
                     subgoal_dims=None, rest_dims=None, goal_dims=None, goal=None,
                     snap_to_goal=False, past_subgoals="keep", high_level_returns=False,
                     high_level_top_share=1.0)
        return cls(**{**paper, **overrides})


def check_dims(config: HDTConfig, obs_dim: int) -> None:
    """Refuse state dimensions in ``config`` beyond an ``obs_dim``-wide flat observation."""
    for name in ("subgoal_dims", "rest_dims", "goal_dims"):
        named = getattr(config, name)
        if named is not None and max(named) >= obs_dim:
            raise ValueError(f"{name} {named} name a dimension beyond the {obs_dim}-wide "
                             "flat observation")


def rewarded_goal(data: TrajectoryDataset, dims: list[int]) -> list[float]:
    """Where ``data`` earned its reward: the mean of the states its rewarded steps reached,
    in ``dims`` (the goal of sparse goal-reaching data such as maze2d's).

    :raises ValueError: if no step earns a positive reward.
    """
    steps = np.flatnonzero(data.rewards > 0)
    if not len(steps):
        raise ValueError("no step of the dataset earns a positive reward, so it does not say "
                         "where the goal is: pass goal=[...] with goal_dims")
    reached = data.observations[data.observation_rows()[steps] + 1]
    return reached[:, dims].mean(axis=0).tolist()


class HDTAgent(SequenceAgent[HDTConfig]):
    """Hierarchical Decision Transformer with Stable-Baselines3's verbs.

    :param dataset: demonstrations (Minari id or dataset, :class:`TrajectoryDataset`, or
        imitation-style trajectories); rewards are used only to label sub-goals.
    :param env: evaluation env; ``None`` recovers the Minari dataset's eval env.
    :param config: an :class:`HDTConfig` (e.g. :meth:`HDTConfig.paper`); ``None``: the
        defaults. Keyword hyper-parameters given beside it override its fields (the object
        itself is not changed); another agent's config (a ``DTConfig``) is a ``TypeError``.
    :param seed: random seed.
    :param device: ``"auto"``, ``"cpu"`` or ``"cuda"``.
    :param verbose: 1 prints training logs.
    :param tensorboard_log: TensorBoard folder.
    :param hyperparameters: fields of :class:`HDTConfig` (``batch_size``, ``context_length``,
        ``learning_rate``, ``warmup_steps``, ``embed_dim``, ``subgoal_method``, ...), alone or
        over ``config``'s. The other options are :class:`~hdt_agent.base.OfflineAgent`'s.

    Example::

        agent = HDTAgent.from_minari("hdt/pointmaze/umaze-v0", seed=0, warmup_steps=500)
        agent.learn(5_000, progress_bar=True)
        mean, std = evaluate_policy(agent, agent.get_env(), n_eval_episodes=20)

        paper = HDTAgent(dataset, config=HDTConfig.paper(), seed=0)  # the paper's HDT
    """

    config_class = HDTConfig
    default_log_name = "HDT"
    action_networks = ("low_level",)

    @property
    def uses_returns(self) -> bool:
        """Whether a level reads returns-to-go: the low level (``use_returns``, the paper's HDT
        with desired returns) or the high level (``high_level_returns``)."""
        return self.config.use_returns or self.config.high_level_returns

    @property
    def subgoal_dim(self) -> int:
        """Width of a sub-goal: ``len(subgoal_dims)``, or the flat observation's width."""
        dims = self.config.subgoal_dims
        return int(self.state_mean.shape[0]) if dims is None else len(dims)

    def _subgoal_part(self, states: torch.Tensor) -> torch.Tensor:
        """The sub-goal dimensions of states (..., obs_dim)."""
        dims = self.config.subgoal_dims
        return states if dims is None else states[..., dims]

    def _build_networks(self) -> dict[str, torch.nn.Module]:
        obs_dim = int(self.state_mean.shape[0])
        check_dims(self.config, obs_dim)
        goal_dim = self.subgoal_dim
        act_dim = action_width(self.action_space)
        trunk = self._trunk_config()
        low_tokens = self._policy_tokens(self._context_widths())
        low_tokens.pop("goal", None)  # the goal is the high level's alone
        if not self.config.use_returns:
            del low_tokens["rtg"]
        high_tokens = {"state": obs_dim, "subgoal": goal_dim}
        if self.config.high_level_returns:
            high_tokens = {"rtg": 1, **high_tokens}
        if self.config.past_subgoals == "remove":
            del high_tokens["subgoal"]
        if self.config.goal_dims is not None:
            high_tokens = {"goal": len(self.config.goal_dims), **high_tokens}
        return {
            "high_level": TokenSequenceModel(high_tokens, "state", goal_dim, trunk),
            "low_level": TokenSequenceModel(low_tokens, "state", act_dim, trunk,
                                            **action_bounds(self.action_space)),
        }

    @functools.cached_property
    def subgoal_rule(self) -> tuple[str, dict[str, Any], str]:
        """How this agent labels its training data: ``(subgoal_method, subgoal_options,
        high_level_steps)``, the config's, with ``"auto"`` chosen from the training data's
        rewards (:func:`~hdt_agent.subgoals.auto_labels` of ``data_stats``' reward shares).
        Read once: the config and the data's statistics are fixed at construction.

        :raises ValueError: for ``subgoal_options`` the chosen method does not take.
        """
        method, options = self.config.subgoal_method, dict(self.config.subgoal_options)
        steps = self.config.high_level_steps
        if "auto" not in (method, steps):
            return method, options, steps
        share = self.data_stats.varied_reward_share
        positive = self.data_stats.positive_reward_share
        if share is None or positive is None:  # only a hand-made file says "auto" without
            raise ValueError("'auto' sub-goal labels need the data's reward shares "
                             "(data_stats.varied_reward_share, positive_reward_share)")
        auto_method, auto_options, auto_steps = auto_labels(share, positive)
        if method == "auto":
            accepted = inspect.signature(SELECTORS[auto_method]).parameters
            unknown = sorted(set(options) - set(accepted))
            if unknown:
                raise ValueError(
                    f"subgoal_options {unknown} do not apply to {auto_method!r}, the 'auto' "
                    f"labels of this data ({share:.1%} of its steps earn another reward "
                    f"than most); "
                    f"name a subgoal_method to use them")
            method, options = auto_method, {**auto_options, **options}
        return method, options, auto_steps if steps == "auto" else steps

    def _subgoal_labels(self, data: TrajectoryDataset) -> np.ndarray:
        method, options, steps = self.subgoal_rule
        if self.verbose >= 1 and "auto" in (self.config.subgoal_method,
                                            self.config.high_level_steps):
            stats = self.data_stats
            print(f"Sub-goal labels: {method} {options}, the high level learning from {steps} "
                  f"steps (auto: {stats.varied_reward_share:.1%} of the steps earn another "
                  f"reward than most, {stats.positive_reward_share:.1%} a positive one)")
        return data.subgoal_indices(method, **options)

    def _goal_labels(self, data: TrajectoryDataset) -> np.ndarray | None:
        return None if self.config.goal_dims is None else data.subgoal_indices("final")

    def _make_sampler(self, data: TrajectoryDataset, **labels: Any) -> WindowSampler:
        # The least episode return the high level learns from: with high_level_top_share,
        # that of the best share of the episodes of the data it samples.
        self._high_level_min_return = float(np.quantile(
            data.episode_returns(), 1.0 - self.config.high_level_top_share, method="higher"))
        return super()._make_sampler(data, **labels)

    def _data_stats(self, data: TrajectoryDataset, config: HDTConfig, env: Any) -> DataStats:
        stats = dataclasses.replace(
            super()._data_stats(data, config, env),
            varied_reward_share=varied_reward_share(data.rewards),
            positive_reward_share=float(np.mean(np.asarray(data.rewards) > 0)))
        check_dims(config, data.obs_dim)
        if config.goal_dims is None:
            return stats
        goal = config.goal if config.goal is not None else rewarded_goal(data, config.goal_dims)
        return dataclasses.replace(stats, goal=tuple(float(v) for v in goal))

    def _goal_offset(self, states: torch.Tensor, goals: torch.Tensor) -> torch.Tensor:
        """The high level's goal token: the normalised goal's offset from the states, in
        ``goal_dims`` (zero on padded steps, where both are zero)."""
        return goals - states[..., self.config.goal_dims]

    def _level_batches(self, batch: Batch, training: bool = True) -> dict[str, LevelBatch]:
        timesteps = self._model_timesteps(batch.timesteps, batch.mask)
        high_mask = batch.mask
        if self.subgoal_rule[2] == "rewarded":
            high_mask = batch.mask & (batch.returns_to_go[..., 0] > 0)
        if self.config.high_level_top_share < 1.0:
            high_mask = high_mask & (batch.episode_returns >= self._high_level_min_return)[:, None]
        subgoals = self._subgoal_part(batch.subgoals)
        high_inputs = {"rtg": batch.returns_to_go, "state": batch.states, "subgoal": subgoals}
        if self.config.goal_dims is not None:
            high_inputs["goal"] = self._goal_offset(
                batch.states, batch.goals[..., self.config.goal_dims])
        # Teacher forcing: the low level learns from the labelled sub-goals, not predictions.
        low_inputs = self._low_level_inputs(
            {"rtg": batch.returns_to_go, "subgoal": subgoals, "state": batch.states,
             "action": batch.actions}, training)
        return {
            "high_level": LevelBatch(
                {k: high_inputs[k] for k in self._token_model("high_level").token_names},
                timesteps, subgoals, high_mask, batch.mask),
            "low_level": LevelBatch(low_inputs, timesteps, batch.actions, batch.mask,
                                    batch.mask),
        }

    def _low_level_inputs(self, fields: dict[str, torch.Tensor],
                          training: bool = False) -> dict[str, torch.Tensor]:
        """The low level's tokens from a window's fields: past actions as configured, and the
        sub-goal as the state itself or, with ``relative_subgoal``, as its offset from the
        state (zero on padded steps, where both are zero)."""
        inputs = dict(fields)
        inputs["action"] = self._past_actions(fields["action"], training)
        if self.config.relative_subgoal:
            inputs["subgoal"] = fields["subgoal"] - self._subgoal_part(fields["state"])
        return {k: inputs[k] for k in self._token_model("low_level").token_names}

    def _in_subgoal(self, state_dims: list[int]) -> list[int]:
        """Where the state dimensions ``state_dims`` lie in a sub-goal vector."""
        dims = self.config.subgoal_dims
        return list(state_dims) if dims is None else [dims.index(d) for d in state_dims]

    def _snapped(self, states: torch.Tensor, subgoal: torch.Tensor, goal_offset: torch.Tensor,
                 dims: list[int]) -> torch.Tensor:
        """``subgoal`` (n, subgoal_dim) with its goal dimensions ``dims`` set to the goal's where
        the goal lies nearer the state than the proposal does (distances in the data's units)."""
        where = self._in_subgoal(dims)
        std = self.state_std[dims]
        proposal_offset = subgoal[:, where] - states[:, dims]
        nearer = (goal_offset * std).norm(dim=1) < (proposal_offset * std).norm(dim=1)
        snapped = subgoal.clone()
        snapped[:, where] = torch.where(nearer[:, None], states[:, dims] + goal_offset,
                                        subgoal[:, where])
        return snapped

    def _at_rest(self, fields: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
        """``fields`` with the sub-goals' ``rest_dims`` set to zero (in the dataset's units,
        so ``-mean / std`` normalised); the context itself keeps the high level's proposals."""
        rest = self.config.rest_dims
        if rest is None:
            return fields
        subgoal = fields["subgoal"].clone()
        subgoal[..., self._in_subgoal(rest)] = -self.state_mean[rest] / self.state_std[rest]
        return {**fields, "subgoal": subgoal}

    def _context_widths(self) -> dict[str, int]:
        obs_dim = int(self.state_mean.shape[0])
        widths = {"rtg": 1, "subgoal": self.subgoal_dim, "state": obs_dim,
                  "action": action_width(self.action_space)}
        if self.config.goal_dims is not None:
            widths["goal"] = len(self.config.goal_dims)
        return widths

    def _propose_subgoal(self, context: RolloutContext, states: torch.Tensor,
                         returns_to_go: torch.Tensor | None = None) -> torch.Tensor:
        """Push the new states (with their returns-to-go when a level reads them) and let the
        high level fill in their sub-goals."""
        if returns_to_go is None and self.config.high_level_returns:
            returns_to_go = self._next_returns_to_go(context)  # predict_subgoal's
        fields = {"state": states}
        if returns_to_go is not None:
            fields["rtg"] = returns_to_go
        dims = self.config.goal_dims
        if dims is not None:
            goal = torch.as_tensor(self.data_stats.goal, device=states.device)
            goal = (goal - self.state_mean[dims]) / self.state_std[dims]
            fields["goal"] = self._goal_offset(states, goal.expand(len(states), -1))
        context.push(**fields)
        subgoal = self._predict_current("high_level", context, context.fields)
        if self.config.snap_to_goal and dims is not None:  # HDTConfig: snapping needs goal_dims
            subgoal = self._snapped(states, subgoal, fields["goal"], dims)
        context.set_last("subgoal", subgoal)
        return subgoal

    def _act(self, context: RolloutContext, states: torch.Tensor) -> torch.Tensor:
        returns_to_go = self._next_returns_to_go(context) if self.uses_returns else None
        self._propose_subgoal(context, states, returns_to_go)
        return self._follow_subgoal(context)

    def _follow_subgoal(self, context: RolloutContext) -> torch.Tensor:
        """The low level's actions for the current step, whose state and sub-goal are in
        ``context``; they are written into it."""
        actions = self._chosen_actions(self._predict_current(
            "low_level", context, self._low_level_inputs(self._at_rest(context.fields))))
        context.set_last("action", actions)
        return actions

    def predict_subgoal(
        self,
        observation: Any,
        state: RolloutContext | None = None,
        episode_start: np.ndarray | None = None,
        reward: float | np.ndarray | None = None,
    ) -> tuple[np.ndarray, RolloutContext]:
        """The high level's sub-goal for ``observation``: a flat observation vector, or its
        ``subgoal_dims`` when the config names them.

        Only the high level runs (sub-goals never depend on actions), so this costs about half
        of :meth:`predict`. The context's actions stay empty: advance one context with either
        ``predict`` or ``predict_subgoal``, not both.

        :param observation: one observation or a batch, as for :meth:`predict`.
        :param state: the context from the previous call (``None``: the agent's own).
        :param episode_start: per env, True where a new episode begins.
        :param reward: with ``high_level_returns``, what the previous step earned (per env when
            batched), which counts the returns-to-go down; without it they stay where they
            are (a warning says so). Unused otherwise.
        :return: ``(subgoals, state)``: in the dataset's units (de-normalised), flattened like
            the observation space; (subgoal_dim,) unbatched, (n, subgoal_dim) batched.
        """
        with self._given_rewards(reward):
            subgoal, context, batched = self._advance(observation, state, episode_start,
                                                      self._propose_subgoal)
        std, mean = self._subgoal_part(self.state_std), self._subgoal_part(self.state_mean)
        subgoals = (subgoal * std + mean).cpu().numpy()
        return (subgoals if batched else subgoals[0]), context
