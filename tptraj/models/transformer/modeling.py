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

With `decoder_stride` s > 1 the decoder gets one token per s steps only (steps 0, s, 2s, …,
up to the first multiple of s at or past a demo's last step: its "anchors", J of them) and
the steps between two anchors are interpolated linearly; the decoder's cost falls ~s-fold
(its self-attention ~s²-fold). A demo's anchors depend on its own length only, so its
prediction does not depend on what it is batched with.

Dropout (on the residual branches, the feed-forward hidden layer, the decoder input and the
attention weights, as in torch.nn.Transformer) is `dropout` below, not torch's: the same
distribution, drawn ~4x faster on CPU.
"""

from __future__ import annotations

import math
from typing import TypeVar

import torch
import torch.nn.functional as F
from torch import nn

from tptraj.models.transformer.configuration import NetworkConfig

Count = TypeVar("Count", int, torch.Tensor)  # a step count, or a tensor of them


def sinusoidal_encoding(n_steps: int, d_model: int) -> torch.Tensor:
    """Eq. 3.6: pe[pos, 2i] = sin(pos / 10000^(2i/d)), pe[pos, 2i+1] = cos(same). (T, D)"""
    pos = torch.arange(n_steps, dtype=torch.float32)[:, None]  # (T, 1)
    rate = torch.exp(
        torch.arange(0, d_model, 2, dtype=torch.float32) * (-math.log(10000.0) / d_model)
    )  # (D/2,)
    pe = torch.zeros(n_steps, d_model)
    pe[:, 0::2] = torch.sin(pos * rate)
    pe[:, 1::2] = torch.cos(pos * rate)
    return pe


def dropout(
    x: torch.Tensor, p: float, training: bool, generator: torch.Generator | None = None
) -> torch.Tensor:
    """Inverted dropout: each entry of x is zeroed with probability p (rounded to a multiple
    of 2^-15) and the rest are scaled by 1 / (1 - p), as F.dropout does, with masks drawn from
    `generator` (None: torch's default one). The network's own generator (`use_generator`)
    lets several networks train at once in one process, each with its own masks.

    Why not F.dropout: torch's CPU bernoulli_ draws one random number per entry (~9 ns each)
    and took ~40 % of a training step of the benchmark's transformer on 2 cores (0.48 s per
    batch of 32; 0.34 s with this). Here one 64-bit draw gives the 15-bit uniforms of 4 entries.
    """
    if not training or p == 0.0:
        return x
    n = x.numel()
    words = torch.empty(-(-n // 4), dtype=torch.int64, device=x.device)
    words.random_(generator=generator)  # [0, 2^63)
    # four 16-bit lanes per word; the top lane's sign bit is always 0, so use 15 bits of each
    lanes = words.view(torch.int16)[:n].view(x.shape)
    cut = round(p * 32768)
    keep = torch.bitwise_and(lanes, 0x7FFF) >= cut  # P(keep) = 1 - cut / 2^15
    return x * keep.to(x.dtype).mul_(32768 / (32768 - cut))


class Dropout(nn.Module):
    """nn.Dropout's interface over `dropout`."""

    def __init__(self, p: float) -> None:
        super().__init__()
        assert 0.0 <= p < 1.0, f"dropout p must be in [0, 1), got {p}"
        self.p = p
        self.generator: torch.Generator | None = None  # set by TPTransformerNet.use_generator

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return dropout(x, self.p, self.training, self.generator)

    def extra_repr(self) -> str:
        return f"p={self.p}"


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
        self.generator: torch.Generator | None = None  # set by TPTransformerNet.use_generator

    def forward(
        self, x: torch.Tensor, context: torch.Tensor, allowed: torch.Tensor | None
    ) -> torch.Tensor:
        # x (B, Tq, D), context (B, Tk, D), allowed (B, 1 | Tq, Tk) bool or None (all allowed:
        # lets scaled_dot_product_attention take its fused path)
        b, tq, d = x.shape
        tk = context.shape[1]
        h = self.n_heads
        q = self.q(x).view(b, tq, h, d // h).transpose(1, 2)  # (B, H, Tq, Dh)
        k, v = self.kv(context).split(d, dim=2)
        k = k.view(b, tk, h, d // h).transpose(1, 2)  # (B, H, Tk, Dh)
        v = v.view(b, tk, h, d // h).transpose(1, 2)  # (B, H, Tk, Dh)
        mask = None if allowed is None else allowed[:, None]  # (B, 1, 1 | Tq, Tk)
        if self.training and self.dropout > 0.0:
            # what scaled_dot_product_attention computes on CPU with dropout_p > 0 (its math
            # path), with our faster dropout on the weights; every query has an allowed key
            scores = (q @ k.transpose(-2, -1)) * (1.0 / math.sqrt(d // h))  # (B, H, Tq, Tk)
            if mask is not None:
                scores = scores.masked_fill(~mask, float("-inf"))
            weights = dropout(scores.softmax(dim=-1), self.dropout, True, self.generator)
            y = weights @ v  # (B, H, Tq, Dh)
        else:
            y = F.scaled_dot_product_attention(q, k, v, attn_mask=mask)
        return self.proj(y.transpose(1, 2).reshape(b, tq, d))  # (B, Tq, D)


class FeedForward(nn.Module):
    def __init__(self, d_model: int, d_ff: int, dropout: float) -> None:
        super().__init__()
        self.up = nn.Linear(d_model, d_ff)
        self.down = nn.Linear(d_ff, d_model)
        self.drop = Dropout(dropout)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.down(self.drop(F.relu(self.up(x))))  # (B, T, D)


class EncoderLayer(nn.Module):
    def __init__(self, cfg: NetworkConfig) -> None:
        super().__init__()
        self.attn = Attention(cfg.d_model, cfg.n_heads, cfg.attention_p)
        self.ff = FeedForward(cfg.d_model, cfg.d_ff, cfg.dropout)
        self.norm1 = nn.LayerNorm(cfg.d_model)
        self.norm2 = nn.LayerNorm(cfg.d_model)
        self.drop = Dropout(cfg.dropout)

    def forward(self, x: torch.Tensor, allowed: torch.Tensor) -> torch.Tensor:
        # x (B, O, D), allowed (B, 1, O)
        x = self.norm1(x + self.drop(self.attn(x, x, allowed)))
        return self.norm2(x + self.drop(self.ff(x)))  # (B, O, D)


class DecoderLayer(nn.Module):
    def __init__(self, cfg: NetworkConfig) -> None:
        super().__init__()
        self.self_attn = Attention(cfg.d_model, cfg.n_heads, cfg.attention_p)
        self.cross_attn = Attention(cfg.d_model, cfg.n_heads, cfg.attention_p)
        self.ff = FeedForward(cfg.d_model, cfg.d_ff, cfg.dropout)
        self.norm1 = nn.LayerNorm(cfg.d_model)
        self.norm2 = nn.LayerNorm(cfg.d_model)
        self.norm3 = nn.LayerNorm(cfg.d_model)
        self.drop = Dropout(cfg.dropout)

    def forward(
        self,
        x: torch.Tensor,
        memory: torch.Tensor,
        self_allowed: torch.Tensor | None,
        memory_allowed: torch.Tensor,
    ) -> torch.Tensor:
        # x (B, T, D), memory (B, O, D), self_allowed (B, T | 1, T) or None (all steps real),
        # memory_allowed (B, 1, O)
        return self.scene_block(self.self_block(x, self_allowed), memory, memory_allowed)

    def self_block(self, x: torch.Tensor, self_allowed: torch.Tensor | None) -> torch.Tensor:
        return self.norm1(x + self.drop(self.self_attn(x, x, self_allowed)))  # (B, T, D)

    def scene_block(
        self, x: torch.Tensor, memory: torch.Tensor, memory_allowed: torch.Tensor
    ) -> torch.Tensor:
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
        self.drop = Dropout(cfg.dropout)
        self.head = nn.Linear(cfg.d_model, 7)

    def forward(
        self,
        objects: torch.Tensor,
        object_mask: torch.Tensor,
        queries: torch.Tensor,
        step_mask: torch.Tensor,
        prior: torch.Tensor | None = None,
    ) -> torch.Tensor:
        # objects (B, O, F), object_mask (B, O), queries (B, T, F), step_mask (B, T);
        # prior (B | 1, T, 7): a pose the head's output is added to (before q is normalised)
        assert objects.shape[2] == queries.shape[2] == self.cfg.token_width, (
            f"token width: objects {objects.shape[2]}, queries {queries.shape[2]}, "
            f"expected {self.cfg.token_width}"
        )
        memory, object_allowed = self.encode_scene(objects, object_mask)
        x, step_allowed = self.query_stream(queries, step_mask)
        return self.decode(x, step_allowed, memory, object_allowed, queries.shape[1], prior)

    def use_generator(self, generator: torch.Generator | None) -> None:
        """Draw every dropout mask from `generator` (None: torch's default generator)."""
        for module in self.modules():
            if isinstance(module, Dropout | Attention):
                module.generator = generator

    @property
    def first_decoder_layer(self) -> DecoderLayer:
        layer = self.decoder[0]
        assert isinstance(layer, DecoderLayer)
        return layer

    # The three parts of forward. Only `encode_scene` and `decode` see the scene: the decoder's
    # input and its first self-attention block (`query_stream`) depend on the task and the
    # length alone, so inference computes them once per (task, length) and broadcasts them.

    def query_stream(
        self, queries: torch.Tensor, step_mask: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor | None]:
        # queries (B, T, F), step_mask (B, T) -> the first decoder block's self-attention output
        # (B, J, D) and the decoder tokens' allowed attention (see step_attention)
        step_allowed = self.step_attention(self.anchor_mask(step_mask))
        x = self.decoder_input(self.anchor_queries(queries))
        return self.first_decoder_layer.self_block(x, step_allowed), step_allowed

    def encode_scene(
        self, objects: torch.Tensor, object_mask: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]:
        # objects (B, O, F), object_mask (B, O) -> memory (B, O, D), object_allowed (B, 1, O)
        assert bool(object_mask.any(dim=1).all()), "every scene needs at least one real object"
        object_allowed = object_mask[:, None, :]
        memory = self.embed(objects)  # no positional encoding: order-invariant
        for layer in self.encoder:
            memory = layer(memory, object_allowed)
        return self.encoder_norm(memory), object_allowed

    # --- decoder anchors (decoder_stride): identities when the stride is 1 ---

    def n_anchors(self, n_steps: Count) -> Count:
        """Decoder tokens J for n_steps steps (an int, or a tensor of them): steps 0, s, …,
        ceil((n_steps − 1) / s)·s."""
        return -(-(n_steps - 1) // self.cfg.decoder_stride) + 1

    def anchor_queries(self, queries: torch.Tensor) -> torch.Tensor:
        # queries (B, T, F) -> (B, J, F); every step's token is the same (type, task, zero
        # pose): the step is told by the positional encoding alone
        if self.cfg.decoder_stride == 1:
            return queries
        return queries[:, :1].expand(-1, self.n_anchors(queries.shape[1]), -1)

    def anchor_mask(self, step_mask: torch.Tensor) -> torch.Tensor:
        # step_mask (B, T) -> (B, J): the anchors that a demo's real steps interpolate from
        if self.cfg.decoder_stride == 1:
            return step_mask
        needed = self.n_anchors(step_mask.sum(dim=1, keepdim=True))  # (B, 1)
        j = torch.arange(self.n_anchors(step_mask.shape[1]), device=step_mask.device)
        return j[None] < needed  # (B, J)

    def upsample(self, x: torch.Tensor, n_steps: int) -> torch.Tensor:
        # x (B, J, C) at the anchors -> (B, n_steps, C), linear between neighbouring anchors
        s = self.cfg.decoder_stride
        if s == 1:
            return x
        t = torch.arange(n_steps, device=x.device)
        left = torch.clamp(t // s, max=x.shape[1] - 1)
        right = torch.clamp(left + 1, max=x.shape[1] - 1)
        w = ((t % s).to(x.dtype) / s)[None, :, None]  # (1, T, 1)
        return x[:, left] * (1 - w) + x[:, right] * w

    def step_attention(self, step_mask: torch.Tensor) -> torch.Tensor | None:
        """(B, 1 | T, T) allowed self-attention between decoder tokens (steps, or anchors:
        pass `anchor_mask(step_mask)`); None when every token is real and attention is
        bidirectional (the fused attention kernel then applies)."""
        t = step_mask.shape[1]
        allowed: torch.Tensor | None = None if bool(step_mask.all()) else step_mask[:, None, :]
        if self.cfg.causal:
            past = torch.ones(t, t, dtype=torch.bool, device=step_mask.device).tril()[None]
            allowed = past if allowed is None else allowed & past  # (B | 1, T, T)
        return allowed

    def decoder_input(self, queries: torch.Tensor) -> torch.Tensor:
        # queries (B, J, F) from anchor_queries -> (B, J, D): the shared embedding plus the
        # sinusoidal encoding of each token's step (j · decoder_stride)
        s = self.cfg.decoder_stride
        x = self.embed(queries)
        pe = sinusoidal_encoding(queries.shape[1] * s, self.cfg.d_model)[::s]
        return self.drop(x + pe[None].to(x.device, x.dtype))

    def decode(
        self,
        x: torch.Tensor,
        step_allowed: torch.Tensor | None,
        memory: torch.Tensor,
        object_allowed: torch.Tensor,
        n_steps: int,
        prior: torch.Tensor | None = None,
    ) -> torch.Tensor:
        # x (B | 1, J, D) after the first decoder layer's self-attention block -> (B, T, 7),
        # T = n_steps
        x = self.first_decoder_layer.scene_block(
            x.expand(memory.shape[0], -1, -1), memory, object_allowed
        )
        for dec in self.decoder[1:]:
            x = dec(x, memory, step_allowed, object_allowed)
        out = self.upsample(self.head(self.decoder_norm(x)), n_steps)
        if prior is not None:
            out = out + prior
        q = F.normalize(out[..., 3:], dim=-1, eps=1e-8)
        return torch.cat([out[..., :3], q], dim=-1)


def count_parameters(module: nn.Module) -> int:
    return sum(p.numel() for p in module.parameters())
