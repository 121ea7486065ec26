"""The transformer every sequence model in the project is built from, in plain PyTorch.

One causal trunk (pre-LayerNorm GPT blocks) and one :class:`TokenSequenceModel` that interleaves
per-step tokens, runs the trunk and reads a prediction off one token of each step. HDT's two
levels and the decision transformer are the same class with different token lists:

=============  ==========================  ==============  ======================
model          tokens per step             read from       predicts
=============  ==========================  ==============  ======================
HDT high       (s_t, g_t)                  s_t             g_t (normalised state)
HDT low        (g_t, s_t, a_t)             s_t             a_t (tanh, to bounds)
HDT low + RTG  (R_t, g_t, s_t, a_t)        s_t             a_t
DT             (R_t, s_t, a_t)             s_t             a_t
DT, no return  (s_t, a_t)                  s_t             a_t
=============  ==========================  ==============  ======================

The low level uses the standard DT order with a_t after s_t: the authors' code feeds
(g_t, s_t, a_{t-1}), which hides the latest action from later steps for no gain.

Acting goes through :meth:`TokenSequenceModel.act`, which keeps every layer's keys and values
in a :class:`KVCache` so that a step embeds and attends only its new tokens. A cache is exact
only while the context grows, so a rollout context that reaches K steps restarts from its last
few (``context_keep`` in :class:`~hdt_agent.rollout.RolloutContext`); between restarts each step
costs a few tokens instead of K steps.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import cast

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

__all__ = ["TrunkConfig", "CausalTransformer", "TokenSequenceModel", "KVCache", "Dropout",
           "gpt_init", "masked_cross_entropy", "masked_mse", "register_bounds",
           "squash_to_bounds"]


@dataclass(frozen=True)
class TrunkConfig:
    embed_dim: int = 128  # width of every token
    n_layers: int = 3  # transformer blocks
    n_heads: int = 1  # attention heads (embed_dim must divide by it)
    dropout: float = 0.1  # on embeddings, attention weights and residual branches
    max_timestep: int = 1000  # episode steps the timestep embedding covers


def gpt_init(module: nn.Module) -> None:
    """GPT-2's initialisation, for ``module.apply``: linear weights and embeddings from
    N(0, 0.02), biases 0 (layer norms keep 1 and 0). d3rlpy's and HuggingFace's decision
    transformers start their trunks and timestep embeddings so; with torch's defaults (a
    timestep embedding from N(0, 1), larger than the state's token) our DT took more than
    1,200 steps to leave the data's average return on Hopper (``benchmarks/dt_parity.py``)."""
    if isinstance(module, nn.Linear):
        nn.init.normal_(module.weight, std=0.02)
        if module.bias is not None:
            nn.init.zeros_(module.bias)
    elif isinstance(module, nn.Embedding):
        nn.init.normal_(module.weight, std=0.02)


def additive_mask(allowed: torch.Tensor) -> torch.Tensor:
    """A boolean attention mask as the float one attention adds (0 or -inf), built once per
    forward rather than converted again in every layer."""
    return torch.zeros(allowed.shape, device=allowed.device).masked_fill_(~allowed, float("-inf"))


