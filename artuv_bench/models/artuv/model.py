"""The ArtUV parameterization network (ArtUV, Sec. 4.2): Res-M MLP, SAGEConv, Pyramid ED.

Shapes: a torch-geometric batch of ``n`` vertices in ``B`` islands; ``uv0 (n, 2)``,
``pos (n, 3)``, ``normal (n, 3)``, ``curv (n, 2)``, ``deg (n, 1)``, ``edge_index (2, e)``,
``batch (n,)``.  Output ``Q_pred = uv0 + Q_o`` with ``Q_o = scale * tanh(.)  (n, 2)``.

Choices where the paper is silent (documented in the model card):

* Res-M MLP: per input a linear map to its width (uv 128, pos 62, normal/curv/degree
  32 each) followed by ``res_blocks`` residual blocks ``x + W2 gelu(W1 LN(x))``.
* SAGEConv: ``sage_layers`` mean-aggregation layers widening linearly to ``width``,
  GELU and a residual where widths match.
* Pyramid ED: an attention encoder (``enc_layers`` pre-norm transformer layers over the
  vertices of each island, padding masked).  The coarse-to-fine decoder orders each
  island's vertices along the principal axis of ``Q_i`` (so sequence neighbours are
  UV neighbours, and the order does not depend on the island's rotation up to sign),
  average-pools the sequence to 1/2 and 1/4, runs ``dec_layers`` attention layers at
  1/4, upsamples to 1/2 (repeat + skip), attention, upsamples to full length (repeat
  + skip), attention, and restores the vertex order.
* Output: ``MLP -> tanh`` times ``offset_scale`` (1: the paper's [-1, 1]; inputs are
  normalised to UV area 1, so offsets of up to one island size are reachable).
"""
from __future__ import annotations

from dataclasses import asdict, dataclass, field

from ...errors import require

torch = require("torch", "the ArtUV network (method artuv, artuv-bench train artuv)")
import torch.nn as nn  # noqa: E402
import torch.nn.functional as F

INPUTS = ("uv0", "pos", "normal", "curv", "deg")
IN_DIMS = {"uv0": 2, "pos": 3, "normal": 3, "curv": 2, "deg": 1}


@dataclass
class ArtUVConfig:
    name: str = "small"
    branch_dims: dict = field(default_factory=lambda: {"uv0": 32, "pos": 16, "normal": 8, "curv": 8, "deg": 8})
    res_blocks: int = 1
    sage_layers: int = 3
    width: int = 128
    enc_layers: int = 2
    heads: int = 4
    dec_layers: int = 1
    ff_mult: int = 2
    offset_scale: float = 1.0
    # losses (the paper's weights) and the soft silhouette
    w_recon: float = 1.0
    w_silhouette: float = 1.0
    w_distortion: float = 1e-4
    w_overlap: float = 0.01
    raster_resolution: int = 32
    raster_sigma_px: float = 0.5
    #: the input's frame (``features.FRAMES``): "canonical" for the named configs since small-5;
    #: the default "input" is what a checkpoint without the field was trained with
    frame: str = "input"

    @classmethod
    def paper(cls) -> "ArtUVConfig":
        return cls(name="paper", branch_dims={"uv0": 128, "pos": 62, "normal": 32, "curv": 32, "deg": 32},
                   res_blocks=2, sage_layers=5, width=512, enc_layers=8, heads=8, dec_layers=2, ff_mult=4,
                   raster_resolution=64, frame="canonical")

    @classmethod
    def small(cls) -> "ArtUVConfig":
        return cls(frame="canonical")

    @classmethod
    def named(cls, name: str) -> "ArtUVConfig":
        if name not in ("paper", "small"):
            raise ValueError(f"unknown ArtUV config {name!r}; choose 'paper' or 'small'")
        return getattr(cls, name)()

    def as_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> "ArtUVConfig":
        known = set(cls.__dataclass_fields__)
        return cls(**{k: v for k, v in d.items() if k in known})


class ResBranch(nn.Module):
    """Linear map of one input to its width, then residual MLP blocks."""

    def __init__(self, d_in: int, d: int, blocks: int):
        super().__init__()
        self.proj = nn.Linear(d_in, d)
        self.blocks = nn.ModuleList(nn.Sequential(nn.LayerNorm(d), nn.Linear(d, 2 * d), nn.GELU(), nn.Linear(2 * d, d))
                                    for _ in range(blocks))

    def forward(self, x):
        x = self.proj(x)
        for b in self.blocks:
            x = x + b(x)
        return x


class ResMMLP(nn.Module):
    def __init__(self, cfg: ArtUVConfig):
        super().__init__()
        self.branches = nn.ModuleDict({k: ResBranch(IN_DIMS[k], cfg.branch_dims[k], cfg.res_blocks) for k in INPUTS})
        self.out_dim = sum(cfg.branch_dims[k] for k in INPUTS)

    def forward(self, data):
        return torch.cat([self.branches[k](getattr(data, k)) for k in INPUTS], dim=-1)


class GraphStack(nn.Module):
    """``sage_layers`` SAGEConv layers from the Res-M MLP width to ``width``."""

    def __init__(self, d_in: int, width: int, layers: int):
        super().__init__()
        from torch_geometric.nn import SAGEConv

        dims = [round(d_in + (width - d_in) * (i + 1) / layers) for i in range(layers)]
        dims[-1] = width
        self.convs = nn.ModuleList(SAGEConv(a, b) for a, b in zip([d_in] + dims[:-1], dims))
        self.norms = nn.ModuleList(nn.LayerNorm(b) for b in dims)

    def forward(self, x, edge_index):
        for conv, norm in zip(self.convs, self.norms):
            y = F.gelu(norm(conv(x, edge_index)))
            x = x + y if y.shape == x.shape else y
        return x


