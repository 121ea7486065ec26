"""Sub-goal labelling against a brute-force reference and hand-computed cases."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hdt_agent.subgoals import (
    SELECTORS,
    fixed_horizon,
    label_subgoals,
    reward_rate,
    reward_rate_hindsight,
)


def brute_force_successor(rewards, max_steps=None):
    """For every i, the nearest j in (i, T] maximising sum(rewards[i:j]) / (j - i), then
    no further than i + max_steps."""
    T = len(rewards)
    out = []
    for i in range(T):
        scores = [sum(rewards[i:j]) / (j - i) for j in range(i + 1, T + 1)]
        j = i + 1 + int(np.argmax(scores))  # argmax returns the first (nearest) maximum
        out.append(j if max_steps is None else min(j, i + max_steps))
    return np.array(out)


def brute_force_hold(rewards, max_steps=None):
    successor = brute_force_successor(rewards, max_steps)
    labels, i = np.empty(len(rewards), int), 0
    while i < len(rewards):
        labels[i : successor[i]] = successor[i]
        i = successor[i]
    return labels


integer_rewards = st.lists(st.integers(-3, 3), min_size=1, max_size=60)
float_rewards = st.lists(
    st.floats(-10, 10, allow_nan=False, allow_infinity=False), min_size=1, max_size=60
)


@settings(max_examples=300, deadline=None)
@given(integer_rewards, st.booleans())
def test_reward_rate_equals_brute_force_with_ties(rewards, hold):
    # Small integers are exact in float64, so ties are real ties and indices must match.
    expected = brute_force_hold(rewards) if hold else brute_force_successor(rewards)
    np.testing.assert_array_equal(label_subgoals(np.array(rewards, float), hold=hold), expected)


@settings(max_examples=300, deadline=None)
@given(float_rewards)
def test_reward_rate_reaches_the_brute_force_maximum_on_floats(rewards):
    r = np.array(rewards)
    got = label_subgoals(r, hold=False)
    expected = brute_force_successor(rewards)
    for i, (j, k) in enumerate(zip(got, expected, strict=True)):
        scores = np.array([r[i:m].sum() / (m - i) for m in range(i + 1, len(r) + 1)])
        # Float rounding may reorder near-ties; the chosen W must still be the maximum ...
        assert scores[j - i - 1] == pytest.approx(scores.max(), rel=1e-9, abs=1e-9)
        # ... and where the maximum is clear, the index itself must match.
        if np.sum(np.isclose(scores, scores.max(), rtol=1e-9, atol=1e-9)) == 1:
            assert j == k


@settings(max_examples=300, deadline=None)
@given(integer_rewards, st.booleans(), st.integers(1, 8))
def test_reward_rate_max_steps_equals_brute_force(rewards, hold, max_steps):
    expected = (brute_force_hold(rewards, max_steps) if hold
                else brute_force_successor(rewards, max_steps))
    got = label_subgoals(np.array(rewards, float), hold=hold, max_steps=max_steps)
    np.testing.assert_array_equal(got, expected)
    assert np.all(got - np.arange(len(rewards)) <= max_steps)


def test_reward_rate_max_steps_by_hand():
    r = np.array([0, 0, 0, 0, 0, 1.0])
    assert reward_rate(r).tolist() == [6, 6, 6, 6, 6, 6]
    assert reward_rate(r, max_steps=2).tolist() == [2, 2, 4, 4, 6, 6]
    assert reward_rate(r, hold=False, max_steps=2).tolist() == [2, 3, 4, 5, 6, 6]
    assert reward_rate_hindsight(np.r_[r, 0, 0], max_steps=4, fallback=1).tolist() == \
        [4, 4, 4, 4, 6, 6, 7, 8]
    for bad in (0, 1.5, True):
        with pytest.raises(ValueError, match="max_steps"):
            reward_rate(r, max_steps=bad)


def brute_force_hindsight(rewards, fallback, hold):
    """reward_rate's brute-force label where sum(rewards[i:]) > 0, else the fallback state."""
    T = len(rewards)
    paper = brute_force_hold(rewards) if hold else brute_force_successor(rewards)
    return np.array([paper[i] if sum(rewards[i:]) > 0
                     else (T if fallback == "final" else min(i + fallback, T))
                     for i in range(T)])


@settings(max_examples=300, deadline=None)
@given(st.lists(st.integers(0, 2), min_size=1, max_size=60), st.booleans(),
       st.sampled_from(["final", 1, 3, 25]))
def test_reward_rate_hindsight_equals_brute_force(rewards, hold, fallback):
    # Non-negative integer rewards: the sparse setting the selector is for, exact in float64.
    expected = brute_force_hindsight(rewards, fallback, hold)
    got = label_subgoals(np.array(rewards, float), "reward_rate_hindsight", fallback=fallback,
                         hold=hold)
    np.testing.assert_array_equal(got, expected)


@settings(max_examples=200, deadline=None)
@given(integer_rewards, st.sampled_from(["final", 2]))
def test_reward_rate_hindsight_keeps_the_papers_labels_where_reward_lies_ahead(rewards, fallback):
    r = np.array(rewards, float)
    got = reward_rate_hindsight(r, fallback=fallback)
    rewarded = np.cumsum(r[::-1])[::-1] > 0
    np.testing.assert_array_equal(got[rewarded], reward_rate(r)[rewarded])
    assert np.all(got > np.arange(len(r))) and np.all(got <= len(r))


