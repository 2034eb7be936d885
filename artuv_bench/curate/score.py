"""Stage 5: SSIM between renders of the artist UV and the aligned Minimum Stretch UV.

Both layouts are centred, scaled to RMS radius 1, the unwrap is mirrored if the
artist island is mirrored and rotated onto the artist UV (Horn), then both are
drawn in one shared square frame and compared with scikit-image's SSIM.
"""
from __future__ import annotations

import numpy as np
import pyarrow as pa

from ..align import align
from ..render import frame, render_uv
from .base import STATUS_FIELDS, Stage, StageResult, ok_rows, status
from .split import island_arrays


def ssim_score(V: np.ndarray, F: np.ndarray, uv_artist: np.ndarray, uv_unwrap: np.ndarray, *,
               resolution: int = 256, style: str = "silhouette", allow_reflection: bool = True,
               margin_px: int = 4) -> dict:
    """Align, render both, SSIM.  Returns ``ssim``, ``l1_aligned``, ``rotation_deg``, ``reflected``."""
    from skimage.metrics import structural_similarity

    al = align(uv_unwrap, uv_artist, F, allow_reflection=allow_reflection)
    origin, scale = frame(al.source, al.target, resolution=resolution, margin_px=margin_px)
    kw = dict(style=style, V=V, origin=origin, scale=scale)
    a = render_uv(al.target, F, resolution, **kw)
    b = render_uv(al.source, F, resolution, **kw)
    ssim = structural_similarity(a, b, data_range=1.0, channel_axis=-1 if a.ndim == 3 else None)
    return {"ssim": float(ssim), "l1_aligned": al.l1, "rotation_deg": al.angle_deg, "reflected": al.reflected}


class Score(Stage):
    name = "score"
    version = "1"
    inputs = ("split", "unwrap")
    schema = pa.schema([
        ("island_id", pa.string()), ("object_id", pa.string()), ("ssim", pa.float64()),
        ("l1_aligned", pa.float64()), ("rotation_deg", pa.float64()), ("reflected", pa.bool_()),
        *STATUS_FIELDS,
    ])

    def process(self, inputs, cfg):
        c = cfg["score"]
        unwrapped = ok_rows(inputs["unwrap"])
        if not len(unwrapped):
            return StageResult([])
        geo = inputs["split"].set_index("island_id")
        rows = []
        for u in unwrapped.to_dict("records"):
            V, F, uv = island_arrays(geo.loc[u["island_id"]])
            uvm = np.asarray(u["uv_unwrap"], dtype=np.float64).reshape(-1, 2)
            row = {"island_id": u["island_id"], "object_id": u["object_id"]}
            try:
                row.update(ssim_score(V, F, uv, uvm, resolution=c["resolution"], style=c["style"],
                                      allow_reflection=c["allow_reflection"], margin_px=c["margin_px"]))
                row.update(status())
            except Exception as exc:
                row.update(ssim=float("nan"), l1_aligned=float("nan"), rotation_deg=float("nan"), reflected=False)
                row.update(status("score_exception", f"{type(exc).__name__}: {exc}"[:400], dropped=False))
            rows.append(row)
        return StageResult(rows)
