"""ArtUV's training losses (Sec. 4.3), in torch, per island then averaged over the batch.

``L = w_r L_recon + w_s L_silhouette + w_d L_distortion + w_o L_overlap`` with the
paper's weights (1, 1, 1e-4, 0.01).

* ``recon``: mean absolute difference between ``Q_pred`` and the artist UV, the
  artist UV already Horn-aligned into ``Q_i``'s frame (:func:`features.aligned_target`).
* ``silhouette``: mean squared difference between soft renders of the predicted and
  artist islands (:func:`soft_silhouette`, a SoftRas-style rasteriser in plain torch).
* ``distortion``: area-weighted mean of ``|s1 - s2|`` of each face's 3D->UV Jacobian,
  with ``|s1 - s2| = sqrt(|J|_F^2 - 2 |det J|)`` (closed form for 2x2).
* ``overlap``: the paper counts faces whose UV normal flips; the count has no
  gradient, so training uses the hinge ``sum_f relu(-a_f) / mean_f |a_f|`` (a face
  flipped by its own size costs 1, like one counted face) and reports the count.
"""
from __future__ import annotations

from ...errors import require

torch = require("torch", "the ArtUV losses (artuv-bench train artuv)")


def signed_areas(uv: torch.Tensor, faces: torch.Tensor) -> torch.Tensor:
    """``uv (n, 2)``, ``faces (m, 3)`` -> ``(m,)`` signed areas (counter-clockwise positive)."""
    a, b, c = uv[faces[:, 0]], uv[faces[:, 1]], uv[faces[:, 2]]
    ab, ac = b - a, c - a
    return 0.5 * (ab[:, 0] * ac[:, 1] - ab[:, 1] * ac[:, 0])