def _attn_layer(d: int, heads: int, ff_mult: int) -> nn.TransformerEncoderLayer:
    return nn.TransformerEncoderLayer(d, heads, dim_feedforward=ff_mult * d, dropout=0.0, activation="gelu",
                                      batch_first=True, norm_first=True)


class AttentionStack(nn.Module):
    def __init__(self, d: int, heads: int, layers: int, ff_mult: int):
        super().__init__()
        self.layers = nn.ModuleList(_attn_layer(d, heads, ff_mult) for _ in range(layers))
        self.norm = nn.LayerNorm(d)

    def forward(self, x, pad):  # pad: (B, L) True where padding
        for layer in self.layers:
            x = layer(x, src_key_padding_mask=pad)
        return self.norm(x)


def principal_order(uv: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """Per island, the vertex order along the principal axis of ``uv (B, L, 2)``; padding last."""
    m = mask.unsqueeze(-1).to(uv.dtype)
    cnt = m.sum(1).clamp(min=1)
    c = (uv * m).sum(1, keepdim=True) / cnt.unsqueeze(1)
    d = (uv - c) * m
    cov = d.transpose(1, 2) @ d                       # (B, 2, 2)
    cov = cov + 1e-9 * torch.eye(2, dtype=uv.dtype, device=uv.device)
    _, vec = torch.linalg.eigh(cov.detach())
    axis = vec[..., -1]                                # principal axis (B, 2)
    axis = axis * torch.where(axis[:, :1] < 0, -1.0, 1.0).to(axis.dtype)  # fixed sign
    key = (d.detach() * axis.unsqueeze(1)).sum(-1)
    key = key.masked_fill(~mask, float("inf"))
    return torch.argsort(key, dim=1, stable=True)


def _pool(x, mask, k):
    """Masked average pooling by ``k`` along the sequence: ``(B, L, d) -> (B, ceil(L/k), d)``."""
    B, L, d = x.shape
    pad = (-L) % k
    x = F.pad(x * mask.unsqueeze(-1), (0, 0, 0, pad))
    m = F.pad(mask.to(x.dtype), (0, pad))
    xs = x.view(B, -1, k, d).sum(2)
    ms = m.view(B, -1, k).sum(2)
    return xs / ms.clamp(min=1).unsqueeze(-1), ms > 0


def _up(x, k, L):
    return x.repeat_interleave(k, dim=1)[:, :L]


class PyramidED(nn.Module):
    def __init__(self, cfg: ArtUVConfig):
        super().__init__()
        d = cfg.width
        self.encoder = AttentionStack(d, cfg.heads, cfg.enc_layers, cfg.ff_mult)
        self.dec = nn.ModuleList(AttentionStack(d, cfg.heads, cfg.dec_layers, cfg.ff_mult) for _ in range(3))
        self.skip = nn.ModuleList(nn.Linear(2 * d, d) for _ in range(2))

    def forward(self, x, mask, uv):
        x = self.encoder(x, ~mask)
        order = principal_order(uv, mask)
        idx = order.unsqueeze(-1).expand_as(x)
        xs = torch.gather(x, 1, idx)
        ms = torch.gather(mask, 1, order)
        x2, m2 = _pool(xs, ms, 2)
        x4, m4 = _pool(xs, ms, 4)
        y4 = self.dec[0](x4, ~m4)
        y2 = self.dec[1](self.skip[0](torch.cat([x2, _up(y4, 2, x2.shape[1])], -1)), ~m2)
        y1 = self.dec[2](self.skip[1](torch.cat([xs, _up(y2, 2, xs.shape[1])], -1)), ~ms)
        out = torch.empty_like(y1)
        out.scatter_(1, idx, y1)
        return out


class ArtUVNet(nn.Module):
    def __init__(self, cfg: ArtUVConfig):
        super().__init__()
        self.cfg = cfg
        self.resm = ResMMLP(cfg)
        self.graph = GraphStack(self.resm.out_dim, cfg.width, cfg.sage_layers)
        self.pyramid = PyramidED(cfg)
        self.head = nn.Sequential(nn.Linear(cfg.width, cfg.width // 2), nn.GELU(), nn.Linear(cfg.width // 2, 2))
        nn.init.normal_(self.head[-1].weight, std=1e-3)   # start near the initialisation (Q_o ~ 0)
        nn.init.zeros_(self.head[-1].bias)

    def forward(self, data) -> torch.Tensor:
        from torch_geometric.utils import to_dense_batch

        h = self.graph(self.resm(data), data.edge_index)
        batch = data.batch if getattr(data, "batch", None) is not None else \
            torch.zeros(len(h), dtype=torch.long, device=h.device)
        hd, mask = to_dense_batch(h, batch)
        uvd, _ = to_dense_batch(data.uv0, batch)
        yd = self.pyramid(hd, mask, uvd)
        offset = self.cfg.offset_scale * torch.tanh(self.head(yd))[mask]
        return data.uv0 + offset

    def n_parameters(self) -> int:
        return sum(p.numel() for p in self.parameters())