@settings(max_examples=100, deadline=None)
@given(st.lists(st.integers(0, 1), min_size=1, max_size=60), st.integers(0, 5))
def test_reward_rate_hindsight_future_draws_later_states_reproducibly(rewards, seed):
    r = np.array(rewards, float)
    got = label_subgoals(r, "reward_rate_hindsight", fallback="future", seed=seed)
    np.testing.assert_array_equal(
        got, reward_rate_hindsight(r, fallback="future", seed=seed))
    rewarded = np.cumsum(r[::-1])[::-1] > 0
    np.testing.assert_array_equal(got[rewarded], reward_rate(r)[rewarded])


def test_reward_rate_hindsight_future_is_uniform_over_later_states():
    # Step i of a reward-free episode of T steps gets each of s_{i+1} .. s_T with chance
    # 1 / (T - i): over many seeds, step 0 of a 4-step episode sees each of 1..4 about 25%.
    draws = np.array([reward_rate_hindsight(np.zeros(4), fallback="future", seed=s)[0]
                      for s in range(4000)])
    counts = np.bincount(draws, minlength=5)[1:] / len(draws)
    np.testing.assert_allclose(counts, 0.25, atol=0.03)


def test_reward_rate_hindsight_by_hand():
    # No reward at all: the final state everywhere (reward_rate would give the next state).
    assert reward_rate_hindsight(np.zeros(4)).tolist() == [4, 4, 4, 4]
    assert reward_rate(np.zeros(4)).tolist() == [1, 2, 3, 4]
    # Reward at step 2, then none: the milestone s_3, then the final state s_6.
    r = np.array([0, 0, 1, 0, 0, 0.0])
    assert reward_rate_hindsight(r).tolist() == [3, 3, 3, 6, 6, 6]
    assert reward_rate_hindsight(r, fallback=2).tolist() == [3, 3, 3, 5, 6, 6]
    with pytest.raises(ValueError, match="fallback must be .final., .future. or a horizon"):
        reward_rate_hindsight(r, fallback="last")
    with pytest.raises(ValueError, match="horizon must be >= 1"):
        reward_rate_hindsight(r, fallback=0)


def test_sparse_rewards_by_hand():
    r = np.array([0, 0, 0, 0, 0, 1, 1, 1.0])
    # From s_0 the best rate is 3/8 at the final state: every step aims at s_8.
    assert reward_rate(r).tolist() == [8] * 8
    # Independently: s_5 sees rate 1 at s_6, s_7 and s_8 and takes the nearest.
    assert reward_rate(r, hold=False).tolist() == [8, 8, 8, 8, 8, 6, 7, 8]


def test_milestones_by_hand():
    r = np.array([0, 1, 0, 0, 1.0])
    # s_0 -> s_2 at rate 1/2 beats s_5 at 2/5; from s_2 only the last reward is left.
    assert reward_rate(r).tolist() == [2, 2, 5, 5, 5]


def test_last_reward_counts():
    # The authors' code never counts the last step's reward; here s_3 is worth reaching.
    assert reward_rate(np.array([0, 0, 5.0]), hold=False).tolist() == [3, 3, 3]


@pytest.mark.parametrize("hold", [True, False])
def test_all_zeros_and_constant_take_the_next_state(hold):
    # Every j ties, so the nearest one wins.
    assert reward_rate(np.zeros(5), hold=hold).tolist() == [1, 2, 3, 4, 5]
    assert reward_rate(np.full(5, 2.0), hold=hold).tolist() == [1, 2, 3, 4, 5]


def test_single_step_episode():
    for method in SELECTORS:
        assert label_subgoals(np.array([0.3]), method).tolist() == [1]


def test_last_step_aims_at_final_observation():
    rng = np.random.default_rng(0)
    for method in SELECTORS:
        labels = label_subgoals(rng.normal(size=50), method)
        assert labels[-1] == 50


def test_other_selectors():
    assert fixed_horizon(np.zeros(5), horizon=3).tolist() == [3, 4, 5, 5, 5]
    assert label_subgoals(np.zeros(3), "final").tolist() == [3, 3, 3]
    assert label_subgoals(np.zeros(4), "fixed_horizon", horizon=1).tolist() == [1, 2, 3, 4]


def test_custom_callable_and_its_validation():
    def two_ahead(rewards):
        return np.minimum(np.arange(len(rewards)) + 2, len(rewards))

    assert label_subgoals(np.zeros(3), two_ahead).tolist() == [2, 3, 3]
    with pytest.raises(ValueError, match=r"labels\[i\] in \(i, 3\]"):
        label_subgoals(np.zeros(3), lambda r: np.arange(len(r)))


def test_bad_inputs():
    with pytest.raises(ValueError, match="unknown sub-goal method 'nope'"):
        label_subgoals(np.zeros(3), "nope")
    with pytest.raises(ValueError, match="at least one reward"):
        label_subgoals(np.zeros(0))
    with pytest.raises(ValueError, match="step 1 is not finite"):
        label_subgoals(np.array([0.0, np.nan]))
    with pytest.raises(ValueError, match="horizon must be >= 1"):
        fixed_horizon(np.zeros(3), horizon=0)
