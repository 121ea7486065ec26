"""The trajectory container every agent trains from.

Episodes are stored as a few concatenated arrays plus offsets, never as Python objects per step.

**The final observation.** Minari and imitation give T+1 observations for T actions. Here every
episode keeps all T+1 of them: step ``t`` of episode ``e`` acts from ``observations[obs_starts[e]
+ t]`` and the last one, ``s_T``, is never acted from but is a valid sub-goal target (the
labelling's index T). Per-step arrays (actions, rewards, terminations, truncations) hold T rows per
episode and start at ``step_starts[e]``. Sources with only one observation per step (D4RL-style
arrays) give ``next_observations`` for the last one, or it is repeated.
"""

from __future__ import annotations

import inspect
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, NamedTuple, TypeAlias

import numpy as np
from gymnasium import spaces

from hdt_agent.data.cache import ARRAYS, cache_folder, read_cached, write_cached
from hdt_agent.spaces import (
    ActionSpace,
    action_width,
    actions_within,
    check_action_space,
    encode_actions,
    flat_column_names,
    flat_dim,
    flatten_batch,
    infer_action_space,
    same_layout,
)
from hdt_agent.subgoals import label_subgoals, resolve_selector

if TYPE_CHECKING:  # Minari is imported only when a dataset is read from it
    from minari import MinariDataset

__all__ = ["DatasetLike", "Episode", "TrajectoryDataset", "load_minari_dataset"]

#: What the agents accept as demonstrations (:meth:`TrajectoryDataset.from_any`): a
#: :class:`TrajectoryDataset`, a local Minari dataset id or a ``minari.MinariDataset``, or a
#: list of imitation-style trajectories (objects or dicts with ``obs``, ``acts``, ``rews``,
#: ``terminal``).
DatasetLike: TypeAlias = "TrajectoryDataset | MinariDataset | str | Sequence[Any]"

_NORM_EPS = 1e-6


class Episode(NamedTuple):
    """One episode's view into a :class:`TrajectoryDataset` (no copies)."""

    observations: np.ndarray  # (T+1, obs_dim) float32, flattened
    actions: np.ndarray  # (T, act_dim) float32; one-hot rows for a Discrete space
    rewards: np.ndarray  # (T,) float32
    terminations: np.ndarray  # (T,) bool
    truncations: np.ndarray  # (T,) bool


def load_minari_dataset(dataset_id: str) -> MinariDataset:
    """Load a Minari dataset that is on disk, with an offline-friendly error when it is not.

    :param dataset_id: e.g. ``"hdt/pointmaze/medium-v0"`` or ``"D4RL/pointmaze/medium-v2"``.
    :raises FileNotFoundError: naming the id, the Minari root searched, how Minari finds its
        root, and the datasets that are there; for an ``hdt/...`` id (made by hdt-agent's zoo),
        also the command that makes it.
    """
    import minari
    from minari.storage.datasets_root_dir import get_dataset_path

    try:
        return minari.load_dataset(dataset_id, download=False)
    except FileNotFoundError:
        local = sorted(minari.list_local_datasets())
        # hdt/ ids are the zoo's local datasets; the core names its command, never imports it.
        make = (f"Make it with `python -m hdt_agent.zoo datasets make {dataset_id}`. "
                if dataset_id.startswith("hdt/") else "")
        raise FileNotFoundError(
            f"Minari dataset {dataset_id!r} is not on disk (looked in {get_dataset_path()}). "
            f"{make}hdt-agent never downloads datasets, and this machine may have no internet: "
            "copy the dataset into that folder, or set MINARI_DATASETS_PATH to the folder that "
            "holds it (Minari reads datasets from MINARI_DATASETS_PATH, else "
            f"~/.minari/datasets). Local datasets: {local or 'none'}."
        ) from None


