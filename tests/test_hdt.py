"""HDTAgent end to end with real SB3, Minari and PointMaze objects."""

import dataclasses
import warnings

import gymnasium as gym
import numpy as np
import pytest
import torch
from gymnasium import spaces
from hdt_agent.zoo.agents import BCAgent, BCConfig, DTAgent, DTConfig
from hdt_agent.zoo.datasets.pointmaze import make_env
from hdt_agent.zoo.evaluation import evaluate_agent, evaluation_env
from hdt_agent.zoo.identity import unnamed_defaults
from stable_baselines3.common.callbacks import CheckpointCallback, EvalCallback
from stable_baselines3.common.evaluation import evaluate_policy
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env import DummyVecEnv

from hdt_agent import AgentFileError, HDTAgent, HDTConfig, TrajectoryDataset
from hdt_agent.diagnostics import OracleSubgoalPolicy
from hdt_agent.sequence import SequenceConfig

# Small and fast: the learning test must finish in well under a minute on 2 cores.
FAST = dict(batch_size=32, context_length=10, embed_dim=64, n_layers=2, dropout=0.0,
            learning_rate=1e-3, warmup_steps=50)
SEED = 100


def umaze_env():
    return make_env("umaze", continuing_task=False)


@pytest.fixture(scope="module")
def trained(umaze_dataset):
    agent = HDTAgent(umaze_dataset, seed=0, **FAST)
    agent.learn(500)
    return agent


def random_success(n_episodes):
    env = umaze_env()
    rng = np.random.default_rng(0)
    total = 0.0
    for episode in range(n_episodes):
        env.reset(seed=SEED + episode)
        done = False
        while not done:
            _, reward, terminated, truncated, _ = env.step(rng.uniform(-1, 1, 2))
            total += reward
            done = terminated or truncated
    return total / n_episodes


def test_hdt_beats_random_on_umaze(trained):
    env = DummyVecEnv([lambda: Monitor(umaze_env())])
    env.seed(SEED)
    mean, _ = evaluate_policy(trained, env, n_eval_episodes=10)
    random = random_success(10)
    print(f"HDT success {mean:.2f} vs random {random:.2f}")
    assert mean >= random + 0.4, (mean, random)


def hand_loop(agent, seed, n_episodes):
    """One env, a plain gymnasium loop with agent.reset() between episodes."""
    env = umaze_env()
    returns, actions = [], []
    for episode in range(n_episodes):
        obs, _ = env.reset(seed=seed if episode == 0 else None)
        agent.reset()
        done, total = False, 0.0
        while not done:
            action, _ = agent.predict(obs)
            actions.append(action)
            obs, reward, terminated, truncated, _ = env.step(action)
            total += reward
            done = terminated or truncated
        returns.append(total)
    return returns, np.array(actions)


def test_evaluate_policy_matches_hand_loop_and_envs_stay_isolated(trained):
    n_envs, per_env = 3, 2
    env = DummyVecEnv([lambda: Monitor(umaze_env())] * n_envs)
    env.seed(SEED)
    returns, _ = evaluate_policy(trained, env, n_eval_episodes=n_envs * per_env,
                                 return_episode_rewards=True)
    expected = []
    for i in range(n_envs):
        expected += hand_loop(trained, SEED + i, per_env)[0]
    assert sorted(returns) == sorted(expected)
    assert np.mean(returns) == pytest.approx(np.mean(expected))

    # Batched stepping, across episode boundaries, gives each env its single-env actions.
    env.seed(SEED)
    obs = env.reset()
    starts = np.ones(n_envs, bool)
    state, batched = None, [[] for _ in range(n_envs)]
    for _ in range(150):
        action, state = trained.predict(obs, state=state, episode_start=starts)
        for i in range(n_envs):
            batched[i].append(action[i])
        obs, _, starts, _ = env.step(action)
    for i in range(n_envs):
        single = hand_loop(trained, SEED + i, per_env)[1][:150]
        np.testing.assert_allclose(np.array(batched[i])[: len(single)], single, atol=1e-4)


def test_one_env_per_episode_with_cached_acting_equals_playing_each_alone(trained,
                                                                         umaze_dataset):
    """The benchmark's evaluation: every episode at once, episode i reset with seed + i, acting
    with context_keep = K/2, gives the episodes each plays alone on one env seeded so."""
    keep, n = trained.config.context_length // 2, 6
    returns, lengths = evaluate_agent(trained, evaluation_env(umaze_dataset, n, trained), n,
                                      SEED, context_keep=keep)
    alone = [evaluate_agent(trained, evaluation_env(umaze_dataset, 1, trained), 1, SEED + i,
                            context_keep=keep) for i in range(n)]
    assert sorted(zip(lengths, returns, strict=True)) == sorted(
        (length[0], ret[0]) for ret, length in alone)
    assert len(set(lengths)) > 1  # episodes of different lengths: the envs really differ
    assert trained.context_keep is None  # the agent's own acting is left as it was
    with pytest.raises(ValueError, match="context_keep"):
        evaluate_agent(trained, evaluation_env(umaze_dataset, 1, trained), 1, SEED,
                       context_keep=trained.config.context_length + 1)


