"""Offline sub-goal labelling: which later state of an episode each step should aim for.

Every selector takes the T rewards of one episode and returns ``T`` integer indices into the
episode's ``T + 1`` observations (Minari's convention: ``rewards[t]`` is earned on the transition
``s_t -> s_{t+1}``). Entry ``i`` is the index of step ``i``'s sub-goal state and always lies in
``(i, T]``, so the final observation ``s_T`` is a valid sub-goal.

The paper's rule (section 4.2, ``"reward_rate"``) picks, from state ``i``, the later state ``j``
maximising the reward earned per step on the way there::

    W(j) = sum(rewards[i:j]) / (j - i),    j in (i, T]

With prefix sums ``P`` (``P[0] = 0``, ``P[j] = sum(rewards[:j])``) that is the steepest slope from
the point ``(i, P[i])`` to a point ``(j, P[j])`` on its right. The steepest such point is the
neighbour of ``(i, P[i])`` on the upper convex hull of the points ``i..T``, so one right-to-left
sweep with a stack labels a whole episode in O(T) amortised time instead of the authors' O(T^3).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

__all__ = [
    "SubgoalSelector",
    "SELECTORS",
    "label_subgoals",
    "resolve_selector",
    "reward_rate",
    "reward_rate_hindsight",
    "fixed_horizon",
    "final_state",
    "SPARSE_SHARE",
    "AUTO_LABELS",
    "varied_reward_share",
    "auto_labels",
]


# A sub-goal selector: ``(rewards, **options) -> indices`` with indices in ``(i, T]``. Each
# selector takes its own keyword options, which no Protocol can list for all of them.
SubgoalSelector = Callable[..., np.ndarray]


def _steepest_successors(rewards: np.ndarray) -> np.ndarray:
    """For every step i, the nearest j in (i, T] maximising (P[j] - P[i]) / (j - i).

    Sweeps i from T-1 down to 0 keeping the upper hull of the points (j, P[j]), j > i, on a
    stack whose top is the nearest point. The top is popped while the point behind it gives a
    strictly steeper slope from i; on equal slopes the nearer point stays, so ties go to the
    nearest j (the slope along a concave chain only stays flat at its maximum).
    """
    T = len(rewards)
    prefix = np.concatenate(([0.0], np.cumsum(rewards, dtype=np.float64))).tolist()
    successor = [0] * T
    stack = [T]  # indices j; stack[-1] is the nearest hull point
    for i in range(T - 1, -1, -1):
        p_i = prefix[i]
        top = stack[-1]
        while len(stack) > 1:
            below = stack[-2]
            # slope(i, below) > slope(i, top), cross-multiplied (both denominators positive).
            if (prefix[below] - p_i) * (top - i) > (prefix[top] - p_i) * (below - i):
                stack.pop()
                top = below
            else:
                break
        successor[i] = top
        stack.append(i)
    return np.asarray(successor, dtype=np.int64)


def reward_rate(rewards: np.ndarray, *, hold: bool = True,
                max_steps: int | None = None) -> np.ndarray:
    """The paper's selector: the later state with the highest reward per step to reach it.

    :param rewards: the episode's T rewards.
    :param hold: ``True`` (the authors' segmentation): the sub-goal ``j`` chosen from state ``i``
        is held by every state ``i..j-1`` and labelling restarts at ``j``, giving piecewise
        constant milestones. ``False`` labels every state independently.
    :param max_steps: ``None`` (the paper): no limit. Otherwise no sub-goal lies more than this
        many steps ahead: the label from ``i`` is ``min(j, i + max_steps)``, a state on the way
        to the rule's choice ``j`` (with ``hold``, milestones at most ``max_steps`` apart). On
        sparse data the rule's choice can be a whole maze away; a waypoint is easier to follow.
    :return: int64 array of length T with entries in ``(i, T]``; ties go to the nearest state.

    >>> reward_rate(np.array([0, 1, 0, 0, 1.0])).tolist()
    [2, 2, 5, 5, 5]
    >>> reward_rate(np.array([0, 0, 2, 0, 0, 3.0])).tolist()
    [6, 6, 6, 6, 6, 6]
    >>> reward_rate(np.array([0, 0, 2, 0, 0, 3.0]), hold=False).tolist()
    [6, 3, 3, 6, 6, 6]
    """
    successor = _steepest_successors(rewards)
    if max_steps is not None:
        if isinstance(max_steps, bool) or not isinstance(max_steps, (int, np.integer)) \
                or max_steps < 1:
            raise ValueError(f"max_steps must be None or an int >= 1, got {max_steps!r}")
        successor = np.minimum(successor, np.arange(len(successor)) + max_steps)
    if not hold:
        return successor
    labels = np.empty_like(successor)
    i, T = 0, len(rewards)
    while i < T:
        j = successor[i]
        labels[i:j] = j
        i = j
    return labels


def reward_rate_hindsight(rewards: np.ndarray, *, fallback: str | int = "final",
                          hold: bool = True, max_steps: int | None = None,
                          seed: int | Sequence[int] = 0) -> np.ndarray:
    """The paper's rule where reward is still to come, a hindsight state where none is.

    On sparse data most steps have no reward ahead (``zoo/results/hierarchy/``), and there
    the paper's rule gives every step the next state: a label that says nothing.
    This selector keeps :func:`reward_rate`'s label on every step whose reward-to-go
    ``sum(rewards[i:])`` is positive and gives the others a state the episode really reached:
    its final observation (``fallback="final"``; in D4RL maze2d data, the planner's own target),
    a uniformly random later state (``"future"``, hindsight experience replay's strategy of that
    name: sub-goals at every range, drawn with ``seed``), or the state ``fallback`` steps ahead
    (an int, capped at the final observation). With
    non-negative rewards the rewarded steps are a prefix of the episode, and their labels are
    exactly :func:`reward_rate`'s.

    :param rewards: the episode's T rewards.
    :param fallback: ``"final"``, ``"future"`` or a horizon >= 1 for steps with no reward
        ahead.
    :param hold: as for :func:`reward_rate`.
    :param max_steps: as for :func:`reward_rate`, on the steps with reward ahead.
    :param seed: seeds the ``"future"`` draws (the same rewards and seed give the same labels;
        :meth:`TrajectoryDataset.subgoal_indices` passes ``[seed, episode]``).
    :return: int64 array of length T with entries in ``(i, T]``.

    >>> reward_rate_hindsight(np.array([0, 1, 0, 0, 0.0])).tolist()
    [2, 2, 5, 5, 5]
    >>> reward_rate_hindsight(np.array([0, 1, 0, 0, 0.0]), fallback=1).tolist()
    [2, 2, 3, 4, 5]
    """
    rewards = np.asarray(rewards, dtype=np.float64)
    if fallback == "final":
        hindsight = final_state(rewards)
    elif fallback == "future":
        T = len(rewards)
        steps = np.arange(T)
        draws = np.random.default_rng(seed).random(T)
        hindsight = steps + 1 + (draws * (T - steps)).astype(np.int64)
    elif isinstance(fallback, (int, np.integer)) and not isinstance(fallback, bool):
        hindsight = fixed_horizon(rewards, horizon=int(fallback))
    else:
        raise ValueError(f"fallback must be 'final', 'future' or a horizon >= 1, got "
                         f"{fallback!r}")
    reward_to_go = np.cumsum(rewards[::-1])[::-1]
    rewarded = reward_to_go > 0
    if not rewarded.any():
        return hindsight
    labels = reward_rate(rewards, hold=hold, max_steps=max_steps)
    return np.where(rewarded, labels, hindsight)


def fixed_horizon(rewards: np.ndarray, *, horizon: int = 10) -> np.ndarray:
    """The state ``horizon`` steps ahead, capped at the final observation: ``min(i + k, T)``.

    >>> fixed_horizon(np.zeros(4), horizon=2).tolist()
    [2, 3, 4, 4]
    """
    if horizon < 1:
        raise ValueError(f"horizon must be >= 1, got {horizon}")
    T = len(rewards)
    return np.minimum(np.arange(T, dtype=np.int64) + horizon, T)


def final_state(rewards: np.ndarray) -> np.ndarray:
    """The episode's final observation ``s_T`` for every step (goal-conditioned BC's choice)."""
    return np.full(len(rewards), len(rewards), dtype=np.int64)


SELECTORS: dict[str, SubgoalSelector] = {
    "reward_rate": reward_rate,
    "reward_rate_hindsight": reward_rate_hindsight,
    "fixed_horizon": fixed_horizon,
    "final": final_state,
}


def resolve_selector(method: str | SubgoalSelector) -> SubgoalSelector:
    """The selector ``method`` names (a key of :data:`SELECTORS`), or ``method`` if callable.

    :raises ValueError: for an unknown name, listing the known ones.
    """
    if callable(method):
        return method
    if method in SELECTORS:
        return SELECTORS[method]
    raise ValueError(f"unknown sub-goal method {method!r}; choose one of {sorted(SELECTORS)}")


def label_subgoals(
    rewards: np.ndarray, method: str | Callable[..., np.ndarray] = "reward_rate", **options
) -> np.ndarray:
    """Label one episode: the index (into its T+1 observations) of each step's sub-goal.

    :param rewards: 1-D array of the episode's T rewards (``rewards[t]`` earned on s_t -> s_t+1).
    :param method: a name from :data:`SELECTORS` (``"reward_rate"``,
        ``"reward_rate_hindsight"``, ``"fixed_horizon"``, ``"final"``) or a callable
        ``(rewards, **options) -> indices``.
    :param options: passed to the selector, e.g. ``hold=False`` or ``horizon=25``.
    :return: int64 array of length T; entry i lies in ``(i, T]``.

    >>> label_subgoals(np.array([0.0, 1.0, 0.0])).tolist()
    [2, 2, 3]
    """
    rewards = np.asarray(rewards, dtype=np.float64)
    if rewards.ndim != 1:
        raise ValueError(f"rewards must be 1-D (one episode), got shape {rewards.shape}")
    if len(rewards) == 0:
        raise ValueError("an episode needs at least one reward to be labelled")
    if not np.all(np.isfinite(rewards)):
        step = int(np.flatnonzero(~np.isfinite(rewards))[0])
        raise ValueError(f"reward at step {step} is not finite ({rewards[step]})")
    selector = resolve_selector(method)
    labels = np.asarray(selector(rewards, **options), dtype=np.int64)
    T = len(rewards)
    steps = np.arange(T)
    if labels.shape != (T,) or np.any(labels <= steps) or np.any(labels > T):
        raise ValueError(
            f"sub-goal selector {getattr(selector, '__name__', selector)!r} must return {T} "
            f"indices with labels[i] in (i, {T}]"
        )
    return labels


# "auto" labels (HDTConfig's default) read the data's rewards: sparse rewards, where most steps
# earn the same (a maze's 0 away from the goal) and some earn more, get the maze recipe's
# labels; dense ones (a locomotion task's, a kitchen's count of tasks done) and data without a
# positive reward (demonstrations without rewards, penalties until the goal) labels a fixed
# number of steps ahead. Measured in zoo/results/defaults/ and zoo/results/locomotion/: the
# paper's reward-rate labels on dense rewards lie near the episode's end, where the reward per
# step is highest, and fixed-horizon labels on a maze point nowhere.
SPARSE_SHARE = 0.5  # below this share of varied steps, the rewards are sparse
AUTO_LABELS: dict[str, tuple[str, dict[str, int], str]] = {
    # (subgoal_method, subgoal_options, high_level_steps)
    "sparse": ("reward_rate_hindsight", {"fallback": 25}, "rewarded"),
    "dense": ("fixed_horizon", {"horizon": 10}, "all"),
}


def varied_reward_share(rewards: np.ndarray) -> float:
    """The share of steps whose reward is not the data's most common reward: near 0 for sparse
    rewards (a goal's 1 among 0s, or 0 among -1s), near 1 for dense ones.

    >>> varied_reward_share(np.array([0.0, 0.0, 0.0, 1.0]))
    0.25
    """
    rewards = np.asarray(rewards, dtype=np.float64).ravel()
    if not len(rewards):
        raise ValueError("no rewards to read")
    _, counts = np.unique(rewards, return_counts=True)
    return float(1.0 - counts.max() / len(rewards))


def auto_labels(varied_share: float, positive_share: float) -> tuple[str, dict[str, int], str]:
    """``(subgoal_method, subgoal_options, high_level_steps)`` (see :data:`AUTO_LABELS`) for
    data whose :func:`varied_reward_share` is ``varied_share`` and whose share of steps with a
    positive reward is ``positive_share``: sparse labels below :data:`SPARSE_SHARE` where some
    step earns a positive reward, dense ones otherwise.

    >>> auto_labels(0.08, 0.08)[0], auto_labels(1.0, 1.0)[0], auto_labels(0.0, 0.0)[0]
    ('reward_rate_hindsight', 'fixed_horizon', 'fixed_horizon')
    """
    sparse = varied_share < SPARSE_SHARE and positive_share > 0
    method, options, steps = AUTO_LABELS["sparse" if sparse else "dense"]
    return method, dict(options), steps
