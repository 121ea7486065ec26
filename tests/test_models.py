"""The transformer: fast paths equal the straightforward computation; masks do what they say."""

import pytest
import torch

from hdt_agent.models import Dropout, TokenSequenceModel, TrunkConfig

TOKENS = {"subgoal": 5, "state": 5, "action": 2}


def model(**kwargs):
    torch.manual_seed(0)
    config = TrunkConfig(embed_dim=32, n_layers=3, n_heads=2, dropout=0.0, max_timestep=100)
    return TokenSequenceModel(TOKENS, "state", 2, config, **kwargs).eval()


def inputs(B=4, K=6, seed=1):
    g = torch.Generator().manual_seed(seed)
    x = {k: torch.randn(B, K, d, generator=g) for k, d in TOKENS.items()}
    timesteps = torch.arange(K).expand(B, K) + 10
    return x, timesteps, torch.ones(B, K, dtype=torch.bool)


def full_reference(net, x, timesteps, mask):
    """Every block on every token (no pruning of the last block), then read the state tokens."""
    B, K = timesteps.shape
    n = len(net.token_names)
    time = net.embed_timestep(timesteps)
    tokens = torch.stack([net.embed[k](x[k]) + time for k in net.token_names], dim=2)
    tokens = net.embed_ln(tokens.reshape(B, K * n, -1))
    token_mask = mask.repeat_interleave(n, dim=1)
    L = K * n
    attn_mask = (torch.ones(L, L, dtype=torch.bool).tril()
                 & (token_mask[:, None, :] | torch.eye(L, dtype=torch.bool)))[:, None]
    h = tokens
    for block in net.trunk.blocks:
        h = block(h, attn_mask)
    h = net.trunk.ln_f(h).view(B, K, n, -1)[:, :, net.read_index]
    return net.head(h)


def test_pruned_last_block_and_last_only_equal_full_computation():
    net = model()
    x, t, mask = inputs()
    mask[0, :2] = False
    with torch.no_grad():
        expected = full_reference(net, x, t, mask)
        torch.testing.assert_close(net(x, t, mask), expected, rtol=1e-5, atol=1e-5)
        torch.testing.assert_close(net(x, t, mask, last_only=True), expected[:, -1:],
                                   rtol=1e-5, atol=1e-5)


def test_left_padding_changes_nothing_for_real_steps():
    net = model()
    x, t, mask = inputs(B=1, K=6)
    with torch.no_grad():
        short = net({k: v[:, 2:] for k, v in x.items()}, t[:, 2:], mask[:, 2:])
        padded_x = {k: torch.cat([torch.randn_like(v[:, :2]), v[:, 2:]], 1) for k, v in x.items()}
        padded_mask = mask.clone()
        padded_mask[:, :2] = False
        padded = net(padded_x, t, padded_mask)
    torch.testing.assert_close(padded[:, 2:], short, rtol=1e-5, atol=1e-5)


def test_causal_and_action_of_current_step_is_unseen():
    net = model()
    x, t, mask = inputs()
    with torch.no_grad():
        before = net(x, t, mask)
        x["action"][:, 3:] += 5.0  # actions from step 3 on: the state token of step 3 precedes
        x["state"][:, 4:] += 5.0
        after = net(x, t, mask)
    torch.testing.assert_close(after[:, :4], before[:, :4])
    assert not torch.allclose(after[:, 4:], before[:, 4:])


def test_tanh_head_respects_bounds():
    net = model(out_low=torch.tensor([-2.0, 0.0]), out_high=torch.tensor([2.0, 1.0]))
    x, t, mask = inputs()
    x = {k: v * 100 for k, v in x.items()}
    with torch.no_grad():
        out = net(x, t, mask)
    assert (out[..., 0].abs() <= 2).all() and (out[..., 1] >= 0).all() and (out[..., 1] <= 1).all()


def rollout(net, n_envs, K, keep, steps, reset_rate, seed, device="cpu"):
    """Drive ``act`` through a rollout with random episode starts; at every step compare it
    with ``forward`` on the same window (the straightforward computation)."""
    from hdt_agent.rollout import RolloutContext

    g = torch.Generator().manual_seed(seed)
    context = RolloutContext(n_envs, K, TOKENS, torch.device(device), keep=keep)
    cache = net.new_cache(n_envs, K)
    worst, kinds = 0.0, set()
    for t in range(steps):
        starts = (torch.rand(n_envs, generator=g) < reset_rate).numpy() | (t == 0)
        context.reset(starts)
        context.push(state=torch.randn(n_envs, 5, generator=g).to(device),
                     subgoal=torch.randn(n_envs, 5, generator=g).to(device))
        kinds.add((bool(context.fresh.any()), bool(context.fresh.all())))
        with torch.inference_mode():
            fast = net.act(context.fields, context.timesteps, context.mask, context.fresh, cache)
            expected = net(context.fields, context.timesteps, context.mask, last_only=True)[:, -1]
        worst = max(worst, (fast - expected).abs().max().item())
        context.set_last("action", fast)
    return worst, kinds


