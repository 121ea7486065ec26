"""Property tests of ``predict``: contexts never leak across envs or episodes.

For random numbers of envs, random episode boundaries and random observations, the action a
batched call gives env i equals the action of a fresh single-env run fed only env i's
observations since its last episode start.
"""

import numpy as np
import pytest
from gymnasium import spaces
from hypothesis import given, settings
from hypothesis import strategies as st

from hdt_agent import HDTAgent, RolloutContext, TrajectoryDataset

K = 3  # short context, so histories longer than K roll over inside the examples
SPACE = spaces.Dict({"position": spaces.Box(-np.inf, np.inf, (2,)),
                     "velocity": spaces.Box(-np.inf, np.inf, (2,)),
                     "goal": spaces.Box(-np.inf, np.inf, (1,))})


@pytest.fixture(scope="module", params=[None, 2], ids=["sliding", "keep2"])
def agent(request):
    """Untrained (random weights), so its actions depend on every token of the context; with
    the sliding window and with a context that restarts from 2 steps (key/value cache)."""
    rng = np.random.default_rng(0)
    episodes = [{"observations": {k: rng.normal(size=(T + 1, *s.shape)) for k, s in SPACE.items()},
                 "actions": rng.uniform(-1, 1, (T, 2)), "rewards": rng.normal(size=T)}
                for T in (6, 9)]
    data = TrajectoryDataset.from_episodes(episodes, SPACE, spaces.Box(-1, 1, (2,)))
    return HDTAgent(data, seed=0, context_length=K, embed_dim=16, n_layers=2, dropout=0.0,
                    context_keep=request.param)


def observation(rng, n, key_order):
    """A batch of ``n`` Dict observations, keys in the given (arbitrary) order."""
    return {key: rng.normal(size=(n, *SPACE[key].shape)) * 3 for key in key_order}


def single_env_actions(agent, observations, starts):
    """Actions of one env run on its own, with a fresh context at each episode start."""
    actions, context = [], None
    for obs, start in zip(observations, starts, strict=True):
        if context is None or start:
            context = RolloutContext(1, K, agent._context_widths(), agent.device,
                                     keep=agent.context_keep)
        action, context = agent.predict(obs, state=context)
        actions.append(action)
    return np.array(actions)


@settings(max_examples=40, deadline=None)
@given(n_envs=st.integers(1, 4), steps=st.integers(1, 3 * K + 2), seed=st.integers(0, 2**16),
       own_context=st.booleans(), data=st.data())
def test_contexts_never_leak_across_envs_or_episodes(agent, n_envs, steps, seed, own_context,
                                                     data):
    rng = np.random.default_rng(seed)
    starts = np.array(data.draw(st.lists(st.lists(st.booleans(), min_size=n_envs,
                                                  max_size=n_envs),
                                         min_size=steps, max_size=steps)))
    starts[0] = True  # SB3 marks every env as starting on the first call
    orders = [data.draw(st.permutations(list(SPACE))) for _ in range(steps)]
    batches = [observation(rng, n_envs, order) for order in orders]

    agent.reset()
    state, batched = None, []
    for obs, start in zip(batches, starts, strict=True):
        # Either SB3's way (the state passed back) or the agent's own context (state=None).
        action, returned = agent.predict(obs, state=None if own_context else state,
                                         episode_start=start)
        state = returned
        batched.append(action)
    batched = np.array(batched)  # (steps, n_envs, 2)

    for i in range(n_envs):
        own = [{k: v[i] for k, v in obs.items()} for obs in batches]
        expected = single_env_actions(agent, own, starts[:, i])
        np.testing.assert_allclose(batched[:, i], expected, atol=1e-5, rtol=1e-5)


def test_history_changes_the_action(agent):
    """The property above can fail: with this agent a leaked history shows in the action."""
    rng = np.random.default_rng(1)
    history = [observation(rng, 1, list(SPACE)) for _ in range(K)]
    last = observation(rng, 1, list(SPACE))
    fresh, _ = agent.predict(last, state=RolloutContext(1, K, agent._context_widths(),
                                                        agent.device))
    context = RolloutContext(1, K, agent._context_widths(), agent.device)
    for obs in history:
        _, context = agent.predict(obs, state=context)
    after_history, _ = agent.predict(last, state=context)
    assert np.abs(fresh - after_history).max() > 1e-3


@settings(max_examples=20, deadline=None)
@given(n_envs=st.integers(1, 5), seed=st.integers(0, 2**16))
def test_batched_equals_unbatched_and_keeps_shapes(agent, n_envs, seed):
    rng = np.random.default_rng(seed)
    obs = observation(rng, n_envs, list(SPACE))
    actions, state = agent.predict(obs, state=None, episode_start=np.ones(n_envs, bool))
    assert actions.shape == (n_envs, 2) and state.n_envs == n_envs
    assert np.all(np.abs(actions) <= 1)
    for i in range(n_envs):
        agent.reset()
        single, _ = agent.predict({k: v[i] for k, v in obs.items()})
        assert single.shape == (2,)
        np.testing.assert_allclose(actions[i], single, atol=1e-5, rtol=1e-5)