class Dropout(nn.Dropout):
    """``nn.Dropout`` with a cheaper mask on CPU, the same distribution up to rounding.

    ``bernoulli_`` draws every element on its own: about 3 ms for one 64x60x128 activation on
    the reference CPU, a sixth of a training step over a step's ten dropouts. Here one 64-bit
    draw gives four elements 16 random bits each, which with the backward costs about half. The
    drop probability is rounded to a multiple of 2**-16 and the kept values are scaled by the
    rounded keep probability, so the expectation stays exact. Other devices use ``nn.Dropout``.
    """

    def draws_own_mask(self, x: torch.Tensor) -> bool:
        """Whether this call on ``x`` uses the cheaper mask rather than ``nn.Dropout``'s."""
        return self.training and 0 < self.p < 1 and x.device.type == "cpu"

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if not self.training:  # acting: skip even F.dropout's call
            return x
        if not self.draws_own_mask(x):
            return super().forward(x)
        return x * self._keep_scale(x)

    def _keep_scale(self, x: torch.Tensor) -> torch.Tensor:
        """A random mask shaped like ``x``: 0 where dropped, 1 / keep probability where kept."""
        n = x.numel()
        # random_() with no range leaves the top bit 0, which would bias every fourth lane.
        bits = torch.empty(-(-n // 4), dtype=torch.int64, device=x.device)
        bits.random_(-2**63, 2**63 - 1)
        dropped = round(self.p * 2**16)
        kept = bits.view(torch.int16)[:n].view(x.shape) >= dropped - 2**15
        return kept.to(x.dtype).mul_(2**16 / (2**16 - dropped))


@dataclass
class LayerKV:
    """One layer's cached keys and values, (B, nh, S, hs), and the slots new tokens fill."""

    keys: torch.Tensor
    values: torch.Tensor
    slots: slice | torch.Tensor  # where the m new tokens' keys and values go


def _ring_slots(start: int, m: int, size: int, device: torch.device) -> slice | torch.Tensor:
    """Slots ``start, start + 1, ...`` (m of them) of a ring of ``size``: a slice unless they
    wrap around, since writing through a slice is a plain copy."""
    start %= size
    if start + m <= size:
        return slice(start, start + m)
    return (torch.arange(m, device=device) + start) % size


class KVCache:
    """Every layer's keys and values of a rollout context, for a batch of envs.

    The slots form a ring of K step groups shared by all envs (every env advances one step per
    call): group ``(step) % K`` holds that step's tokens in token order. Attention ignores the
    order of keys, so only ``valid`` (B, K * tokens_per_step) says which slots are in an env's
    context.
    """

    def __init__(self, n_envs: int, context_length: int, tokens_per_step: int,
                 config: TrunkConfig, device: torch.device,
                 dtype: torch.dtype = torch.float32) -> None:
        slots = context_length * tokens_per_step
        hs = config.embed_dim // config.n_heads
        shape = (n_envs, config.n_heads, slots, hs)
        self.keys = [torch.zeros(shape, device=device, dtype=dtype)
                     for _ in range(config.n_layers)]
        self.values = [torch.zeros(shape, device=device, dtype=dtype)
                       for _ in range(config.n_layers)]
        self.valid = torch.zeros(n_envs, slots, dtype=torch.bool, device=device)
        self.context_length = context_length
        self.group = -1  # ring group of the current step


class CausalSelfAttention(nn.Module):
    def __init__(self, config: TrunkConfig) -> None:
        super().__init__()
        if config.embed_dim % config.n_heads:
            raise ValueError(
                f"embed_dim {config.embed_dim} must divide by n_heads {config.n_heads}")
        self.n_heads = config.n_heads
        self.qkv = nn.Linear(config.embed_dim, 3 * config.embed_dim)  # fused q, k, v
        self.proj = nn.Linear(config.embed_dim, config.embed_dim)
        self.attn_dropout = Dropout(config.dropout)
        self.resid_dropout = Dropout(config.dropout)

    def forward(self, x: torch.Tensor, attn_mask: torch.Tensor,
                rows: slice | None = None, kv: LayerKV | None = None) -> torch.Tensor:
        """Attend from every token, or only from the tokens at positions ``rows``. With
        ``kv``, x's keys and values first go into the cache and attention spans the cache."""
        B, L, C = x.shape
        hs = C // self.n_heads
        q, k, v = self.qkv(x).split(C, dim=2) if rows is None else (
            F.linear(x[:, rows], self.qkv.weight[:C], self.qkv.bias[:C]),
            *F.linear(x, self.qkv.weight[C:], self.qkv.bias[C:]).split(C, dim=2))
        q = q.view(B, -1, self.n_heads, hs).transpose(1, 2)  # (B, nh, Lq, hs)
        k, v = (t.view(B, L, self.n_heads, hs).transpose(1, 2) for t in (k, v))  # (B, nh, L, hs)
        if kv is not None:
            # (cast: a cache made outside autocast can meet bfloat16 keys)
            kv.keys[:, :, kv.slots] = k.to(kv.keys.dtype)
            kv.values[:, :, kv.slots] = v.to(kv.values.dtype)
            k, v = kv.keys, kv.values
        if self.attn_dropout.draws_own_mask(x):
            # What sdpa computes on CPU when it drops attention weights, with Dropout's mask.
            weights = (q @ k.transpose(-2, -1) * hs**-0.5 + attn_mask).softmax(dim=-1)
            y = self.attn_dropout(weights) @ v
        else:
            y = F.scaled_dot_product_attention(  # (B, nh, Lq, hs)
                q, k, v, attn_mask=attn_mask,
                dropout_p=self.attn_dropout.p if self.training else 0.0)
        y = y.transpose(1, 2).reshape(B, -1, C)
        return self.resid_dropout(self.proj(y))


class MLP(nn.Module):
    def __init__(self, config: TrunkConfig) -> None:
        super().__init__()
        self.fc = nn.Linear(config.embed_dim, 4 * config.embed_dim)
        self.proj = nn.Linear(4 * config.embed_dim, config.embed_dim)
        self.dropout = Dropout(config.dropout)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.dropout(self.proj(F.gelu(self.fc(x))))


class Block(nn.Module):
    def __init__(self, config: TrunkConfig) -> None:
        super().__init__()
        self.ln_1 = nn.LayerNorm(config.embed_dim)
        self.attn = CausalSelfAttention(config)
        self.ln_2 = nn.LayerNorm(config.embed_dim)
        self.mlp = MLP(config)

    def forward(self, x: torch.Tensor, attn_mask: torch.Tensor,
                rows: slice | None = None, kv: LayerKV | None = None) -> torch.Tensor:
        """With ``rows``, only those tokens' outputs are computed (keys see every token)."""
        if rows is None:
            x = x + self.attn(self.ln_1(x), attn_mask, kv=kv)
        else:
            x = x[:, rows] + self.attn(self.ln_1(x), attn_mask[:, :, rows], rows, kv)
        return x + self.mlp(self.ln_2(x))


class CausalTransformer(nn.Module):
    """GPT trunk over interleaved tokens: no positional embedding (timesteps carry position).

    Attention is causal over tokens and skips padded steps; a padded token still attends to
    itself, so rows that see nothing else stay finite (their outputs are never used).
    """

    def __init__(self, config: TrunkConfig) -> None:
        super().__init__()
        self.config = config
        self.drop = Dropout(config.dropout)
        self.blocks = nn.ModuleList(Block(config) for _ in range(config.n_layers))
        self.ln_f = nn.LayerNorm(config.embed_dim)
        self.apply(gpt_init)

    def forward(self, tokens: torch.Tensor, token_mask: torch.Tensor,
                rows: slice | None = None) -> torch.Tensor:
        """:param tokens: (B, L, C) embedded tokens. :param token_mask: (B, L) True = real.
        :param rows: a slice of the positions whose outputs are wanted (default all). The last
            block computes only those, since nothing reads the others; earlier blocks need every
            token.
        :return: (B, L or len(rows), C)."""
        L = tokens.shape[1]
        causal = torch.ones(L, L, dtype=torch.bool, device=tokens.device).tril()
        eye = torch.eye(L, dtype=torch.bool, device=tokens.device)
        attn_mask = additive_mask(causal & (token_mask[:, None, :] | eye))[:, None]  # (B,1,L,L)
        return self.run(tokens, attn_mask, rows)

    def run(self, tokens: torch.Tensor, attn_mask: torch.Tensor, rows: slice | None,
            kv: list[LayerKV] | None = None) -> torch.Tensor:
        """The blocks on ``tokens`` under an additive (B, 1, L, L or S) mask, optionally through
        per-layer caches ``kv`` (then the mask's columns are the cache's slots)."""
        layers: list[LayerKV | None] = [*kv] if kv else [None] * len(self.blocks)
        x = self.drop(tokens)
        for block, layer_kv in zip(self.blocks[:-1], layers[:-1], strict=True):
            x = block(x, attn_mask, kv=layer_kv)
        return self.ln_f(self.blocks[-1](x, attn_mask, rows, layers[-1]))


def masked_mse(prediction: torch.Tensor, target: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """Mean squared error over the masked steps of a batch of windows (0 when none is)."""
    squared = ((prediction - target) ** 2).mean(dim=-1)  # (B, K)
    return (squared * mask).sum() / mask.sum().clamp(min=1)


def masked_cross_entropy(logits: torch.Tensor, target: torch.Tensor,
                         mask: torch.Tensor) -> torch.Tensor:
    """Mean cross-entropy of ``logits`` (B, K, n) against one-hot ``target`` rows (B, K, n) over
    the masked steps of a batch of windows (0 when none is): a Discrete policy's loss."""
    nll = -(target * logits.float().log_softmax(dim=-1)).sum(dim=-1)  # (B, K)
    return (nll * mask).sum() / mask.sum().clamp(min=1)


def register_bounds(module: nn.Module, out_low: torch.Tensor | None,
                    out_high: torch.Tensor | None) -> None:
    """Let :func:`squash_to_bounds` map ``module``'s outputs into ``[out_low, out_high]``: the
    buffers ``out_centre`` and ``out_half_range`` (saved with the weights); none when the
    bounds are ``None``."""
    if (out_low is None) != (out_high is None):
        raise ValueError("give both out_low and out_high, or neither")
    # torch types Module.__setattr__ for tensors and modules, but any plain attribute works.
    module.squash = out_low is not None  # type: ignore[assignment]
    if out_low is not None and out_high is not None:
        module.register_buffer("out_centre", (out_high + out_low) / 2)
        module.register_buffer("out_half_range", (out_high - out_low) / 2)


def squash_to_bounds(module: nn.Module, out: torch.Tensor) -> torch.Tensor:
    """``out`` through tanh into the bounds :func:`register_bounds` gave ``module``, if any."""
    if not module.squash:
        return out
    # The buffers register_bounds made (Module.__getattr__ is typed Tensor | Module).
    centre, half_range = cast(torch.Tensor, module.out_centre), cast(torch.Tensor,
                                                                      module.out_half_range)
    return centre + half_range * torch.tanh(out)


class TokenSequenceModel(nn.Module):
    """Interleaves per-step tokens, runs the causal trunk, predicts from one token per step.

    :param token_dims: ordered ``{name: input width}`` of the tokens of one step, e.g.
        ``{"subgoal": 4, "state": 4, "action": 2}``.
    :param read_from: the token whose output makes the step's prediction.
    :param out_dim: width of the prediction.
    :param config: the trunk's hyper-parameters.
    :param out_low: with ``out_high``, squash the output with tanh into these bounds (actions).
    """

    def __init__(
        self,
        token_dims: dict[str, int],
        read_from: str,
        out_dim: int,
        config: TrunkConfig,
        out_low: torch.Tensor | None = None,
        out_high: torch.Tensor | None = None,
    ) -> None:
        super().__init__()
        if read_from not in token_dims:
            raise ValueError(f"read_from {read_from!r} is not one of the tokens {list(token_dims)}")
        self.token_names = list(token_dims)
        self.read_index = self.token_names.index(read_from)
        self.embed = nn.ModuleDict(
            {k: nn.Linear(d, config.embed_dim) for k, d in token_dims.items()})
        self.embed_timestep = nn.Embedding(config.max_timestep, config.embed_dim)
        gpt_init(self.embed_timestep)  # the token embeddings and the head keep torch's
        self.embed_ln = nn.LayerNorm(config.embed_dim)
        self.trunk = CausalTransformer(config)
        self.head = nn.Linear(config.embed_dim, out_dim)
        register_bounds(self, out_low, out_high)

    def forward(
        self,
        inputs: dict[str, torch.Tensor],
        timesteps: torch.Tensor,
        mask: torch.Tensor,
        last_only: bool = False,
    ) -> torch.Tensor:
        """:param inputs: per token name, (B, K, width). :param timesteps: (B, K) int64.
        :param mask: (B, K) bool, True on real steps. :param last_only: predict only for the
        last step (acting). :return: (B, K, out_dim), or (B, 1, out_dim) with ``last_only``."""
        K = timesteps.shape[1]
        n = len(self.token_names)
        tokens = self._embed(inputs, timesteps)
        token_mask = mask.repeat_interleave(n, dim=1)
        first = (K - 1) * n if last_only else 0  # a slice: the read tokens stay a view
        rows = slice(first + self.read_index, None, n)
        return self._read(self.trunk(tokens, token_mask, rows=rows))

    def _embed(self, inputs: dict[str, torch.Tensor], timesteps: torch.Tensor) -> torch.Tensor:
        """(B, K * n, C) tokens in step-major order."""
        B, K = timesteps.shape
        time = self.embed_timestep(timesteps)  # (B, K, C)
        tokens = torch.stack([self.embed[k](inputs[k]) + time for k in self.token_names], dim=2)
        return self.embed_ln(tokens.reshape(B, K * len(self.token_names), -1))

    def _read(self, h: torch.Tensor) -> torch.Tensor:
        return squash_to_bounds(self, self.head(h))

    def new_cache(self, n_envs: int, context_length: int) -> KVCache:
        """An empty cache for :meth:`act` on ``n_envs`` envs and a K-step context, in the
        autocast dtype when made under ``torch.autocast`` (the keys' own dtype there)."""
        device = self.head.weight.device
        dtype = (torch.get_autocast_dtype(device.type)
                 if torch.is_autocast_enabled(device.type) else torch.float32)
        return KVCache(n_envs, context_length, len(self.token_names), self.trunk.config,
                       device, dtype)

    def act(
        self,
        inputs: dict[str, torch.Tensor],
        timesteps: torch.Tensor,
        mask: torch.Tensor,
        fresh: np.ndarray,
        cache: KVCache,
    ) -> torch.Tensor:
        """The last step's prediction, equal to ``forward(..., last_only=True)[:, -1]``.

        Call once per env step with the context's window (``inputs``, ``timesteps``, ``mask``
        as for :meth:`forward`, the current step last; tokens after the read token of the
        current step are not used). Envs whose context continues the previous call's by one
        step run only their new tokens against the cache; envs marked ``fresh`` (a new episode
        or a restarted context) recompute their whole context into it.

        :param fresh: (B,) bool, True where the context does not extend the previous call's.
        :param cache: this model's cache for these envs, from :meth:`new_cache`.
        :return: (B, out_dim).
        """
        n, r = len(self.token_names), self.read_index
        K = cache.context_length
        cache.group = (cache.group + 1) % K
        fresh_rows, continuing = np.flatnonzero(fresh), np.flatnonzero(~fresh)
        parts = []
        if len(continuing):
            # New tokens: the previous step's tokens after its read token, then the current
            # step's up to its read token, which is last.
            rows = slice(None) if len(continuing) == len(fresh) else continuing
            tokens = self._embed({k: v[rows, -2:] for k, v in inputs.items()},
                                 timesteps[rows, -2:])
            parts.append((continuing, self._extend(
                cache, continuing, tokens[:, r + 1:n + r + 1],
                _ring_slots((cache.group - 1) * n + r + 1, n, K * n, mask.device), cache.valid,
                torch.ones(len(continuing), n, dtype=torch.bool, device=mask.device))))
        if len(fresh_rows):
            steps = int(mask[fresh_rows].sum(1).max())
            m = steps * n - (n - r - 1)  # the context's tokens up to the current read token
            tokens = self._embed({k: v[fresh_rows, -steps:] for k, v in inputs.items()},
                                 timesteps[fresh_rows, -steps:])[:, :m]
            real = mask[fresh_rows, -steps:].repeat_interleave(n, dim=1)[:, :m]
            parts.append((fresh_rows, self._extend(
                cache, fresh_rows, tokens,
                _ring_slots((cache.group + 1 - steps) * n, m, K * n, mask.device),
                torch.zeros_like(cache.valid), real)))
        if len(parts) == 1:
            return parts[0][1]
        out = torch.empty(mask.shape[0], self.head.out_features, device=mask.device)
        for rows, value in parts:
            out[rows] = value
        return out

    def _extend(self, cache: KVCache, rows: np.ndarray, tokens: torch.Tensor,
                slots: slice | torch.Tensor, keep: torch.Tensor,
                real: torch.Tensor) -> torch.Tensor:
        """Run ``tokens`` (b, m, C) of envs ``rows`` into ``slots`` of the cache, attending to
        the kept slots (``keep``, (B, S), updated in place) and causally to each other (``real``,
        (b, m): which new tokens are real steps; padded ones attend to themselves only, as in
        forward). Slots outside an env's context are never valid: a fresh context starts from
        no valid slot, and a continuing one only adds its new tokens."""
        whole = len(rows) == cache.valid.shape[0]
        index = None if whole else torch.as_tensor(rows, device=tokens.device)
        keep = keep if whole else keep[index]
        m = tokens.shape[1]
        causal = torch.ones(m, m, dtype=torch.bool, device=tokens.device).tril()
        eye = torch.eye(m, dtype=torch.bool, device=tokens.device)
        attn_mask = keep[:, None, :].repeat(1, m, 1)  # (b, m, S)
        attn_mask[:, :, slots] = causal & (real[:, None, :] | eye)
        layers = [LayerKV(k if whole else k[index], v if whole else v[index], slots)
                  for k, v in zip(cache.keys, cache.values, strict=True)]
        h = self.trunk.run(tokens, additive_mask(attn_mask)[:, None], slice(m - 1, m), layers)
        keep[:, slots] = real
        if whole:
            cache.valid = keep
        else:
            cache.valid[index] = keep
            for layer, k, v in zip(layers, cache.keys, cache.values, strict=True):
                k[index], v[index] = layer.keys, layer.values
        return self._read(h[:, 0])