def test_cached_act_equals_forward_on_the_same_context():
    """Every restart length, mixed batches of fresh and continuing envs, episode starts."""
    net = model()
    for keep in (1, 3, 6):
        worst, kinds = rollout(net, n_envs=5, K=6, keep=keep, steps=40, reset_rate=0.1, seed=keep)
        assert worst < 1e-5, (keep, worst)
        assert {(True, False), (False, False)} <= kinds  # mixed and all-continuing calls ran


def test_cached_act_single_env_long_episode():
    net = model()
    worst, kinds = rollout(net, n_envs=1, K=6, keep=2, steps=60, reset_rate=0.0, seed=0)
    assert worst < 1e-5 and kinds == {(True, True), (False, False)}


def test_context_restarts_from_keep_steps():
    from hdt_agent.rollout import RolloutContext

    context = RolloutContext(1, 4, {"state": 1}, torch.device("cpu"), keep=2)
    lengths, fresh = [], []
    for t in range(9):
        context.push(state=torch.full((1, 1), float(t)))
        lengths.append(int(context.mask.sum()))
        fresh.append(bool(context.fresh[0]))
    assert lengths == [1, 2, 3, 4, 2, 3, 4, 2, 3]
    assert fresh == [True, False, False, False, True, False, False, True, False]
    assert context.fields["state"][0, -2:, 0].tolist() == [7.0, 8.0]  # the last two steps


def test_dropout_mask_drops_p_in_every_lane_and_keeps_the_expectation():
    """Each of the four 16-bit lanes of a 64-bit draw drops p of its elements (an unranged
    random_() would leave every fourth element kept), and the kept ones are scaled so that the
    mean is unchanged; the gradient is the same mask."""
    torch.manual_seed(0)
    drop = Dropout(0.1).train()
    x = torch.ones(1_000_000, requires_grad=True)
    y = drop(x)
    y.sum().backward()
    dropped = (y == 0).float().view(-1, 4).mean(0)
    sigma = (0.1 * 0.9 / 250_000) ** 0.5
    assert ((dropped - 0.1).abs() < 5 * sigma).all(), dropped
    p = round(0.1 * 2**16) / 2**16
    assert y.unique().tolist() == pytest.approx([0.0, 1 / (1 - p)])
    assert abs(y.mean().item() - 1) < 5 * sigma / 0.9
    torch.testing.assert_close(x.grad, y.detach())
    assert drop.eval()(x) is x and Dropout(0.0).train()(x) is x


def test_dropout_reproducible_from_torch_seed():
    drop = Dropout(0.3).train()
    x = torch.randn(7, 13)
    torch.manual_seed(5)
    a = drop(x)
    torch.manual_seed(5)
    torch.testing.assert_close(drop(x), a)
    assert not torch.equal(drop(x), a)


def test_training_attention_path_equals_sdpa():
    """In training on CPU attention is computed by hand so that Dropout draws its mask; with
    a drop probability that rounds to zero every dropout keeps everything, so training mode
    must equal eval mode (sdpa) on the same inputs."""
    torch.manual_seed(0)
    config = TrunkConfig(embed_dim=32, n_layers=3, n_heads=2, dropout=2**-18, max_timestep=100)
    net = TokenSequenceModel(TOKENS, "state", 2, config)
    x, t, mask = inputs()
    mask[0, :2] = False
    with torch.no_grad():
        trained = net.train()(x, t, mask)
        evaluated = net.eval()(x, t, mask)
    torch.testing.assert_close(trained, evaluated, rtol=1e-5, atol=1e-5)


def test_trunk_and_timestep_embedding_start_as_gpt2s():
    """GPT-2's initialisation where d3rlpy's DT has it (issue 17): trunk weights and the
    timestep embedding from N(0, 0.02), biases 0; token embeddings keep torch's default."""
    torch.manual_seed(0)
    model = TokenSequenceModel({"state": 4, "action": 2}, "state", 2,
                               TrunkConfig(embed_dim=64, n_layers=2, max_timestep=500))
    assert abs(float(model.embed_timestep.weight.detach().std()) - 0.02) < 0.002
    for module in model.trunk.modules():
        if isinstance(module, torch.nn.Linear):
            assert abs(float(module.weight.std()) - 0.02) < 0.003
            assert not module.bias.any()
    # torch's default for Linear(4, 64): uniform in +-1/2 (std 0.29), far from 0.02
    assert float(model.embed["state"].weight.std()) > 0.2