def _check_finite(name: str, values: np.ndarray, starts: np.ndarray,
                  columns: list[str] | None = None) -> None:
    """Raise naming the field (the Dict key, with ``columns``), episode and step of the first
    NaN or inf in ``values``, whose episode ``e`` starts at row ``starts[e]``."""
    finite = np.isfinite(values.reshape(len(values), -1))
    bad = ~finite.all(axis=1)
    if bad.any():
        row = int(np.flatnonzero(bad)[0])
        if columns is not None:
            name = columns[int(np.flatnonzero(~finite[row])[0])]
        episode = int(np.searchsorted(starts, row, side="right") - 1)
        raise ValueError(
            f"{name} contain NaN or inf: episode {episode}, step {row - starts[episode]}"
        )


def _as_flags(name: str, values: Any, where: str = "") -> np.ndarray:
    """Termination or truncation flags as bools; NaN or values other than 0/1 are an error
    (``np.asarray(nan, bool)`` would silently be True)."""
    array = np.asarray(values)
    if array.dtype != bool:
        numeric = array.dtype.kind in "biuf"
        if not numeric or not np.isin(array, (0, 1)).all():
            raise ValueError(f"{where}{name} must be booleans (or 0/1), got values like "
                             f"{array.reshape(-1)[:5].tolist()}")
    return array.astype(bool)


