"""SeamGPT: seams written as coordinate tokens by a point-cloud-conditioned hourglass transformer.

Pure torch; the design follows the ArtUV paper's description of SeamGPT (Sec. 4.1 and the appendix),
Meshtron's hourglass decoder and Hourglass Transformers (Nawrot et al. 2021).  What the paper does not
say was chosen here and is marked "chosen".

Tokens
    ``0 .. n_bins-1`` are quantised coordinates (10 bits), then SOS, EOS and PAD (the ids of ``tokens.py``).
    A sequence is ``[SOS, x y z x y z, x y z x y z, ..., EOS, PAD ...]``: three tokens a vertex, six a
    seam segment.  Batches are right-padded with PAD; PAD targets are left out of the loss.

Hourglass and exact causality
    SOS sits at position 0, so coordinate token ``j`` (1-based) is at position ``j`` and vertex ``v`` fills
    positions ``3v+1 .. 3v+3``.  A shortening by ``k`` shifts the (normalised) stream right by ``k-1``
    (zeros in front, the last ``k-1`` dropped) and maps each group of ``k`` to one vector with a linear
    layer, so shortened position ``m`` summarises positions ``mk-k+1 .. mk`` -- nothing later.  With
    ``shorten = (3, 2)`` this aligns the levels with the data: level-1 position ``m >= 1`` is vertex
    ``m-1`` and level-2 position ``m >= 1`` is segment ``m-1`` (position 0 holds SOS and zeros).
    Upsampling maps a shortened vector to ``k`` vectors (a linear layer: "repeat, with one projection
    per slot"), so full-rate position ``i`` gets group ``i // k``, which ends at ``k * (i // k) <= i``,
    plus the residual stream from before the shortening.  The decoder pads its input with PAD to a
    multiple of ``prod(shorten)``; padding at the end cannot reach earlier positions.

Positions (chosen)
    Rotary embeddings in every self-attention, at each level's own rate (group index), plus at full
    rate an embedding of the token's role: ``(i - 1) % 6`` for the six slots x/y/z of endpoints a/b,
    and a seventh role for SOS.  The paper's "10-bit quantised positional encoding" is not specified
    further; rotary positions need no table of ``max_len`` rows.

Layers
    Every decoder layer at every level: pre-norm causal self-attention, pre-norm cross-attention to the
    condition latents, pre-norm GELU MLP.  The condition: points sampled on vertices and on edges
    (:func:`sample_condition`), Fourier-embedded, read by ``enc_latents`` learned queries through one
    cross-attention, then ``enc_layers`` self-attention layers (:class:`PointEncoder`; sizes chosen,
    after Hunyuan3D's shape encoder).

Generation
    One token at a time with a key/value cache per layer at every level; a shortened level runs only
    when a group completes (position ``i % k == 0``, see :meth:`Hourglass.step`).  Legal tokens
    (:func:`legal_next_tokens`): coordinates inside a segment; coordinates or EOS at a segment
    boundary; only EOS once ``max_len`` leaves no room for another segment; PAD after EOS.  The order
    of segments (sorted by tokens.py) is learnt, not enforced.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np

from ...errors import require

torch = require("torch", "SeamGPT (seam provider seamgpt, the artuv method's seams, artuv-bench train seamgpt)")
import torch.nn as nn  # noqa: E402
import torch.nn.functional as nnf

#: tokens per seam segment (two endpoints, x y z each)
TOKENS_PER_SEGMENT = 6
#: role ids: 0..5 the slot within a segment, 6 SOS
N_ROLES = TOKENS_PER_SEGMENT + 1

# --------------------------------------------------------------------------------------------- config


@dataclass(frozen=True)
class SeamGPTConfig:
    """Sizes of a SeamGPT.  The field defaults are the paper's decoder; the encoder sizes are chosen.

    ``blocks`` is ``(pre, inner, post)`` layer counts, ``inner`` again a triple or an int (the
    innermost level); ``shorten[d]`` is the shortening factor into nesting depth ``d + 1``.
    ``blocks = n`` with ``shorten = ()`` is a plain transformer.
    """
    # vocabulary (tokens.py: N_BINS, SOS, EOS, PAD)
    n_bins: int = 1024
    sos: int = 1024
    eos: int = 1025
    pad: int = 1026
    vocab_size: int = 1027
    # decoder
    d_model: int = 1536
    n_heads: int = 16
    blocks: tuple = (2, (4, 12, 4), 2)
    shorten: tuple = (3, 2)
    mlp_ratio: float = 4.0
    max_len: int = 36_864
    rope_base: float = 10_000.0
    # condition: points per mesh and the encoder that reads them
    n_vertex_points: int = 30_720
    n_edge_points: int = 30_720
    point_dim: int = 7
    enc_dim: int = 1024
    enc_heads: int = 16
    enc_latents: int = 2048
    enc_layers: int = 8
    n_fourier: int = 8

    def __post_init__(self) -> None:
        specials = (self.sos, self.eos, self.pad)
        if len(set(specials)) != 3 or min(specials) < self.n_bins or max(specials) >= self.vocab_size:
            raise ValueError(f"sos/eos/pad {specials} must be distinct ids in [n_bins, vocab_size)")
        if self.d_model % self.n_heads or (self.d_model // self.n_heads) % 2:
            raise ValueError("d_model / n_heads must be an even integer (rotary embeddings)")
        if self.enc_dim % self.enc_heads:
            raise ValueError("enc_dim must be a multiple of enc_heads")
        if self.point_dim != 7:
            raise ValueError("points are (x, y, z, nx, ny, nz, flag): point_dim must be 7")
        _check_blocks(self.blocks, tuple(self.shorten))

    @classmethod
    def paper(cls) -> "SeamGPTConfig":
        """The decoder of ArtUV's SeamGPT: blocks (2, (4, 12, 4), 2), 1536-d, 16 heads, 36,864 tokens."""
        return cls()

    @classmethod
    def small(cls) -> "SeamGPTConfig":
        """The same code at a size that trains on a CPU (2.6M parameters)."""
        return cls(d_model=128, n_heads=4, blocks=(1, (1, 2, 1), 1), max_len=4096,
                   n_vertex_points=2048, n_edge_points=2048,
                   enc_dim=128, enc_heads=4, enc_latents=128, enc_layers=2, n_fourier=6)

    @property
    def group(self) -> int:
        """Tokens per position of the innermost level (the decoder pads inputs to a multiple of it)."""
        return math.prod(self.shorten)

    @property
    def n_layers(self) -> int:
        return _count_layers(self.blocks)

    @property
    def n_points(self) -> int:
        return self.n_vertex_points + self.n_edge_points

    def num_parameters(self) -> int:
        """Parameter count, from a model built on the meta device (nothing allocated)."""
        with torch.device("meta"):
            return SeamGPT(self).num_parameters()

    def to_dict(self) -> dict:
        return {f.name: getattr(self, f.name) for f in fields(self)}