def test_bf16_autocast_acts_near_fp32_and_trains(trained, umaze_dataset, tmp_path):
    env = umaze_env()
    obs = [env.reset(seed=SEED + i)[0] for i in range(4)]
    batch = {k: np.stack([o[k] for o in obs]) for k in obs[0]}
    reference, _ = trained.predict(batch, episode_start=np.ones(4, bool))
    path = trained.save(tmp_path / "agent")
    half = HDTAgent.load(path, precision="bf16")
    actions, _ = half.predict(batch, episode_start=np.ones(4, bool))
    assert actions.dtype == np.float32 and half.precision == "bf16"
    assert 0 < np.abs(actions - reference).max() < 0.1  # rounded, not another policy
    for keep in (None, 5):  # past K steps: the cache's ring wraps, sliding and cached
        agent, state = HDTAgent.load(path, precision="bf16", context_keep=keep), None
        for t in range(25):
            actions, state = agent.predict(batch, state=state, episode_start=np.full(4, t == 0))
        assert np.isfinite(actions).all()

    curves = {}
    for precision in ("fp32", "bf16"):  # the same seed: the same batches and initial weights
        # Past actions kept, as when the 15% fall below was measured: the loss falls faster.
        agent = HDTAgent(umaze_dataset, seed=0, precision=precision, past_actions="keep",
                         **FAST)
        curves[precision] = [agent._train_step(agent.sampler.sample(32))["low_level_loss"]
                             for _ in range(80)]
    early, late = (np.mean(curves["fp32"][s]) for s in (slice(0, 20), slice(60, 80)))
    assert late < 0.85 * early
    assert np.mean(curves["bf16"][60:]) == pytest.approx(late, rel=0.1)
    assert curves["bf16"] != curves["fp32"]  # autocast was on
    assert all(p.dtype == torch.float32 for net in agent.networks.values()
               for p in net.parameters())
    with pytest.raises(ValueError, match="precision"):
        HDTAgent(umaze_dataset, precision="fp16", **FAST)


@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs a CUDA device")
@pytest.mark.parametrize("precision", ["fp32", "bf16"])
def test_cuda_trains_and_acts_as_on_cpu(umaze_dataset, tmp_path, precision):
    """The same seed on CPU and CUDA: the same batches and initial weights (no dropout in
    FAST), so after training the two act alike; a CUDA file loads on CPU."""
    env = umaze_env()
    obs = [env.reset(seed=SEED + i)[0] for i in range(4)]
    batch = {k: np.stack([o[k] for o in obs]) for k in obs[0]}
    starts = np.ones(4, bool)
    agents = {device: HDTAgent(umaze_dataset, seed=0, device=device, precision=precision,
                               **FAST).learn(30) for device in ("cpu", "cuda")}
    actions = {device: agent.predict(batch, episode_start=starts)[0]
               for device, agent in agents.items()}
    np.testing.assert_allclose(actions["cuda"], actions["cpu"],
                               atol=1e-2 if precision == "fp32" else 0.1)
    on_cpu = HDTAgent.load(agents["cuda"].save(tmp_path / "cuda"), device="cpu",
                           precision=precision)
    np.testing.assert_allclose(on_cpu.predict(batch, episode_start=starts)[0], actions["cuda"],
                               atol=1e-4 if precision == "fp32" else 0.1)


def test_save_load_gives_identical_predictions(trained, tmp_path):
    path = trained.save(tmp_path / "hdt")
    assert path.suffix == ".zip"
    loaded = HDTAgent.load(path, device="cpu")
    env = umaze_env()
    obs, _ = env.reset(seed=3)
    trained.reset()
    for _ in range(30):
        a, _ = trained.predict(obs)
        b, _ = loaded.predict(obs)
        np.testing.assert_array_equal(a, b)
        obs, *_ = env.step(a)
    assert loaded.num_timesteps == trained.num_timesteps
    # The optimizer state comes back too, so training can continue where it stopped.
    for name, optimizer in trained.optimizers.items():
        before = optimizer.state_dict()["state"][0]["exp_avg"]
        assert torch.equal(loaded.optimizers[name].state_dict()["state"][0]["exp_avg"], before)


