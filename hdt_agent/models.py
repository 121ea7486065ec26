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
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import nn

__all__ = ["TrunkConfig", "CausalTransformer", "TokenSequenceModel"]


@dataclass(frozen=True)
class TrunkConfig:
    embed_dim: int = 128  # width of every token
    n_layers: int = 3  # transformer blocks
    n_heads: int = 1  # attention heads (embed_dim must divide by it)
    dropout: float = 0.1  # on embeddings, attention weights and residual branches
    max_timestep: int = 1000  # episode steps the timestep embedding covers


class CausalSelfAttention(nn.Module):
    def __init__(self, config: TrunkConfig) -> None:
        super().__init__()
        if config.embed_dim % config.n_heads:
            raise ValueError(
                f"embed_dim {config.embed_dim} must divide by n_heads {config.n_heads}")
        self.n_heads = config.n_heads
        self.qkv = nn.Linear(config.embed_dim, 3 * config.embed_dim)  # fused q, k, v
        self.proj = nn.Linear(config.embed_dim, config.embed_dim)
        self.dropout = config.dropout
        self.resid_dropout = nn.Dropout(config.dropout)

    def forward(self, x: torch.Tensor, attn_mask: torch.Tensor,
                rows: torch.Tensor | None = None) -> torch.Tensor:
        """Attend from every token, or only from the tokens at positions ``rows``."""
        B, L, C = x.shape
        hs = C // self.n_heads
        q, k, v = self.qkv(x).split(C, dim=2) if rows is None else (
            F.linear(x[:, rows], self.qkv.weight[:C], self.qkv.bias[:C]),
            *F.linear(x, self.qkv.weight[C:], self.qkv.bias[C:]).split(C, dim=2))
        q = q.view(B, -1, self.n_heads, hs).transpose(1, 2)  # (B, nh, Lq, hs)
        k, v = (t.view(B, L, self.n_heads, hs).transpose(1, 2) for t in (k, v))  # (B, nh, L, hs)
        y = F.scaled_dot_product_attention(  # (B, nh, Lq, hs)
            q, k, v, attn_mask=attn_mask, dropout_p=self.dropout if self.training else 0.0
        )
        y = y.transpose(1, 2).reshape(B, -1, C)
        return self.resid_dropout(self.proj(y))


class MLP(nn.Module):
    def __init__(self, config: TrunkConfig) -> None:
        super().__init__()
        self.fc = nn.Linear(config.embed_dim, 4 * config.embed_dim)
        self.proj = nn.Linear(4 * config.embed_dim, config.embed_dim)
        self.dropout = nn.Dropout(config.dropout)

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
                rows: torch.Tensor | None = None) -> torch.Tensor:
        """With ``rows``, only those tokens' outputs are computed (keys see every token)."""
        if rows is None:
            x = x + self.attn(self.ln_1(x), attn_mask)
        else:
            x = x[:, rows] + self.attn(self.ln_1(x), attn_mask[:, :, rows], rows)
        return x + self.mlp(self.ln_2(x))


class CausalTransformer(nn.Module):
    """GPT trunk over interleaved tokens: no positional embedding (timesteps carry position).

    Attention is causal over tokens and skips padded steps; a padded token still attends to
    itself, so rows that see nothing else stay finite (their outputs are never used).
    """

    def __init__(self, config: TrunkConfig) -> None:
        super().__init__()
        self.config = config
        self.drop = nn.Dropout(config.dropout)
        self.blocks = nn.ModuleList(Block(config) for _ in range(config.n_layers))
        self.ln_f = nn.LayerNorm(config.embed_dim)

    def forward(self, tokens: torch.Tensor, token_mask: torch.Tensor,
                rows: torch.Tensor | None = None) -> torch.Tensor:
        """:param tokens: (B, L, C) embedded tokens. :param token_mask: (B, L) True = real.
        :param rows: positions whose outputs are wanted (default all). The last block computes
            only those, since nothing reads the others; earlier blocks need every token.
        :return: (B, L or len(rows), C)."""
        L = tokens.shape[1]
        causal = torch.ones(L, L, dtype=torch.bool, device=tokens.device).tril()
        eye = torch.eye(L, dtype=torch.bool, device=tokens.device)
        attn_mask = (causal & (token_mask[:, None, :] | eye))[:, None]  # (B, 1, L, L)
        x = self.drop(tokens)
        for block in self.blocks[:-1]:
            x = block(x, attn_mask)
        return self.ln_f(self.blocks[-1](x, attn_mask, rows))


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
        self.embed_ln = nn.LayerNorm(config.embed_dim)
        self.trunk = CausalTransformer(config)
        self.head = nn.Linear(config.embed_dim, out_dim)
        self.squash = out_low is not None
        if self.squash:
            self.register_buffer("out_centre", (out_high + out_low) / 2)
            self.register_buffer("out_half_range", (out_high - out_low) / 2)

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
        B, K = timesteps.shape
        n = len(self.token_names)
        time = self.embed_timestep(timesteps)  # (B, K, C)
        tokens = torch.stack([self.embed[k](inputs[k]) + time for k in self.token_names], dim=2)
        tokens = self.embed_ln(tokens.reshape(B, K * n, -1))  # (B, K*n, C): step-major order
        token_mask = mask.repeat_interleave(n, dim=1)
        steps = torch.arange(K - 1 if last_only else 0, K, device=tokens.device)
        h = self.trunk(tokens, token_mask, rows=steps * n + self.read_index)  # (B, K or 1, C)
        out = self.head(h)
        if self.squash:
            out = self.out_centre + self.out_half_range * torch.tanh(out)
        return out