def _check_blocks(blocks, shorten: tuple) -> None:
    if isinstance(blocks, int):
        if shorten:
            raise ValueError(f"shorten {shorten} has more factors than blocks has levels")
        return
    if not (isinstance(blocks, tuple) and len(blocks) == 3 and isinstance(blocks[0], int)
            and isinstance(blocks[2], int)):
        raise ValueError(f"blocks must be an int or (pre, inner, post), not {blocks!r}")
    if not shorten or shorten[0] < 1:
        raise ValueError("every hourglass level needs a shortening factor >= 1")
    _check_blocks(blocks[1], shorten[1:])


def _count_layers(blocks) -> int:
    return blocks if isinstance(blocks, int) else blocks[0] + _count_layers(blocks[1]) + blocks[2]


# ------------------------------------------------------------------------------------------ condition


def vertex_normals(V: np.ndarray, F: np.ndarray) -> np.ndarray:
    """``(n, 3) float64`` area-weighted unit vertex normals; zero for vertices without faces."""
    V = np.asarray(V, dtype=np.float64)
    F = np.asarray(F, dtype=np.int64).reshape(-1, 3)
    fn = np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])  # length = 2 * area
    vn = np.zeros_like(V)
    np.add.at(vn, F.ravel(), np.repeat(fn, 3, axis=0))
    norm = np.linalg.norm(vn, axis=1, keepdims=True)
    return np.divide(vn, norm, out=np.zeros_like(vn), where=norm > 0)