def test_load_with_a_cached_context(trained, tmp_path):
    """context_keep on load changes how the agent acts, not its weights: it acts as an agent
    built with that setting, and differs from the sliding window once the context restarts."""
    path = trained.save(tmp_path / "hdt")
    K = trained.config.context_length
    cached = HDTAgent.load(path, device="cpu", context_keep=K // 2)
    assert cached.context_keep == K // 2 and trained.context_keep is None
    env = umaze_env()
    env.action_space.seed(0)
    observations = [env.reset(seed=0)[0]]
    for _ in range(K + 4):
        observations.append(env.step(env.action_space.sample())[0])
    sliding, keep_half = [], []
    for agent, out in ((trained, sliding), (cached, keep_half)):
        agent.reset()
        out += [agent.predict(obs)[0] for obs in observations]
    np.testing.assert_allclose(keep_half[:K], sliding[:K], atol=1e-5)  # same until the restart
    assert np.abs(np.array(keep_half[K:]) - np.array(sliding[K:])).max() > 1e-4
    # An acting option, checked on every path: load, and the constructor.
    for bad in (K + 1, 0, 2.0, True):
        with pytest.raises(ValueError, match="context_keep must be None or an integer between"):
            HDTAgent.load(path, context_keep=bad)
        with pytest.raises(ValueError, match="context_keep must be None or an integer between"):
            HDTAgent(trained.dataset, context_keep=bad, context_length=K)


def test_load_onto_mismatched_env_fails_clearly(trained, tmp_path):
    path = trained.save(tmp_path / "hdt.zip")
    with pytest.raises(ValueError, match="observation space .* does not fit the agent's"):
        HDTAgent.load(path, env=gym.make("Pendulum-v1"))


def test_predict_batched_unbatched_and_dict(trained):
    env = umaze_env()
    obs, _ = env.reset(seed=0)
    trained.reset()
    single, _ = trained.predict(obs)
    assert single.shape == (2,)
    batch = {k: np.stack([v, v]) for k, v in obs.items()}
    actions, state = trained.predict(batch, episode_start=np.ones(2, bool))
    assert actions.shape == (2, 2)
    np.testing.assert_allclose(actions[0], single, atol=1e-5)
    np.testing.assert_allclose(actions[1], single, atol=1e-5)
    assert state.n_envs == 2
    with pytest.raises(ValueError, match="state holds 2 envs but 1 observations"):
        trained.predict(obs, state=state)


def test_predict_subgoal_is_a_denormalised_state(trained):
    env = umaze_env()
    obs, _ = env.reset(seed=0)
    trained.reset()
    subgoal, context = trained.predict_subgoal(obs)
    assert subgoal.shape == (8,)
    normalised = (torch.as_tensor(subgoal) - trained.state_mean) / trained.state_std
    torch.testing.assert_close(normalised, context.fields["subgoal"][0, -1])


def test_context_past_max_timestep_says_what_to_do():
    # Episodes of 4 steps fit a 5-step timestep embedding; a context that runs on does not.
    rng = np.random.default_rng(0)
    data = TrajectoryDataset.from_arrays(
        rng.normal(size=(12, 3)), rng.uniform(-1, 1, (12, 2)), np.zeros(12),
        terminations=np.arange(12) % 4 == 3, action_space=spaces.Box(-1, 1, (2,)))
    agent = HDTAgent(data, seed=0, max_timestep=5, timestep_mode="episode", **FAST)
    obs = np.zeros(3)
    for _ in range(5):
        agent.predict(obs)
    with pytest.raises(RuntimeError, match="pass episode_start to predict\\(\\) or call"):
        agent.predict(obs)
    agent.reset()
    agent.predict(obs)


def test_callbacks_and_progress_bar_run_inside_learn(umaze_dataset, tmp_path):
    agent = HDTAgent(umaze_dataset, seed=0, **FAST)
    eval_env = DummyVecEnv([lambda: Monitor(umaze_env())])
    evaluation = EvalCallback(eval_env, n_eval_episodes=2, eval_freq=10,
                              log_path=str(tmp_path / "eval"), verbose=0)
    checkpoint = CheckpointCallback(save_freq=10, save_path=str(tmp_path / "ckpt"))
    agent.learn(20, callback=[evaluation, checkpoint], progress_bar=True, log_interval=10)
    assert agent.num_timesteps == 20
    assert np.load(tmp_path / "eval" / "evaluations.npz")["timesteps"].tolist() == [10, 20]
    saved = sorted(p.name for p in (tmp_path / "ckpt").iterdir())
    assert saved == ["rl_model_10_steps.zip", "rl_model_20_steps.zip"]
    assert HDTAgent.load(tmp_path / "ckpt" / saved[-1]).num_timesteps == 20
    agent.learn(5, reset_num_timesteps=False)
    assert agent.num_timesteps == 25


def test_training_reduces_both_losses(umaze_dataset):
    agent = HDTAgent(umaze_dataset, seed=0, **FAST)
    batch = agent.sampler.sample(256)
    before = _losses(agent, batch)
    agent.learn(100)
    after = _losses(agent, batch)
    assert after["high_level_loss"] < 0.7 * before["high_level_loss"]
    assert after["low_level_loss"] < 0.7 * before["low_level_loss"]


def _losses(agent, batch):
    from hdt_agent.models import masked_mse

    high, low = agent.networks["high_level"].eval(), agent.networks["low_level"].eval()
    with torch.no_grad():
        g = high({"state": batch.states, "subgoal": batch.subgoals}, batch.timesteps, batch.mask)
        a = low({"subgoal": batch.subgoals, "state": batch.states, "action": batch.actions},
                batch.timesteps, batch.mask)
    return {"high_level_loss": masked_mse(g, batch.subgoals, batch.mask).item(),
            "low_level_loss": masked_mse(a, batch.actions, batch.mask).item()}


def test_bad_hyperparameters_and_datasets(umaze_dataset):
    with pytest.raises(TypeError, match=r"unknown hyper-parameters \['lr'\].*learning_rate"):
        HDTAgent(umaze_dataset, lr=1e-3)
    with pytest.raises(TypeError, match="cannot train from int"):
        HDTAgent(3)
    with pytest.raises(FileNotFoundError, match="'D4RL/pointmaze/umaze-v2' is not on disk.*"
                                                "MINARI_DATASETS_PATH"):
        HDTAgent.from_minari("D4RL/pointmaze/umaze-v2")
    # The core imports nothing from the zoo, but names its command for the zoo's hdt/ ids.
    with pytest.raises(FileNotFoundError, match="`python -m hdt_agent.zoo datasets make "
                                                "hdt/pointmaze/nowhere-v0`"):
        HDTAgent.from_minari("hdt/pointmaze/nowhere-v0")


def test_predict_subgoal_with_returns_equals_the_subgoals_predict_follows():
    # The high level never reads returns-to-go: predict_subgoal needs no reward, and gives the
    # sub-goals that predict (told its rewards) writes into its context for the same history.
    rng = np.random.default_rng(2)
    data = TrajectoryDataset.from_arrays(
        rng.normal(size=(60, 3)), rng.uniform(-1, 1, (60, 2)), rng.normal(size=60),
        terminations=np.arange(60) % 20 == 19, action_space=spaces.Box(-1, 1, (2,)))
    agent = HDTAgent(data, seed=0, use_returns=True, context_length=4, embed_dim=16,
                     n_layers=2, dropout=0.0)
    agent.learn(3)
    observations = rng.normal(size=(6, 3)).astype(np.float32)
    with warnings.catch_warnings():  # first, as on a freshly loaded agent
        warnings.simplefilter("error")
        proposed = [agent.predict_subgoal(obs, episode_start=np.array([t == 0]))[0]
                    for t, obs in enumerate(observations)]
    agent.reset()
    followed = []
    for t, obs in enumerate(observations):
        _, context = agent.predict(obs, episode_start=np.array([t == 0]), reward=0.5)
        goal = context.fields["subgoal"][0, -1] * agent.state_std + agent.state_mean
        followed.append(goal.numpy())
    np.testing.assert_allclose(proposed, followed, atol=1e-6)


def mixed_direction_data(n_episodes=40, T=20, seed=0):
    """Mixed-quality demonstrations on a line: from the same start states, half the episodes
    move right (reward 1 a step), half left (reward 0); the state alone does not say which."""
    rng = np.random.default_rng(seed)
    episodes = []
    for k in range(n_episodes):
        good = k % 2 == 0
        x = rng.uniform(-1, 1) + 0.1 * (1 if good else -1) * np.arange(T + 1)
        episodes.append({"obs": x[:, None].astype(np.float32),
                         "acts": np.full((T, 1), 1.0 if good else -1.0, np.float32),
                         "rews": np.full(T, 1.0 if good else 0.0), "terminal": False})
    return episodes


def test_a_return_conditioned_high_level_follows_the_better_demonstrations():
    options = dict(seed=0, context_length=4, embed_dim=32, n_layers=1, dropout=0.0,
                   learning_rate=1e-3, warmup_steps=20, subgoal_method="fixed_horizon",
                   subgoal_options={"horizon": 5}, high_level_steps="all", ema_decay=0.0)
    plain = HDTAgent(mixed_direction_data(), **options).learn(400)
    conditioned = HDTAgent(mixed_direction_data(), high_level_returns=True, **options)
    assert "rtg" in conditioned.networks["high_level"].token_names
    assert "rtg" not in conditioned.networks["low_level"].token_names  # the low level: no returns
    conditioned.learn(400)
    starts = np.linspace(-0.5, 0.5, 5, dtype=np.float32)[:, None]
    begin = np.ones(5, bool)
    # Asked for the best return, the high level proposes the right-moving episodes' states
    # (0.5 ahead); without returns it averages both directions (where a state lies tells a
    # little: right-moving episodes reach further right).
    ahead = conditioned.predict_subgoal(starts, episode_start=begin)[0] - starts
    averaged = plain.predict_subgoal(starts, episode_start=begin)[0] - starts
    assert np.all(ahead > 0.3), ahead
    assert abs(float(averaged.mean())) < 0.15 and np.all(ahead - averaged > 0.15), averaged
    actions, _ = conditioned.predict(starts, episode_start=begin, reward=np.zeros(5))
    assert np.all(actions > 0.5), actions


def test_a_high_level_trained_on_the_best_episodes_follows_them_while_the_low_level_learns_all():
    options = dict(seed=0, context_length=4, embed_dim=32, n_layers=1, dropout=0.0,
                   learning_rate=1e-3, warmup_steps=20, subgoal_method="fixed_horizon",
                   subgoal_options={"horizon": 5}, high_level_steps="all", ema_decay=0.0)
    agent = HDTAgent(mixed_direction_data(), high_level_top_share=0.5, **options)
    batch = agent._make_sampler(agent.dataset).sample(256)
    assert agent._high_level_min_return == 20.0  # the right-moving half: 20 steps of reward 1
    levels = agent._level_batches(batch)
    # Windows of the right-moving episodes alone teach the high level; the low level, all.
    right = batch.episode_returns == 20.0
    assert 0 < int(right.sum()) < 256
    assert torch.equal(levels["high_level"].mask, batch.mask & right[:, None])
    assert torch.equal(levels["low_level"].mask, batch.mask)
    agent.learn(400)
    starts = np.linspace(-0.5, 0.5, 5, dtype=np.float32)[:, None]
    begin = np.ones(5, bool)
    ahead = agent.predict_subgoal(starts, episode_start=begin)[0] - starts
    assert np.all(ahead > 0.3), ahead  # the right-moving episodes' states, 0.5 ahead
    actions, _ = agent.predict(starts, episode_start=begin)
    assert np.all(actions > 0.5), actions  # and the low level reaches them
    with pytest.raises(ValueError, match="high_level_top_share must be in"):
        HDTAgent(mixed_direction_data(), high_level_top_share=0.0, **options)


def test_trains_from_plain_arrays_without_env():
    rng = np.random.default_rng(0)
    data = TrajectoryDataset.from_arrays(
        rng.normal(size=(60, 3)), rng.uniform(-1, 1, (60, 2)), rng.normal(size=60),
        terminations=np.arange(60) % 20 == 19, action_space=spaces.Box(-1, 1, (2,)))
    agent = HDTAgent(data, seed=0, **FAST)
    assert agent.get_env() is None
    agent.learn(3)
    action, _ = agent.predict(np.zeros(3))
    assert action.shape == (2,) and np.all(np.abs(action) <= 1)


def test_not_an_agent_file(tmp_path):
    path = tmp_path / "junk.zip"
    path.write_bytes(b"not a zip")
    with pytest.raises(AgentFileError, match="not a zip archive"):
        HDTAgent.load(path)


@pytest.mark.parametrize("keep, timestep_mode, past_actions, relative", [
    (None, "episode", "keep", False), (1, "episode", "keep", False),
    (3, "episode", "keep", False), (None, "window", "keep", True),
    (3, "window", "remove", True), (None, "episode", "remove", False)])
def test_predict_equals_both_levels_run_on_the_defined_context(keep, timestep_mode,
                                                               past_actions, relative):
    """The cached rollout against the straightforward one: at every step both transformers run
    on the context as RolloutContext defines it (from the episode's start up to K steps, then
    restarted from the last ``keep``), rebuilt here from plain lists. The episode runs past the
    longest training episode (40 steps), where "episode" timesteps stay at 39 and "window"
    timesteps count from the context's first step."""
    K = 5
    rng = np.random.default_rng(0)
    data = TrajectoryDataset.from_arrays(
        rng.normal(size=(80, 3)), rng.uniform(-1, 1, (80, 2)), rng.normal(size=80),
        terminations=np.arange(80) % 40 == 39, action_space=spaces.Box(-1, 1, (2,)))
    agent = HDTAgent(data, seed=0, context_length=K, context_keep=keep, embed_dim=16,
                     n_layers=2, dropout=0.0, timestep_mode=timestep_mode,
                     past_actions=past_actions, relative_subgoal=relative)
    high, low = agent.networks["high_level"], agent.networks["low_level"]
    assert ("action" in low.token_names) == (past_actions == "keep")
    mean, std = agent.state_mean, agent.state_std
    states, subgoals, actions, length = [], [], [], 0
    for t in range(47):
        obs = rng.normal(size=3).astype(np.float32)
        action, _ = agent.predict(obs, episode_start=np.array([t == 0]))
        length = (keep or K) if length == K else length + 1
        states.append((torch.as_tensor(obs) - mean) / std)
        pad = K - length
        steps = torch.arange(t + 1 - length, t + 1)
        steps = steps - steps[0] if timestep_mode == "window" else steps.clamp(max=39)
        timesteps = torch.cat([torch.zeros(pad, dtype=torch.long), steps])[None]
        mask = (torch.arange(K) >= pad)[None]
        with torch.no_grad():
            g = high({"state": _window(states, 3, t, length, K),
                      "subgoal": _window(subgoals, 3, t, length, K)}, timesteps, mask,
                     last_only=True)[0, -1]
            subgoals.append(g)
            low_subgoals = _window(subgoals, 3, t, length, K)
            if relative:  # offsets from the states; padded steps stay zero
                low_subgoals = low_subgoals - _window(states, 3, t, length, K)
            low_inputs = {"subgoal": low_subgoals,
                          "state": _window(states, 3, t, length, K),
                          "action": _window(actions, 2, t, length, K)}
            a = low({k: low_inputs[k] for k in low.token_names}, timesteps, mask,
                    last_only=True)[0, -1]
            actions.append(a)
        np.testing.assert_allclose(action, a.numpy(), atol=1e-5, rtol=1e-5)


def _window(rows, width, t, length, K):
    """Steps t+1-length .. t of a per-step list, left-padded to K and zero where not yet known
    (the current step's action)."""
    known = rows[t + 1 - length:t + 1]
    known = torch.stack(known) if known else torch.zeros(0, width)
    return torch.cat([torch.zeros(K - length, width), known,
                      torch.zeros(length - len(known), width)])[None]


@pytest.mark.parametrize("keep", [None, 2])
def test_cached_acting_with_position_subgoals_equals_a_full_forward(keep):
    # subgoal_dims and relative_subgoal: each step's action, from the key/value cache, equals
    # the low level run in full on the context's fields; sub-goals have the dims' width.
    rng = np.random.default_rng(1)
    data = TrajectoryDataset.from_arrays(
        rng.normal(size=(60, 3)), rng.uniform(-1, 1, (60, 2)), rng.normal(size=60),
        terminations=np.arange(60) % 30 == 29, action_space=spaces.Box(-1, 1, (2,)))
    agent = HDTAgent(data, seed=0, context_length=4, context_keep=keep, embed_dim=16,
                     n_layers=2, dropout=0.0, subgoal_dims=[0, 2], relative_subgoal=True,
                     past_actions="remove", timestep_mode="window")
    low = agent.networks["low_level"]
    for t in range(12):
        action, context = agent.predict(rng.normal(size=3), episode_start=np.array([t == 0]))
        assert context.fields["subgoal"].shape == (1, 4, 2)
        with torch.no_grad():
            full = low(agent._low_level_inputs(context.fields),
                       agent._model_timesteps(context.timesteps, context.mask),
                       context.mask, last_only=True)[0, -1]
        np.testing.assert_allclose(action, full.numpy(), atol=1e-5, rtol=1e-5)
    subgoal, _ = agent.predict_subgoal(np.zeros(3))
    assert subgoal.shape == (2,)
    with pytest.raises(ValueError, match="beyond the 3-wide flat observation"):
        HDTAgent(data, subgoal_dims=[0, 3])
    with pytest.raises(ValueError, match="subgoal_dims must be distinct"):
        HDTAgent(data, subgoal_dims=[1, 1])


def test_learning_rate_warms_up_then_decays_by_cosine_to_a_tenth():
    rng = np.random.default_rng(0)
    data = TrajectoryDataset.from_arrays(
        rng.normal(size=(20, 3)), rng.uniform(-1, 1, (20, 2)), rng.normal(size=20),
        terminations=np.arange(20) % 10 == 9, action_space=spaces.Box(-1, 1, (2,)))
    agent = HDTAgent(data, learning_rate=1.0, warmup_steps=10, decay_steps=110)

    def rate_at(step):  # the rate of the step-th gradient step (1-based)
        agent._n_updates = step - 1
        return agent._learning_rate()

    assert rate_at(5) == pytest.approx(0.5)
    assert rate_at(10) == pytest.approx(1.0)
    assert rate_at(60) == pytest.approx(0.1 + 0.9 * 0.5)  # half-way down the cosine
    assert rate_at(110) == pytest.approx(0.1)
    assert rate_at(500) == pytest.approx(0.1)
    constant = HDTAgent(data, learning_rate=1.0, warmup_steps=10)
    constant._n_updates = 499
    assert constant._learning_rate() == 1.0
    with pytest.raises(ValueError, match="decay_steps must be > warmup_steps 10"):
        HDTAgent(data, learning_rate=1.0, warmup_steps=10, decay_steps=10)


def test_save_load_keeps_the_maze_options_and_predictions(tmp_path):
    rng = np.random.default_rng(2)
    data = TrajectoryDataset.from_arrays(
        rng.normal(size=(60, 4)), rng.uniform(-1, 1, (60, 2)), (rng.random(60) < 0.1) * 1.0,
        terminations=np.arange(60) % 20 == 19, action_space=spaces.Box(-1, 1, (2,)))
    options = dict(subgoal_method="reward_rate_hindsight", high_level_steps="rewarded",
                   past_actions="remove", relative_subgoal=True, subgoal_dims=[0, 1],
                   timestep_mode="window", decay_steps=40, warmup_steps=2)
    agent = HDTAgent(data, seed=0, context_length=4, embed_dim=16, n_layers=1, **options)
    agent.learn(5)
    loaded = HDTAgent.load(agent.save(tmp_path / "maze_options"))
    assert {k: getattr(loaded.config, k) for k in options} == options
    observations = rng.normal(size=(9, 4))
    for t, obs in enumerate(observations):
        start = np.array([t == 0])
        np.testing.assert_array_equal(agent.predict(obs, episode_start=start)[0],
                                      loaded.predict(obs, episode_start=start)[0])


def test_rest_dims_ask_the_low_level_to_arrive_at_the_proposal_at_rest(umaze_dataset, tmp_path):
    """With rest_dims the low level acts on the high level's proposal with those dimensions at
    zero: exactly what it does on that sub-goal given as an oracle; without, it differs."""
    flat = spaces.flatten_space(umaze_dataset.observation_space).shape[0]
    rest = [flat - 2, flat - 1]  # the flat observation ends with the point's velocity
    options = dict(FAST, relative_subgoal=True, subgoal_dims=None, rest_dims=rest)
    agent = HDTAgent(umaze_dataset, seed=0, **options).learn(40)
    obs = umaze_env().reset(seed=SEED)[0]
    action, _ = agent.predict(obs)
    agent.reset()
    proposal, _ = agent.predict_subgoal(obs)
    at_rest = proposal.copy()
    at_rest[rest] = 0.0
    agent.reset()
    oracle, _ = OracleSubgoalPolicy(agent, lambda _: at_rest).predict(obs)
    np.testing.assert_allclose(action, oracle, atol=1e-5)
    loaded = HDTAgent.load(agent.save(tmp_path / "rest"))
    assert loaded.config.rest_dims == rest
    np.testing.assert_allclose(loaded.predict(obs)[0], action, atol=1e-6)
    agent.config = dataclasses.replace(agent.config, rest_dims=None)
    agent.reset()
    assert np.abs(agent.predict(obs)[0] - action).max() > 1e-4
    with pytest.raises(ValueError, match="rest_dims"):
        HDTAgent(umaze_dataset, **dict(options, subgoal_dims=[0, 1]))


def test_the_papers_config_is_one_call_and_the_defaults_of_before(umaze_dataset):
    """``HDTConfig.paper()`` writes every value out: the HDT paper's batch size, learning rate
    and sequence length, DT's model and schedule, the paper's sub-goals and every later option
    off, equal to the defaults up to 2026-12-20 (the zoo's record of them); today's defaults
    differ from it in the fields zoo/results/defaults/ measures, and in no other."""
    paper = HDTConfig.paper()
    assert dataclasses.asdict(paper) == unnamed_defaults()["hdt"]
    defaults = HDTConfig()
    assert {f.name for f in dataclasses.fields(HDTConfig)
            if getattr(defaults, f.name) != getattr(paper, f.name)} == {
        "context_length", "learning_rate", "warmup_steps", "ema_decay", "embed_dim",
        "n_layers", "past_actions", "timestep_mode", "subgoal_method", "high_level_steps",
        "relative_subgoal"}
    assert (paper.batch_size, paper.learning_rate, paper.context_length) == (64, 1e-4, 20)
    assert (paper.embed_dim, paper.n_layers, paper.n_heads, paper.warmup_steps) == (
        128, 3, 1, 10_000)
    assert (paper.subgoal_method, paper.relative_subgoal, paper.past_actions,
            paper.timestep_mode, paper.goal_dims) == ("reward_rate", False, "keep", "episode",
                                                      None)
    short = HDTConfig.paper(warmup_steps=5)
    assert short.warmup_steps == 5 and dataclasses.replace(short, warmup_steps=10_000) == paper
    agent = HDTAgent(umaze_dataset, seed=0, **dataclasses.asdict(short))
    assert agent.config == short
    agent.learn(2)
    assert agent.num_timesteps == 2
    with pytest.raises(TypeError):
        HDTConfig.paper(subgoal_horizon=5)


def assert_same_weights(a, b):
    assert a.networks.keys() == b.networks.keys()
    for name, net in a.networks.items():
        theirs = b.networks[name].state_dict()
        for key, value in net.state_dict().items():
            assert torch.equal(value, theirs[key]), f"{name}.{key}"


def test_config_first_construction_trains_as_the_keyword_route(random_dataset):
    """``HDTAgent(data, config=HDTConfig.paper())``, d3rlpy's config-first style, is the agent
    the same values make as keywords: the same config and, with the same seed, the same
    weights and predictions after training (each agent built and trained in turn, as both draw
    from torch's global RNG)."""
    paper = HDTConfig.paper()
    observations = np.random.default_rng(1).normal(size=(4, 3)).astype(np.float32)
    agents = []
    for kwargs in ({"config": paper}, dataclasses.asdict(paper)):
        agent = HDTAgent(random_dataset(), seed=0, **kwargs)
        assert agent.config == paper
        agent.learn(3)
        agents.append(agent)
    by_config, by_keywords = agents
    assert by_config.config is not paper  # the agent owns a copy
    assert_same_weights(by_config, by_keywords)
    np.testing.assert_array_equal(by_config.predict(observations)[0],
                                  by_keywords.predict(observations)[0])


def test_keywords_override_the_config_and_a_wrong_config_is_refused(random_dataset):
    paper = HDTConfig.paper()
    agent = HDTAgent(random_dataset(), config=paper, seed=0, warmup_steps=5, embed_dim=32)
    assert agent.config == dataclasses.replace(paper, warmup_steps=5, embed_dim=32)
    assert paper == HDTConfig.paper()  # the given object is unchanged and not shared
    assert agent.config.subgoal_options is not paper.subgoal_options
    # Keywords over a config are checked as keywords alone are.
    with pytest.raises(TypeError, match="wrong type for HDTConfig: batch_size='64'"):
        HDTAgent(random_dataset(), config=paper, batch_size="64")
    with pytest.raises(ValueError, match="warmup_steps must be >= 0"):
        HDTAgent(random_dataset(), config=paper, warmup_steps=-1)
    with pytest.raises(TypeError, match=r"unknown hyper-parameters \['lr'\]"):
        HDTAgent(random_dataset(), config=paper, lr=1e-3)
    for wrong in (DTConfig(), SequenceConfig(), {"batch_size": 64}):
        with pytest.raises(TypeError, match="config must be an instance of HDTConfig, got "
                                            f"{type(wrong).__name__}"):
            HDTAgent(random_dataset(), config=wrong)


@pytest.mark.parametrize("agent_class, config_class", [(DTAgent, DTConfig), (BCAgent, BCConfig)])
def test_the_zoo_agents_take_their_config_too(random_dataset, agent_class, config_class):
    config = config_class(batch_size=16, context_length=2, warmup_steps=5)
    agent = agent_class(random_dataset(), config=config, seed=0, learning_rate=3e-4)
    assert agent.config == dataclasses.replace(config, learning_rate=3e-4)
    agent.learn(2)
    same = agent_class(random_dataset(), seed=0,
                       **{**dataclasses.asdict(config), "learning_rate": 3e-4})
    same.learn(2)
    assert_same_weights(agent, same)
    with pytest.raises(TypeError, match=f"instance of {config_class.__name__}, got HDTConfig"):
        agent_class(random_dataset(), config=HDTConfig())


def test_auto_labels_follow_the_datas_rewards(umaze_dataset, random_dataset, tmp_path):
    """By default the labels are chosen from the rewards: the maze's sparse goal reward gets
    hindsight labels with the 25-step fallback and a high level trained where reward lies
    ahead; random (dense) rewards labels 10 steps ahead, the high level on every step."""
    data = TrajectoryDataset.from_any(umaze_dataset)
    rewarded = np.asarray(data.rewards)
    assert set(np.unique(rewarded)) == {0.0, 1.0}
    sparse = HDTAgent(umaze_dataset, seed=0, **FAST)
    assert sparse.data_stats.varied_reward_share == pytest.approx(rewarded.mean())
    assert sparse.data_stats.positive_reward_share == pytest.approx(rewarded.mean())
    assert sparse.subgoal_rule == ("reward_rate_hindsight", {"fallback": 25}, "rewarded")
    np.testing.assert_array_equal(sparse._subgoal_labels(data),
                                  data.subgoal_indices("reward_rate_hindsight", fallback=25))
    dense = HDTAgent(random_dataset(), seed=0, **FAST)
    assert dense.data_stats.varied_reward_share == pytest.approx(1 - 1 / 200)
    assert dense.subgoal_rule == ("fixed_horizon", {"horizon": 10}, "all")
    # Options update the chosen method's; a named method keeps the high level's "auto".
    assert HDTAgent(umaze_dataset, subgoal_options={"fallback": 50}, **FAST).subgoal_rule[1] \
        == {"fallback": 50}
    assert HDTAgent(umaze_dataset, subgoal_method="reward_rate", **FAST).subgoal_rule == (
        "reward_rate", {}, "rewarded")
    with pytest.raises(ValueError, match=r"\['horizon'\] do not apply to 'reward_rate_hindsight'"):
        HDTAgent(umaze_dataset, subgoal_options={"horizon": 5}, **FAST).learn(1)
    # The choice is saved with the agent: a loaded one continues on the same labels.
    sparse.save(tmp_path / "sparse.zip")
    loaded = HDTAgent.load(tmp_path / "sparse.zip", dataset=umaze_dataset)
    assert loaded.data_stats == sparse.data_stats and loaded.subgoal_rule == sparse.subgoal_rule


def test_auto_labels_without_a_positive_reward_look_a_fixed_number_of_steps_ahead():
    """Data where no step earns a positive reward (penalties until the goal, or no rewards at
    all) gives sparse labels nothing to aim at: "auto" labels 10 steps ahead there."""
    rng = np.random.default_rng(0)
    done = np.arange(200) % 25 == 24
    for rewards in (np.where(done, 0.0, -1.0), np.zeros(200)):
        data = TrajectoryDataset.from_arrays(
            rng.normal(size=(200, 3)), rng.uniform(-1, 1, (200, 2)), rewards,
            terminations=done, action_space=spaces.Box(-1, 1, (2,)))
        agent = HDTAgent(data, seed=0, **FAST)
        assert agent.data_stats.varied_reward_share == pytest.approx(
            8 / 200 if rewards.min() < 0 else 0.0)
        assert agent.data_stats.positive_reward_share == 0.0
        assert agent.subgoal_rule == ("fixed_horizon", {"horizon": 10}, "all")
