"""The TP-Transformer network (thesis §3.4, Fig. 3.10): an encoder-decoder transformer.

One shared linear layer embeds object tokens and decoder (gripper) tokens alike; the
encoder has no positional encoding, so the prediction does not depend on the objects'
order; the decoder adds the sinusoidal encoding of eq. 3.6 and decodes every step at once.
Layers are post-norm like the original transformer (and torch.nn.Transformer, whose
parameter count this matches exactly). The head maps each step to a pose [p (3), q (4)]
with q normalised to unit length.

Masks are boolean, True = a real token: `object_mask` (B, O) marks real objects (scenes
have different object counts), `step_mask` (B, T) marks real steps (tasks have different
lengths). Padded tokens are never attended to, so their values cannot reach a real output.
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import nn

from tptraj.models.transformer.configuration import NetworkConfig


def sinusoidal_encoding(n_steps: int, d_model: int) -> torch.Tensor:
    """Eq. 3.6: pe[pos, 2i] = sin(pos / 10000^(2i/d)), pe[pos, 2i+1] = cos(same). (T, D)"""
    pos = torch.arange(n_steps, dtype=torch.float32)[:, None]  # (T, 1)
    rate = torch.exp(torch.arange(0, d_model, 2, dtype=torch.float32)
                     * (-math.log(10000.0) / d_model))  # (D/2,)
    pe = torch.zeros(n_steps, d_model)
    pe[:, 0::2] = torch.sin(pos * rate)
    pe[:, 1::2] = torch.cos(pos * rate)
    return pe


class Attention(nn.Module):
    """Multi-head attention of queries x over keys/values `context` (x again for self-attention)."""

    def __init__(self, d_model: int, n_heads: int, dropout: float) -> None:
        super().__init__()
        assert d_model % n_heads == 0, f"d_model {d_model} not divisible by n_heads {n_heads}"
        self.n_heads = n_heads
        self.q = nn.Linear(d_model, d_model)
        self.kv = nn.Linear(d_model, 2 * d_model)
        self.proj = nn.Linear(d_model, d_model)
        self.dropout = dropout

    def forward(self, x: torch.Tensor, context: torch.Tensor,
                allowed: torch.Tensor) -> torch.Tensor:
        # x (B, Tq, D), context (B, Tk, D), allowed (B, 1 | Tq, Tk) bool
        b, tq, d = x.shape
        tk = context.shape[1]
        h = self.n_heads
        q = self.q(x).view(b, tq, h, d // h).transpose(1, 2)  # (B, H, Tq, Dh)
        k, v = self.kv(context).split(d, dim=2)
        k = k.view(b, tk, h, d // h).transpose(1, 2)  # (B, H, Tk, Dh)
        v = v.view(b, tk, h, d // h).transpose(1, 2)  # (B, H, Tk, Dh)
        y = F.scaled_dot_product_attention(q, k, v, attn_mask=allowed[:, None],
                                           dropout_p=self.dropout if self.training else 0.0)
        return self.proj(y.transpose(1, 2).reshape(b, tq, d))  # (B, Tq, D)


class FeedForward(nn.Module):
    def __init__(self, d_model: int, d_ff: int, dropout: float) -> None:
        super().__init__()
        self.up = nn.Linear(d_model, d_ff)
        self.down = nn.Linear(d_ff, d_model)
        self.drop = nn.Dropout(dropout)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.down(self.drop(F.relu(self.up(x))))  # (B, T, D)


class EncoderLayer(nn.Module):
    def __init__(self, cfg: NetworkConfig) -> None:
        super().__init__()
        self.attn = Attention(cfg.d_model, cfg.n_heads, cfg.dropout)
        self.ff = FeedForward(cfg.d_model, cfg.d_ff, cfg.dropout)
        self.norm1 = nn.LayerNorm(cfg.d_model)
        self.norm2 = nn.LayerNorm(cfg.d_model)
        self.drop = nn.Dropout(cfg.dropout)

    def forward(self, x: torch.Tensor, allowed: torch.Tensor) -> torch.Tensor:
        # x (B, O, D), allowed (B, 1, O)
        x = self.norm1(x + self.drop(self.attn(x, x, allowed)))
        return self.norm2(x + self.drop(self.ff(x)))  # (B, O, D)


class DecoderLayer(nn.Module):
    def __init__(self, cfg: NetworkConfig) -> None:
        super().__init__()
        self.self_attn = Attention(cfg.d_model, cfg.n_heads, cfg.dropout)
        self.cross_attn = Attention(cfg.d_model, cfg.n_heads, cfg.dropout)
        self.ff = FeedForward(cfg.d_model, cfg.d_ff, cfg.dropout)
        self.norm1 = nn.LayerNorm(cfg.d_model)
        self.norm2 = nn.LayerNorm(cfg.d_model)
        self.norm3 = nn.LayerNorm(cfg.d_model)
        self.drop = nn.Dropout(cfg.dropout)

    def forward(self, x: torch.Tensor, memory: torch.Tensor, self_allowed: torch.Tensor,
                memory_allowed: torch.Tensor) -> torch.Tensor:
        # x (B, T, D), memory (B, O, D), self_allowed (B, T | 1, T), memory_allowed (B, 1, O)
        x = self.norm1(x + self.drop(self.self_attn(x, x, self_allowed)))
        x = self.norm2(x + self.drop(self.cross_attn(x, memory, memory_allowed)))
        return self.norm3(x + self.drop(self.ff(x)))  # (B, T, D)


class TPTransformerNet(nn.Module):
    """Scene tokens + per-step gripper tokens -> one pose per step."""

    def __init__(self, cfg: NetworkConfig) -> None:
        super().__init__()
        self.cfg = cfg
        self.embed = nn.Linear(cfg.token_width, cfg.d_model)  # shared by both sequences
        self.encoder = nn.ModuleList(EncoderLayer(cfg) for _ in range(cfg.n_encoder_layers))
        self.encoder_norm = nn.LayerNorm(cfg.d_model)
        self.decoder = nn.ModuleList(DecoderLayer(cfg) for _ in range(cfg.n_decoder_layers))
        self.decoder_norm = nn.LayerNorm(cfg.d_model)
        self.drop = nn.Dropout(cfg.dropout)
        self.head = nn.Linear(cfg.d_model, 7)

    def forward(self, objects: torch.Tensor, object_mask: torch.Tensor, queries: torch.Tensor,
                step_mask: torch.Tensor) -> torch.Tensor:
        # objects (B, O, F), object_mask (B, O), queries (B, T, F), step_mask (B, T)
        _, t, f = queries.shape
        assert objects.shape[2] == f == self.cfg.token_width, \
            f"token width: objects {objects.shape[2]}, queries {f}, expected {self.cfg.token_width}"
        assert bool(object_mask.any(dim=1).all()), "every scene needs at least one real object"
        object_allowed = object_mask[:, None, :]  # (B, 1, O)
        step_allowed = step_mask[:, None, :]  # (B, 1, T)
        if self.cfg.causal:
            past = torch.ones(t, t, dtype=torch.bool, device=queries.device).tril()
            step_allowed = step_allowed & past[None]  # (B, T, T)
        memory = self.embed(objects)  # (B, O, D) — no positional encoding: order-invariant
        for layer in self.encoder:
            memory = layer(memory, object_allowed)
        memory = self.encoder_norm(memory)
        pe = sinusoidal_encoding(t, self.cfg.d_model).to(queries.device)  # (T, D)
        x = self.drop(self.embed(queries) + pe[None])  # (B, T, D)
        for dec in self.decoder:
            x = dec(x, memory, step_allowed, object_allowed)
        out = self.head(self.decoder_norm(x))  # (B, T, 7)
        q = F.normalize(out[..., 3:], dim=-1, eps=1e-8)
        return torch.cat([out[..., :3], q], dim=-1)  # (B, T, 7)


def count_parameters(module: nn.Module) -> int:
    return sum(p.numel() for p in module.parameters())