def sample_condition(V: np.ndarray, F: np.ndarray, n_vertex: int, n_edge: int,
                     rng: np.random.Generator) -> np.ndarray:
    """Points on the vertices and on the edges of a mesh: ``(n_vertex + n_edge, 7) float32``.

    Columns: position, unit normal, flag (0 vertex sample, 1 edge sample).  Vertex samples take every
    vertex once when ``n_vertex >= n`` (the rest drawn with replacement), else ``n_vertex`` distinct
    vertices.  Edge samples pick unique edges with probability proportional to length (uniform on the
    wireframe) and a uniform point on each; normals interpolate the endpoint normals.  Deterministic
    given ``rng``.  Pass ``V`` in the frame the tokens were quantised in.
    """
    V = np.asarray(V, dtype=np.float64).reshape(-1, 3)
    F = np.asarray(F, dtype=np.int64).reshape(-1, 3)
    if len(V) == 0 or (n_edge > 0 and len(F) == 0):
        raise ValueError("sample_condition needs a mesh with vertices and faces")
    vn = vertex_normals(V, F)
    n = len(V)
    if n_vertex <= n:
        vi = rng.choice(n, size=n_vertex, replace=False)
    else:
        vi = np.concatenate([np.arange(n), rng.choice(n, size=n_vertex - n, replace=True)])
    E = np.unique(np.sort(F[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2), axis=1), axis=0)
    length = np.linalg.norm(V[E[:, 1]] - V[E[:, 0]], axis=1)
    p = length / length.sum() if length.sum() > 0 else None
    ei = rng.choice(len(E), size=n_edge, replace=True, p=p)
    t = rng.random(n_edge)[:, None]
    a, b = E[ei, 0], E[ei, 1]
    ep = (1 - t) * V[a] + t * V[b]
    en = (1 - t) * vn[a] + t * vn[b]
    norm = np.linalg.norm(en, axis=1, keepdims=True)
    en = np.divide(en, norm, out=np.zeros_like(en), where=norm > 0)
    out = np.empty((n_vertex + n_edge, 7), dtype=np.float32)
    out[:n_vertex, :3], out[:n_vertex, 3:6], out[:n_vertex, 6] = V[vi], vn[vi], 0.0
    out[n_vertex:, :3], out[n_vertex:, 3:6], out[n_vertex:, 6] = ep, en, 1.0
    return out


# -------------------------------------------------------------------------------------------- layers


def rotary(x: torch.Tensor, pos: torch.Tensor, base: float) -> torch.Tensor:
    """Rotate ``x : (B, H, T, dh)`` by positions ``pos : (T,) int64`` (half-split rotary embedding)."""
    half = x.shape[-1] // 2
    dt = torch.promote_types(x.dtype, torch.float32)
    freq = base ** (-torch.arange(half, device=x.device, dtype=dt) / half)
    ang = pos.to(dt)[:, None] * freq[None, :]
    cos, sin = ang.cos().to(x.dtype), ang.sin().to(x.dtype)
    x1, x2 = x[..., :half], x[..., half:]
    return torch.cat([x1 * cos - x2 * sin, x1 * sin + x2 * cos], dim=-1)