@dataclass(frozen=True, eq=False)
class TrajectoryDataset:
    """Episodes of flattened observations, actions and rewards in concatenated arrays.

    Build one with :meth:`from_minari`, :meth:`from_trajectories`, :meth:`from_arrays` or
    :meth:`from_episodes`; the constructor itself takes the concatenated arrays and validates
    them.

    :param observations: ``(sum(T_e + 1), obs_dim)`` float32, each episode's T+1 observations.
    :param actions: ``(sum(T_e), act_dim)`` float32: a Box's flattened, a Discrete's one-hot
        (``act_dim`` is :func:`~hdt_agent.spaces.action_width`).
    :param rewards: ``(sum(T_e),)`` float32; ``rewards[t]`` earned on ``s_t -> s_{t+1}``.
    :param terminations: ``(sum(T_e),)`` bool.
    :param truncations: ``(sum(T_e),)`` bool.
    :param episode_lengths: ``(E,)`` int64, the T of each episode (>= 1).
    :param observation_space: the original (possibly Dict) observation space.
    :param action_space: a Box or Discrete action space.
    :param source: what the data came from (a ``MinariDataset`` when it did), not saved.
    """

    observations: np.ndarray
    actions: np.ndarray
    rewards: np.ndarray
    terminations: np.ndarray
    truncations: np.ndarray
    episode_lengths: np.ndarray
    observation_space: spaces.Space
    action_space: ActionSpace
    source: Any = None
    step_starts: np.ndarray = field(init=False, repr=False)
    obs_starts: np.ndarray = field(init=False, repr=False)
    state_mean: np.ndarray = field(init=False, repr=False)
    state_std: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        check_action_space(self.action_space)
        lengths = np.asarray(self.episode_lengths, dtype=np.int64)
        if lengths.ndim != 1 or len(lengths) == 0:
            raise ValueError("the dataset is empty: it needs at least one episode")
        if np.any(lengths < 1):
            episode = int(np.flatnonzero(lengths < 1)[0])
            raise ValueError(f"episode {episode} has no steps (every episode needs T >= 1)")
        n_steps, n_obs = int(lengths.sum()), int(lengths.sum()) + len(lengths)
        obs_dim, act_dim = flat_dim(self.observation_space), action_width(self.action_space)
        expected = {
            "observations": (self.observations, (n_obs, obs_dim)),
            "actions": (self.actions, (n_steps, act_dim)),
            "rewards": (self.rewards, (n_steps,)),
            "terminations": (self.terminations, (n_steps,)),
            "truncations": (self.truncations, (n_steps,)),
        }
        for name, (array, shape) in expected.items():
            if np.shape(array) != shape:
                raise ValueError(
                    f"{name} has shape {np.shape(array)}, expected {shape} for "
                    f"{len(lengths)} episodes of {n_steps} steps (T+1 observations each)"
                )
        step_starts = np.concatenate(([0], np.cumsum(lengths)))
        set_ = object.__setattr__  # frozen dataclass: derived fields are set once, here
        set_(self, "episode_lengths", lengths)
        set_(self, "step_starts", step_starts)
        set_(self, "obs_starts", step_starts[:-1] + np.arange(len(lengths)))
        obs_starts_all = np.concatenate(([0], np.cumsum(lengths + 1)))
        _check_finite("observations", self.observations, obs_starts_all,
                      None if isinstance(self.observation_space, spaces.Box)
                      else flat_column_names(self.observation_space))
        _check_finite("actions", self.actions, step_starts)
        _check_finite("rewards", self.rewards, step_starts)
        if isinstance(self.action_space, spaces.Discrete):
            self._check_actions_within(self.action_space, "the action space")
        mean = self.observations.mean(axis=0, dtype=np.float64)
        std = self.observations.std(axis=0, dtype=np.float64) + _NORM_EPS
        set_(self, "state_mean", mean.astype(np.float32))
        set_(self, "state_std", std.astype(np.float32))

    # ------------------------------------------------------------------ constructors

    @classmethod
    def from_episodes(
        cls,
        episodes: Sequence[Mapping[str, Any]],
        observation_space: spaces.Space,
        action_space: ActionSpace,
        source: Any = None,
    ) -> TrajectoryDataset:
        """Build from per-episode mappings with ``observations`` (T+1, raw: a Dict observation
        is a mapping of arrays), ``actions`` (T; a Discrete space's as integers), ``rewards``
        (T) and optional ``terminations`` / ``truncations`` (T, default all False)."""
        action_space = check_action_space(action_space)
        if len(episodes) == 0:
            raise ValueError("the dataset is empty: it needs at least one episode")
        obs: list[np.ndarray] = []
        acts: list[np.ndarray] = []
        rews: list[np.ndarray] = []
        terms: list[np.ndarray] = []
        truncs: list[np.ndarray] = []
        lengths: list[int] = []
        for index, episode in enumerate(episodes):
            rewards = np.asarray(episode["rewards"], dtype=np.float32).reshape(-1)
            T = len(rewards)
            try:
                flat = flatten_batch(observation_space, episode["observations"])
            except ValueError as error:
                raise ValueError(f"episode {index}: {error}") from error
            n_actions = len(np.asarray(episode["actions"]))
            if len(flat) != T + 1 or n_actions != T or T == 0:
                raise ValueError(
                    f"episode {index} has {len(flat)} observations, {n_actions} actions and {T} "
                    "rewards; expected T+1 observations for T actions and T rewards, with T >= 1"
                )
            try:
                actions = encode_actions(action_space, episode["actions"], T)
            except ValueError as error:
                raise ValueError(f"episode {index}: {error}") from error
            for name, out in (("terminations", terms), ("truncations", truncs)):
                flags = episode.get(name)
                flags = (np.zeros(T, bool) if flags is None
                         else _as_flags(name, flags, f"episode {index}: "))
                if flags.shape != (T,):
                    raise ValueError(f"episode {index}: {name} has shape {flags.shape}, want {T}")
                out.append(flags)
            obs.append(flat)
            acts.append(actions)
            rews.append(rewards)
            lengths.append(T)
        return cls(
            observations=np.concatenate(obs),
            actions=np.concatenate(acts),
            rewards=np.concatenate(rews),
            terminations=np.concatenate(terms),
            truncations=np.concatenate(truncs),
            episode_lengths=np.asarray(lengths),
            observation_space=observation_space,
            action_space=action_space,
            source=source,
        )

    @classmethod
    def from_any(cls, dataset: DatasetLike, observation_space: spaces.Space | None = None,
                 action_space: ActionSpace | None = None) -> TrajectoryDataset:
        """``dataset`` itself, or one read from a Minari dataset id, a ``MinariDataset`` or a
        list of imitation-style trajectories: what the agents accept as demonstrations.

        :param observation_space: with ``action_space``, the spaces of trajectories that carry
            none (an env's), as for :meth:`from_trajectories`; datasets keep their own.
        """
        if isinstance(dataset, TrajectoryDataset):
            return dataset
        if isinstance(dataset, str) or hasattr(dataset, "iterate_episodes"):
            return cls.from_minari(dataset)
        if isinstance(dataset, (list, tuple)):
            return cls.from_trajectories(dataset, observation_space, action_space)
        raise TypeError(f"cannot train from {type(dataset).__name__}: pass a Minari dataset id, "
                        "a MinariDataset, a TrajectoryDataset or a list of trajectories")

    @classmethod
    def from_minari(cls, dataset: MinariDataset | str) -> TrajectoryDataset:
        """Build from a local Minari dataset id or a ``minari.MinariDataset``; the arrays are
        cached after the first read (:mod:`hdt_agent.data.cache`).

        :raises FileNotFoundError: if the id is not on disk (no download is attempted).
        """
        if isinstance(dataset, str):
            dataset = load_minari_dataset(dataset)
        folder = cache_folder(dataset)
        cached = read_cached(folder)
        if cached is not None:
            return cls(**cached, observation_space=dataset.observation_space,
                       action_space=dataset.action_space, source=dataset)
        episodes = [
            {
                "observations": ep.observations,
                "actions": ep.actions,
                "rewards": ep.rewards,
                "terminations": ep.terminations,
                "truncations": ep.truncations,
            }
            for ep in dataset.iterate_episodes()
        ]
        data = cls.from_episodes(episodes, dataset.observation_space, dataset.action_space,
                                 source=dataset)
        write_cached(folder, {name: getattr(data, name) for name in ARRAYS})
        return data

    @classmethod
    def from_trajectories(
        cls,
        trajectories: Sequence[Any],
        observation_space: spaces.Space | None = None,
        action_space: ActionSpace | None = None,
    ) -> TrajectoryDataset:
        """Build from imitation-style trajectories (objects or dicts with ``obs`` (T+1),
        ``acts`` (T), ``rews`` (T), ``terminal``).

        ``terminal=True`` marks the last step as a termination. imitation also sets it on
        time-limit truncations, so treat it as "the episode ended" rather than a true terminal.
        Without spaces, they are inferred from the data: unbounded float32 observations;
        integer actions in a Discrete space, float ones in ``[-1, 1]`` when they all lie there,
        else in their observed range (:func:`~hdt_agent.spaces.infer_action_space`). An agent
        given an env passes the env's spaces here. A given action space must hold every
        recorded action.

        :raises TypeError: for actions that are neither a Box's nor a Discrete's (several
            integers or booleans per step), or an action space of another kind.
        :raises ValueError: for an action outside a given action space, naming its episode and
            step.
        """
        if len(trajectories) == 0:
            raise ValueError("the dataset is empty: it needs at least one trajectory")

        def get(traj: Any, key: str) -> Any:
            return traj[key] if isinstance(traj, Mapping) else getattr(traj, key)

        episodes = []
        for traj in trajectories:
            obs = get(traj, "obs")
            if hasattr(obs, "_d"):  # imitation's DictObs keeps its arrays in `_d`
                obs = dict(obs._d)
            T = len(np.asarray(get(traj, "acts")))
            terminations = np.zeros(T, bool)
            terminations[-1:] = bool(get(traj, "terminal"))
            rews = traj.get("rews") if isinstance(traj, Mapping) else getattr(traj, "rews", None)
            if rews is None:
                raise ValueError("trajectories need rewards (`rews`) for sub-goal labelling")
            episodes.append(
                {"observations": obs, "actions": get(traj, "acts"), "rewards": rews,
                 "terminations": terminations}
            )
        if observation_space is None:
            first = np.asarray(episodes[0]["observations"], dtype=np.float32)
            observation_space = spaces.Box(-np.inf, np.inf, first.shape[1:], np.float32)
        if action_space is None:
            action_space = infer_action_space(
                np.concatenate([np.asarray(e["actions"]) for e in episodes]))
        data = cls.from_episodes(episodes, observation_space, action_space, source=trajectories)
        data._check_actions_within(action_space)
        return data

    @classmethod
    def from_arrays(
        cls,
        observations: np.ndarray,
        actions: np.ndarray,
        rewards: np.ndarray,
        terminations: np.ndarray,
        truncations: np.ndarray | None = None,
        next_observations: np.ndarray | None = None,
        observation_space: spaces.Box | None = None,
        action_space: ActionSpace | None = None,
    ) -> TrajectoryDataset:
        """Build from D4RL-style flat arrays, one row per step.

        An episode ends after a step whose termination or truncation is set (and at the end of
        the arrays). Its final observation is ``next_observations`` of its last step when given;
        otherwise its last observation is repeated. Spaces not given are inferred as by
        :meth:`from_trajectories`.
        """
        observations = np.asarray(observations, dtype=np.float32)
        n = len(observations)
        if n == 0:
            raise ValueError("the dataset is empty: it needs at least one step")
        if action_space is None:
            action_space = infer_action_space(actions)
        terminations = _as_flags("terminations", terminations)
        truncations = (np.zeros(n, bool) if truncations is None
                       else _as_flags("truncations", truncations))
        for name, array in (("actions", actions), ("rewards", rewards),
                            ("terminations", terminations), ("truncations", truncations),
                            ("next_observations", next_observations)):
            if array is not None and len(array) != n:
                raise ValueError(f"{name} has {len(array)} rows, observations has {n}")
        ends = np.flatnonzero(terminations | truncations)
        if len(ends) == 0 or ends[-1] != n - 1:
            ends = np.append(ends, n - 1)
        starts = np.concatenate(([0], ends[:-1] + 1))
        finals = observations[ends] if next_observations is None else np.asarray(
            next_observations, np.float32)[ends]
        # Interleave each episode's final observation after its steps: T+1 rows per episode.
        obs_rows = np.insert(observations, ends + 1, finals, axis=0)
        if observation_space is None:
            observation_space = spaces.Box(-np.inf, np.inf, observations.shape[1:], np.float32)
        action_space = check_action_space(action_space)
        actions = encode_actions(action_space, actions, n)
        return cls(
            observations=obs_rows.reshape(len(obs_rows), -1),
            actions=actions,
            rewards=np.asarray(rewards, dtype=np.float32).reshape(n),
            terminations=terminations,
            truncations=truncations,
            episode_lengths=ends - starts + 1,
            observation_space=observation_space,
            action_space=action_space,
        )

    def with_spaces(self, observation_space: spaces.Space,
                    action_space: spaces.Space) -> TrajectoryDataset:
        """The same data under an env's spaces, checked against them.

        The arrays stay as they are (flat float32, what the networks read, whatever the
        observation space's dtype); the spaces become the given ones, so an agent built on the
        result acts in exactly that env.

        :param observation_space: must flatten to the same slots as the data's
            (:func:`~hdt_agent.spaces.same_layout`: the same shape, or the same Dict keys).
        :param action_space: a Box of the data's action shape that holds every recorded action
            (up to :data:`~hdt_agent.spaces.ACTION_TOLERANCE`), or the data's own Discrete space.
        :raises TypeError: for an action space neither Box nor Discrete.
        :raises ValueError: for another layout or shape, or an action outside the bounds,
            naming its episode and step.
        """
        action_space = check_action_space(action_space, "the env's action space")
        if not same_layout(observation_space, self.observation_space):
            raise ValueError(f"the env's observation space {observation_space} does not fit the "
                             f"data's observations ({self.observation_space})")
        discrete = (isinstance(space, spaces.Discrete) for space in (action_space,
                                                                     self.action_space))
        if any(discrete) and action_space != self.action_space:
            raise ValueError(f"the env's action space {action_space} is not the data's "
                             f"{self.action_space}")
        if action_space.shape != self.action_space.shape:
            raise ValueError(f"the env's action space {action_space} has shape "
                             f"{action_space.shape}; the data's actions have shape "
                             f"{self.action_space.shape}")
        self._check_actions_within(action_space)
        return TrajectoryDataset(self.observations, self.actions, self.rewards,
                                 self.terminations, self.truncations, self.episode_lengths,
                                 observation_space, action_space, source=self.source)

    def _check_actions_within(self, action_space: ActionSpace,
                              what: str = "the env's action space") -> None:
        outside = ~actions_within(action_space, self.actions)
        if outside.any():
            row = int(np.flatnonzero(outside)[0])
            episode = int(self.episode_of_step()[row])
            raise ValueError(
                f"action {self.actions[row].tolist()} at episode {episode}, step "
                f"{row - self.step_starts[episode]} lies outside {what} {action_space}")

    # ------------------------------------------------------------------ views

    @property
    def num_episodes(self) -> int:
        """Number of episodes."""
        return len(self.episode_lengths)

    @property
    def obs_dim(self) -> int:
        """Length of a flattened observation."""
        return self.observations.shape[1]

    @property
    def act_dim(self) -> int:
        """Length of an action."""
        return self.actions.shape[1]

    def __len__(self) -> int:
        """Number of transitions (steps) over all episodes."""
        return len(self.rewards)

    def episode(self, index: int) -> Episode:
        """A view of episode ``index``."""
        s, e = self.step_starts[index], self.step_starts[index + 1]
        o = self.obs_starts[index]
        return Episode(
            self.observations[o : o + (e - s) + 1],
            self.actions[s:e],
            self.rewards[s:e],
            self.terminations[s:e],
            self.truncations[s:e],
        )

    def episodes(self) -> Iterator[Episode]:
        """Iterate over all episodes in order."""
        for index in range(self.num_episodes):
            yield self.episode(index)

    def episode_of_step(self) -> np.ndarray:
        """``(len(self),)`` int64: the episode each step belongs to."""
        return np.repeat(np.arange(self.num_episodes), self.episode_lengths)

    def observation_rows(self) -> np.ndarray:
        """``(len(self),)`` int64: the row of each step's own observation in
        :attr:`observations` (each episode has one row more than steps, so step i of episode e
        is row i + e); the next observation is the row after it."""
        return np.arange(len(self)) + self.episode_of_step()

    def episode_returns(self) -> np.ndarray:
        """Undiscounted return of every episode, float64."""
        return np.add.reduceat(self.rewards.astype(np.float64), self.step_starts[:-1])

    def returns_to_go(self) -> np.ndarray:
        """Per step, the undiscounted reward from that step to the end of its episode."""
        rewards = self.rewards.astype(np.float64)
        episode_of_step = self.episode_of_step()
        # Reverse cumulative sum within episodes: total-to-end minus the part before the step.
        cumsum = np.cumsum(rewards)
        end_total = cumsum[self.step_starts[1:] - 1][episode_of_step]
        return (end_total - cumsum + rewards).astype(np.float32)

    def subgoal_indices(
        self, method: str | Callable[..., np.ndarray] = "reward_rate", **options
    ) -> np.ndarray:
        """Label every step with its sub-goal: a row index into :attr:`observations`.

        :param method: a selector name or callable, see :func:`hdt_agent.subgoals.label_subgoals`.
        :param options: the selector's options (``hold``, ``horizon``, ...). A selector that
            takes a ``seed`` draws episode ``k``'s labels with ``seed=[seed, k]`` (``seed``
            defaults to 0), so episodes of equal length get different draws.
        :return: ``(len(self),)`` int64; a step's sub-goal is a later observation of its episode.
        """
        selector = resolve_selector(method)
        try:
            seeded = "seed" in inspect.signature(selector).parameters
        except (TypeError, ValueError):  # a callable without a signature
            seeded = False
        base_seed = options.pop("seed", 0) if seeded else None
        labels = np.empty(len(self), dtype=np.int64)
        for index in range(self.num_episodes):
            s, e = self.step_starts[index], self.step_starts[index + 1]
            if seeded:
                options["seed"] = [base_seed, index]
            local = label_subgoals(self.rewards[s:e], method, **options)
            labels[s:e] = self.obs_starts[index] + local
        return labels

    def normalize(self, observations: np.ndarray) -> np.ndarray:
        """Flattened observations ``(..., obs_dim)`` to the dataset's normalised state scale."""
        return (observations - self.state_mean) / self.state_std

    def __repr__(self) -> str:
        return (
            f"TrajectoryDataset({self.num_episodes} episodes, {len(self)} steps, "
            f"obs_dim={self.obs_dim}, act_dim={self.act_dim})"
        )