def recon_l1(pred: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    return (pred - target).abs().mean()


def distortion(uv: torch.Tensor, faces: torch.Tensor, minv: torch.Tensor, area: torch.Tensor,
               eps: float = 1e-12) -> torch.Tensor:
    """Area-weighted mean ``|s1 - s2|``; ``minv (m, 4)`` from :func:`features.face_frames`."""
    a, b, c = uv[faces[:, 0]], uv[faces[:, 1]], uv[faces[:, 2]]
    D = torch.stack([b - a, c - a], dim=-1)               # (m, 2, 2): columns u1-u0, u2-u0
    J = D @ minv.view(-1, 2, 2)
    fro2 = (J ** 2).sum(dim=(1, 2))
    det = J[:, 0, 0] * J[:, 1, 1] - J[:, 0, 1] * J[:, 1, 0]
    gap = torch.sqrt((fro2 - 2 * det.abs()).clamp(min=0) + eps) - eps ** 0.5
    w = area.sum()
    return (gap * area).sum() / w if w > 0 else gap.sum() * 0


def flip_count(uv: torch.Tensor, faces: torch.Tensor) -> torch.Tensor:
    return (signed_areas(uv, faces) < 0).sum()


def overlap_surrogate(uv: torch.Tensor, faces: torch.Tensor) -> torch.Tensor:
    a = signed_areas(uv, faces)
    scale = a.detach().abs().mean().clamp(min=1e-12)
    return torch.relu(-a).sum() / scale


def soft_silhouette(uv: torch.Tensor, faces: torch.Tensor, lo: torch.Tensor, size: torch.Tensor,
                    resolution: int, sigma_px: float = 0.5) -> torch.Tensor:
    """Soft coverage image ``(R, R)`` of a UV island in the square ``[lo, lo + size]``.

    Per pixel centre ``p`` and face ``f``: ``d_f(p)`` = the smallest signed distance from
    ``p`` to the face's three edge lines, in pixels, positive inside (faces of either
    winding render).  Coverage ``= 1 - prod_f (1 - sigmoid(d_f / sigma))`` (SoftRas's
    aggregation), computed in log space.
    """
    R = resolution
    px = (uv - lo) / size * R                               # pixel units
    t = (torch.arange(R, dtype=uv.dtype, device=uv.device) + 0.5)
    gy, gx = torch.meshgrid(t, t, indexing="ij")
    P = torch.stack([gx.reshape(-1), gy.reshape(-1)], dim=-1)  # (R*R, 2)
    tri = px[faces]                                          # (m, 3, 2)
    sign = torch.sign(signed_areas(px, faces).detach())
    sign = torch.where(sign == 0, torch.ones_like(sign), sign)
    dist = []
    for i in range(3):
        a, b = tri[:, i], tri[:, (i + 1) % 3]
        e = b - a
        ln = e.norm(dim=-1).clamp(min=1e-9)
        rel = P[:, None, :] - a[None]                        # (R*R, m, 2)
        cross = e[None, :, 0] * rel[..., 1] - e[None, :, 1] * rel[..., 0]
        dist.append(cross / ln * sign)
    d = torch.minimum(torch.minimum(dist[0], dist[1]), dist[2])
    log_out = torch.nn.functional.logsigmoid(-d / sigma_px).sum(dim=1)   # log prod (1 - sigmoid)
    return (1 - torch.exp(log_out)).view(R, R)


def silhouette(pred: torch.Tensor, target: torch.Tensor, faces: torch.Tensor, resolution: int,
               sigma_px: float = 0.5, margin: float = 0.05) -> torch.Tensor:
    """Mean squared difference of the two soft renders in a common square frame."""
    both = torch.cat([pred.detach(), target], dim=0)
    lo_, hi_ = both.min(dim=0).values, both.max(dim=0).values
    size = (hi_ - lo_).max().clamp(min=1e-9) * (1 + 2 * margin)
    lo = (lo_ + hi_) / 2 - size / 2
    a = soft_silhouette(pred, faces, lo, size, resolution, sigma_px)
    b = soft_silhouette(target, faces, lo, size, resolution, sigma_px)
    return ((a - b) ** 2).mean()


TERMS = ("recon", "silhouette", "distortion", "overlap")


def _segment_mean(values: torch.Tensor, seg: torch.Tensor, n: int, weight: torch.Tensor | None = None):
    w = torch.ones_like(values) if weight is None else weight
    num = torch.zeros(n, dtype=values.dtype, device=values.device).index_add_(0, seg, values * w)
    den = torch.zeros(n, dtype=values.dtype, device=values.device).index_add_(0, seg, w)
    return num / den.clamp(min=1e-30)


def batch_silhouette(pred, target, faces, vbatch, fbatch, n, resolution, sigma_px=0.5, margin=0.05):
    """Per-island silhouette loss ``(n,)`` for a whole batch at once (each island in its own frame)."""
    R = resolution
    both = torch.cat([pred.detach(), target])
    bb = torch.cat([vbatch, vbatch])
    big = torch.finfo(pred.dtype).max
    lo_ = torch.full((n, 2), big, dtype=pred.dtype, device=pred.device).index_reduce_(0, bb, both, "amin")
    hi_ = torch.full((n, 2), -big, dtype=pred.dtype, device=pred.device).index_reduce_(0, bb, both, "amax")
    size = (hi_ - lo_).max(dim=1).values.clamp(min=1e-9) * (1 + 2 * margin)
    lo = (lo_ + hi_) / 2 - size[:, None] / 2
    t = torch.arange(R, dtype=pred.dtype, device=pred.device) + 0.5
    gy, gx = torch.meshgrid(t, t, indexing="ij")
    P = torch.stack([gx.reshape(-1), gy.reshape(-1)], dim=-1)
    out = []
    for uv in (pred, target):
        px = (uv - lo[vbatch]) / size[vbatch, None] * R
        tri = px[faces]
        sign = torch.sign(signed_areas(px, faces).detach())
        sign = torch.where(sign == 0, torch.ones_like(sign), sign)
        d = None
        for i in range(3):
            a, b = tri[:, i], tri[:, (i + 1) % 3]
            e = b - a
            inv = sign / e.norm(dim=-1).clamp(min=1e-9)
            cross = (e[:, 0] * (P[:, 1:2] - a[:, 1]) - e[:, 1] * (P[:, 0:1] - a[:, 0])) * inv
            d = cross if d is None else torch.minimum(d, cross)
        logs = torch.nn.functional.logsigmoid(-d / sigma_px)                    # (R*R, m)
        acc = torch.zeros(R * R, n, dtype=pred.dtype, device=pred.device).index_add_(1, fbatch, logs)
        out.append(1 - torch.exp(acc))                                         # (R*R, n)
    return ((out[0] - out[1]) ** 2).mean(dim=0)


def batch_losses(pred: torch.Tensor, data, cfg) -> dict[str, torch.Tensor]:
    """Per-island losses averaged over the islands of a torch-geometric batch, plus ``total``.

    ``flips`` is the number of flipped faces in the batch (the paper's count).
    """
    n = int(data.num_graphs) if getattr(data, "batch", None) is not None else 1
    vbatch = data.batch if getattr(data, "batch", None) is not None else \
        torch.zeros(len(pred), dtype=torch.long, device=pred.device)
    faces = data.face.t()
    fbatch = vbatch[faces[:, 0]]
    # distortion, per face
    a, b, c = pred[faces[:, 0]], pred[faces[:, 1]], pred[faces[:, 2]]
    J = torch.stack([b - a, c - a], dim=-1) @ data.face_minv.view(-1, 2, 2)
    fro2 = (J ** 2).sum(dim=(1, 2))
    det = J[:, 0, 0] * J[:, 1, 1] - J[:, 0, 1] * J[:, 1, 0]
    gap = torch.sqrt((fro2 - 2 * det.abs()).clamp(min=0) + 1e-12) - 1e-6
    area = signed_areas(pred, faces)
    scale = _segment_mean(area.detach().abs(), fbatch, n).clamp(min=1e-12)
    per = {
        "recon": _segment_mean((pred - data.y).abs().mean(dim=1), vbatch, n),
        "silhouette": batch_silhouette(pred, data.y, faces, vbatch, fbatch, n, cfg.raster_resolution,
                                       cfg.raster_sigma_px),
        "distortion": _segment_mean(gap, fbatch, n, data.face_area),
        "overlap": torch.zeros(n, dtype=pred.dtype, device=pred.device).index_add_(
            0, fbatch, torch.relu(-area)) / scale,
    }
    out = {k: v.mean() for k, v in per.items()}
    out["flips"] = (area < 0).sum().to(pred.dtype)
    out["total"] = (cfg.w_recon * out["recon"] + cfg.w_silhouette * out["silhouette"]
                    + cfg.w_distortion * out["distortion"] + cfg.w_overlap * out["overlap"])
    return out