class KVCache:
    """Preallocated keys and values of one self-attention: ``(B, H, capacity, dh)``."""

    def __init__(self, B: int, H: int, capacity: int, dh: int, dtype, device) -> None:
        self.k = torch.empty(B, H, capacity, dh, dtype=dtype, device=device)
        self.v = torch.empty_like(self.k)
        self.n = 0

    def append(self, k: torch.Tensor, v: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        t = k.shape[2]
        if self.n + t > self.k.shape[2]:
            raise RuntimeError(f"KV cache full ({self.k.shape[2]} positions)")
        self.k[:, :, self.n:self.n + t] = k
        self.v[:, :, self.n:self.n + t] = v
        self.n += t
        return self.k[:, :, :self.n], self.v[:, :, :self.n]


class SelfAttention(nn.Module):
    """Multi-head self-attention; rotary positions when ``rope_base`` is given."""

    def __init__(self, d: int, heads: int, rope_base: float | None = None) -> None:
        super().__init__()
        self.h, self.rope_base = heads, rope_base
        self.qkv = nn.Linear(d, 3 * d)
        self.out = nn.Linear(d, d)

    def forward(self, x: torch.Tensor, pos: torch.Tensor | None = None, causal: bool = False,
                cache: KVCache | None = None) -> torch.Tensor:
        """``x : (B, T, d)``.  With ``cache`` (``T == 1``) the new key joins the cached past."""
        B, T, d = x.shape
        q, k, v = self.qkv(x).view(B, T, 3, self.h, d // self.h).permute(2, 0, 3, 1, 4)
        if self.rope_base is not None:
            q, k = rotary(q, pos, self.rope_base), rotary(k, pos, self.rope_base)
        if cache is not None:
            if T != 1:
                raise ValueError("cached attention takes one position at a time")
            k, v = cache.append(k, v)
            causal = False  # the one query may see every cached key
        y = nnf.scaled_dot_product_attention(q, k, v, is_causal=causal)
        return self.out(y.transpose(1, 2).reshape(B, T, d))


class CrossAttention(nn.Module):
    """Queries ``(B, T, d)`` read a context ``(B, L, d_ctx)``; :meth:`context` projects it once."""

    def __init__(self, d: int, d_ctx: int, heads: int) -> None:
        super().__init__()
        self.h = heads
        self.q = nn.Linear(d, d)
        self.kv = nn.Linear(d_ctx, 2 * d)
        self.out = nn.Linear(d, d)

    def context(self, ctx: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        B, L, _ = ctx.shape
        d = self.q.out_features
        k, v = self.kv(ctx).view(B, L, 2, self.h, d // self.h).permute(2, 0, 3, 1, 4)
        return k, v

    def forward(self, x: torch.Tensor, kv: tuple[torch.Tensor, torch.Tensor]) -> torch.Tensor:
        B, T, d = x.shape
        q = self.q(x).view(B, T, self.h, d // self.h).transpose(1, 2)
        y = nnf.scaled_dot_product_attention(q, kv[0], kv[1])
        return self.out(y.transpose(1, 2).reshape(B, T, d))


def _mlp(d: int, ratio: float) -> nn.Sequential:
    hidden = int(round(d * ratio))
    return nn.Sequential(nn.Linear(d, hidden), nn.GELU(), nn.Linear(hidden, d))


class DecoderLayer(nn.Module):
    """Pre-norm causal self-attention (rotary), cross-attention to the latents, MLP."""

    def __init__(self, cfg: SeamGPTConfig) -> None:
        super().__init__()
        d = cfg.d_model
        self.norm1, self.norm2, self.norm3 = nn.LayerNorm(d), nn.LayerNorm(d), nn.LayerNorm(d)
        self.attn = SelfAttention(d, cfg.n_heads, cfg.rope_base)
        self.cross = CrossAttention(d, cfg.enc_dim, cfg.n_heads)
        self.mlp = _mlp(d, cfg.mlp_ratio)

    def forward(self, x, pos, kv, cache: KVCache | None = None) -> torch.Tensor:
        x = x + self.attn(self.norm1(x), pos, causal=True, cache=cache)
        x = x + self.cross(self.norm2(x), kv)
        return x + self.mlp(self.norm3(x))


@dataclass
class StackState:
    cross: list  # per layer: projected (k, v) of the latents
    caches: list  # per layer: KVCache


class Stack(nn.Module):
    """``n`` decoder layers at one token rate."""

    def __init__(self, cfg: SeamGPTConfig, n: int) -> None:
        super().__init__()
        self.layers = nn.ModuleList(DecoderLayer(cfg) for _ in range(n))

    def forward(self, x: torch.Tensor, latents: torch.Tensor) -> torch.Tensor:
        pos = torch.arange(x.shape[1], device=x.device)
        for layer in self.layers:
            x = layer(x, pos, layer.cross.context(latents))
        return x

    def new_state(self, latents: torch.Tensor, capacity: int) -> StackState:
        B = latents.shape[0]
        caches = []
        for layer in self.layers:
            a = layer.attn
            d = a.qkv.in_features
            caches.append(KVCache(B, a.h, capacity, d // a.h, a.qkv.weight.dtype, a.qkv.weight.device))
        return StackState([layer.cross.context(latents) for layer in self.layers], caches)

    def step(self, x: torch.Tensor, pos: int, state: StackState) -> torch.Tensor:
        """``x : (B, 1, d)`` at position ``pos`` of this rate (positions arrive in order)."""
        p = torch.tensor([pos], device=x.device)
        for layer, kv, cache in zip(self.layers, state.cross, state.caches):
            x = layer(x, p, kv, cache)
        return x


@dataclass
class HourglassState:
    pre: StackState
    inner: "StackState | HourglassState"
    post: StackState
    recent: torch.Tensor  # (B, k, d): the shortening's inputs at the last k positions (zeros before 0)
    up: torch.Tensor | None = None  # (B, k, d): the upsampled current group


class Hourglass(nn.Module):
    """``pre`` layers, shortening by ``k``, an inner level, upsampling by ``k`` (+ residual), ``post`` layers."""

    def __init__(self, cfg: SeamGPTConfig, blocks: tuple, shorten: tuple) -> None:
        super().__init__()
        d, k = cfg.d_model, shorten[0]
        pre, inner, post = blocks
        self.k = k
        self.pre = Stack(cfg, pre)
        self.down_norm = nn.LayerNorm(d)
        self.down = nn.Linear(k * d, d)
        self.inner = _level(cfg, inner, shorten[1:])
        self.up = nn.Linear(d, k * d)
        self.post = Stack(cfg, post)

    def forward(self, x: torch.Tensor, latents: torch.Tensor) -> torch.Tensor:
        """``x : (B, T, d)`` with ``T`` a multiple of the product of the shortening factors."""
        B, T, d = x.shape
        k = self.k
        h = self.pre(x, latents)
        s = nnf.pad(self.down_norm(h), (0, 0, k - 1, 0))[:, :T]  # shift right by k - 1
        s = self.inner(self.down(s.reshape(B, T // k, k * d)), latents)
        return self.post(h + self.up(s).reshape(B, T, d), latents)

    def new_state(self, latents: torch.Tensor, capacity: int) -> HourglassState:
        w = self.down.weight
        recent = torch.zeros(latents.shape[0], self.k, w.shape[0], dtype=w.dtype, device=w.device)
        return HourglassState(self.pre.new_state(latents, capacity),
                              self.inner.new_state(latents, -(-capacity // self.k)),
                              self.post.new_state(latents, capacity), recent)

    def step(self, x: torch.Tensor, pos: int, state: HourglassState) -> torch.Tensor:
        """One position of this level.  Position ``pos = m k`` completes group ``m`` (inputs ``mk-k+1 .. mk``):
        the inner level then takes its position ``m``, and positions ``mk .. mk+k-1`` read its output."""
        B, _, d = x.shape
        h = self.pre.step(x, pos, state.pre)
        state.recent = torch.cat([state.recent[:, 1:], self.down_norm(h)], dim=1)
        if pos % self.k == 0:
            s = self.down(state.recent.reshape(B, 1, self.k * d))
            state.up = self.up(self.inner.step(s, pos // self.k, state.inner)).view(B, self.k, d)
        slot = pos % self.k
        return self.post.step(h + state.up[:, slot:slot + 1], pos, state.post)


def _level(cfg: SeamGPTConfig, blocks, shorten: tuple) -> nn.Module:
    return Stack(cfg, blocks) if isinstance(blocks, int) else Hourglass(cfg, blocks, shorten)


# ------------------------------------------------------------------------------------------- encoder


class _EncoderLayer(nn.Module):
    def __init__(self, d: int, heads: int) -> None:
        super().__init__()
        self.norm1, self.norm2 = nn.LayerNorm(d), nn.LayerNorm(d)
        self.attn = SelfAttention(d, heads)
        self.mlp = _mlp(d, 4.0)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        x = x + self.attn(self.norm1(x))
        return x + self.mlp(self.norm2(x))


class PointEncoder(nn.Module):
    """Points ``(B, N, 7)`` (position, normal, vertex/edge flag) -> latents ``(B, enc_latents, enc_dim)``.

    Positions are Fourier-embedded (``n_fourier`` octaves of sin and cos, frequencies ``2^i * pi``) and
    concatenated with the raw position, the normal and the flag; a linear layer lifts them to
    ``enc_dim``; learned queries read them with one cross-attention (+ MLP); ``enc_layers`` self-attention
    layers mix the latents.  The order of the points does not matter.
    """

    def __init__(self, cfg: SeamGPTConfig) -> None:
        super().__init__()
        e = cfg.enc_dim
        self.n_fourier = cfg.n_fourier
        self.embed = nn.Linear(3 + 6 * cfg.n_fourier + 4, e)
        self.queries = nn.Parameter(torch.empty(cfg.enc_latents, e))
        self.q_norm, self.kv_norm, self.mlp_norm = nn.LayerNorm(e), nn.LayerNorm(e), nn.LayerNorm(e)
        self.cross = CrossAttention(e, e, cfg.enc_heads)
        self.mlp = _mlp(e, 4.0)
        self.layers = nn.ModuleList(_EncoderLayer(e, cfg.enc_heads) for _ in range(cfg.enc_layers))
        self.norm = nn.LayerNorm(e)

    def forward(self, points: torch.Tensor) -> torch.Tensor:
        if points.ndim != 3 or points.shape[-1] != 7:
            raise ValueError(f"points must be (B, N, 7) (position, normal, flag), not {tuple(points.shape)}")
        xyz = points[..., :3]
        freq = (2.0 ** torch.arange(self.n_fourier, device=points.device, dtype=points.dtype)) * math.pi
        ang = (xyz[..., :, None] * freq).flatten(-2)  # (B, N, 3 n_fourier)
        x = self.embed(torch.cat([xyz, ang.sin(), ang.cos(), points[..., 3:]], dim=-1))
        q = self.queries.expand(points.shape[0], -1, -1)
        z = q + self.cross(self.q_norm(q), self.cross.context(self.kv_norm(x)))
        z = z + self.mlp(self.mlp_norm(z))
        for layer in self.layers:
            z = layer(z)
        return self.norm(z)


# --------------------------------------------------------------------------------------------- model


def legal_next_tokens(n_coords: int, capacity: int, cfg: SeamGPTConfig,
                      device: torch.device | str | None = None) -> torch.Tensor:
    """``(vocab_size,) bool``: tokens allowed after ``SOS`` and ``n_coords`` coordinate tokens.

    Coordinates inside a segment; coordinates or EOS at a segment boundary; only EOS when
    ``n_coords == capacity`` (the most coordinate tokens ``max_len`` leaves room for).
    """
    allowed = torch.zeros(cfg.vocab_size, dtype=torch.bool, device=device)
    if n_coords < capacity:
        allowed[:cfg.n_bins] = True
    if n_coords % TOKENS_PER_SEGMENT == 0:
        allowed[cfg.eos] = True
    return allowed


def coordinate_capacity(max_len: int) -> int:
    """Coordinate tokens that fit in ``max_len`` tokens with SOS and EOS, in whole segments."""
    return TOKENS_PER_SEGMENT * max(0, (max_len - 2) // TOKENS_PER_SEGMENT)


class SeamGPT(nn.Module):
    """Condition points -> latents (:class:`PointEncoder`); tokens -> next-token logits (hourglass decoder)."""

    def __init__(self, cfg: SeamGPTConfig) -> None:
        super().__init__()
        self.cfg = cfg
        d = cfg.d_model
        self.encoder = PointEncoder(cfg)
        self.tok = nn.Embedding(cfg.vocab_size, d)
        self.role = nn.Embedding(N_ROLES, d)
        self.decoder = _level(cfg, cfg.blocks, tuple(cfg.shorten))
        self.norm = nn.LayerNorm(d)
        self.head = nn.Linear(d, cfg.vocab_size)
        self.apply(_init_weights)
        nn.init.normal_(self.encoder.queries, std=0.02)

    def num_parameters(self) -> int:
        return sum(p.numel() for p in self.parameters())

    # -- training

    def encode(self, cond: torch.Tensor) -> torch.Tensor:
        """``cond : (B, N, 7)`` -> latents ``(B, enc_latents, enc_dim)``."""
        return self.encoder(cond.to(self.tok.weight.dtype))

    def _embed(self, tokens: torch.Tensor, pos: torch.Tensor) -> torch.Tensor:
        role = torch.where(pos == 0, TOKENS_PER_SEGMENT, (pos - 1) % TOKENS_PER_SEGMENT)
        return self.tok(tokens) + self.role(role)

    def decode(self, tokens: torch.Tensor, latents: torch.Tensor,
               pad_mask: torch.Tensor | None = None) -> torch.Tensor:
        """``tokens : (B, T) int64`` (``tokens[:, 0]`` is SOS) -> logits ``(B, T, vocab_size)``.

        ``logits[:, i]`` predicts token ``i + 1`` from tokens ``0 .. i`` only.  ``pad_mask : (B, T) bool``
        (True for real tokens, default ``tokens != pad``) must describe right padding; positions it
        marks False are read as PAD.
        """
        cfg = self.cfg
        B, T = tokens.shape
        if T > cfg.max_len:
            raise ValueError(f"{T} tokens exceed max_len {cfg.max_len}")
        if pad_mask is not None:
            if (pad_mask[:, 1:] & ~pad_mask[:, :-1]).any():
                raise ValueError("pad_mask must describe right padding (real tokens first)")
            tokens = tokens.masked_fill(~pad_mask, cfg.pad)
        Tp = -(-T // cfg.group) * cfg.group
        tokens = nnf.pad(tokens, (0, Tp - T), value=cfg.pad)
        x = self._embed(tokens, torch.arange(Tp, device=tokens.device))
        h = self.decoder(x, latents)
        return self.head(self.norm(h[:, :T]))

    def forward(self, tokens: torch.Tensor, cond: torch.Tensor,
                pad_mask: torch.Tensor | None = None) -> torch.Tensor:
        """``tokens : (B, T) int64``, ``cond : (B, N, 7)`` -> logits ``(B, T, vocab_size)``."""
        return self.decode(tokens, self.encode(cond), pad_mask)

    def loss(self, tokens: torch.Tensor, cond: torch.Tensor,
             pad_mask: torch.Tensor | None = None) -> torch.Tensor:
        """Mean next-token cross-entropy over the targets ``tokens[:, 1:]`` that are not PAD."""
        logits = self(tokens, cond, pad_mask)
        target = tokens if pad_mask is None else tokens.masked_fill(~pad_mask, self.cfg.pad)
        return nnf.cross_entropy(logits[:, :-1].reshape(-1, logits.shape[-1]), target[:, 1:].reshape(-1),
                                 ignore_index=self.cfg.pad)

    # -- generation

    @torch.no_grad()
    def generate(self, cond: torch.Tensor, max_len: int | None = None, temperature: float = 1.0,
                 top_k: int | None = None, seed: int | None = None,
                 generator: torch.Generator | None = None, return_logits: bool = False):
        """Sample seams for ``cond : (B, N, 7)``: tokens ``(B, T) int64``, ``[SOS, ..., EOS, PAD ...]``.

        At most ``max_len`` tokens (default ``cfg.max_len``), always ending in EOS; only legal tokens
        (:func:`legal_next_tokens`).  ``temperature <= 0`` is greedy (argmax); ``top_k`` keeps the
        ``k`` likeliest legal tokens; ``seed`` or ``generator`` makes sampling reproducible.  With
        ``return_logits`` also the raw logits ``(B, T - 1, vocab_size)`` of every step
        (``logits[:, i]`` predicted token ``i + 1``), equal to :meth:`decode` of the result.
        """
        cfg = self.cfg
        max_len = cfg.max_len if max_len is None else max_len
        if not 2 <= max_len <= cfg.max_len:
            raise ValueError(f"max_len must be in [2, {cfg.max_len}] (room for SOS and EOS)")
        capacity = coordinate_capacity(max_len)
        device = self.tok.weight.device
        if generator is None and seed is not None:
            generator = torch.Generator(device=device).manual_seed(seed)
        latents = self.encode(cond.to(device))
        B = latents.shape[0]
        state = self.decoder.new_state(latents, capacity + 1)  # inputs: SOS and the coordinates
        tok = torch.full((B,), cfg.sos, dtype=torch.long, device=device)
        done = torch.zeros(B, dtype=torch.bool, device=device)
        out, steps = [tok], []
        for pos in range(capacity + 1):
            x = self._embed(tok[:, None], torch.tensor([pos], device=device))
            logits = self.head(self.norm(self.decoder.step(x, pos, state)))[:, 0]
            if return_logits:
                steps.append(logits)
            allowed = legal_next_tokens(pos, capacity, cfg, device)
            tok = _pick(logits.masked_fill(~allowed, float("-inf")), temperature, top_k, generator)
            tok = torch.where(done, cfg.pad, tok)
            done = done | (tok == cfg.eos)
            out.append(tok)
            if done.all():
                break
        tokens = torch.stack(out, dim=1)
        return (tokens, torch.stack(steps, dim=1)) if return_logits else tokens


def _pick(logits: torch.Tensor, temperature: float, top_k: int | None,
          generator: torch.Generator | None) -> torch.Tensor:
    """``(B, V)`` masked logits -> ``(B,)`` tokens: argmax when ``temperature <= 0``, else sampled."""
    if temperature <= 0:
        return logits.argmax(dim=-1)
    logits = logits.float() / temperature
    if top_k is not None and top_k < logits.shape[-1]:
        kth = logits.topk(top_k, dim=-1).values[:, -1:]
        logits = logits.masked_fill(logits < kth, float("-inf"))
    probs = torch.softmax(logits, dim=-1)
    return torch.multinomial(probs, 1, generator=generator)[:, 0]


def _init_weights(m: nn.Module) -> None:
    if isinstance(m, (nn.Linear, nn.Embedding)):
        nn.init.normal_(m.weight, std=0.02)
        if getattr(m, "bias", None) is not None:
            nn.init.zeros_(m.bias)
