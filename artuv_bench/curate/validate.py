"""Stage 7: what each kept island's artist edit is, and whether an automatic layout already makes it.

For every island the select stage kept, with the run's own ``[score]`` procedure:

- ``ssim_lscm``: libigl's LSCM (two boundary pins, :mod:`artuv_bench.solvers.lscm`) against the
  artist UV.  Above the band's upper bound, the island is *reproduced*: an automatic unwrap
  already looks like the artist's, so the band did not catch an edit there.  (Minimum Stretch
  itself is below the bound on every kept island, by selection.)
- the kind of difference between Minimum Stretch and the artist UV: ``orientation`` when the
  unwrap matches once freely rotated (``rotate`` alignment above the bound), else ``scale``
  when it matches after a least-squares affine map (non-uniform scale or shear: ``affine``),
  else ``shape``.

The dataset card reports the shares (docs/curation.md, "What the band holds").
"""
from __future__ import annotations

import numpy as np
import pyarrow as pa

from ..geometry import face_normals
from ..geometry.align import align
from ..solvers import UnwrapError
from ..solvers.lscm import lscm
from .base import STATUS_FIELDS, Stage, StageResult, ok_rows, status
from .score import ssim_score
from .split import island_arrays

KINDS = ("orientation", "scale", "shape")


def difference_kind(ssim_rotate: float, ssim_affine: float, upper: float) -> str:
    if ssim_rotate > upper:
        return "orientation"
    return "scale" if ssim_affine > upper else "shape"


class Validate(Stage):
    name = "validate"
    version = "1"
    inputs = ("split", "unwrap", "select")
    schema = pa.schema([
        ("island_id", pa.string()), ("object_id", pa.string()), ("ssim", pa.float64()),
        ("ssim_lscm", pa.float64()), ("reproduced_by_lscm", pa.bool_()),
        ("ssim_rotate", pa.float64()), ("ssim_affine", pa.float64()), ("difference", pa.string()),
        ("rotation_deg", pa.float64()),
        *STATUS_FIELDS,
    ])

    def process(self, inputs, cfg):
        c, upper = cfg["score"], cfg["select"]["ssim_max"]
        kept = ok_rows(inputs["select"])
        if not len(kept):
            return StageResult([])
        split = inputs["split"].set_index("island_id")
        unw = inputs["unwrap"].set_index("island_id")
        kw = dict(resolution=c["resolution"], style=c["style"], allow_reflection=c["allow_reflection"],
                  margin_px=c["margin_px"])
        rows = []
        for iid, oid, x in zip(kept["island_id"], kept["object_id"], kept["ssim"]):
            V, F, uv = island_arrays(split.loc[iid])
            ms = np.asarray(unw.loc[iid, "uv_unwrap"], dtype=np.float64).reshape(-1, 2)
            row = {"island_id": iid, "object_id": oid, "ssim": float(x), "ssim_lscm": float("nan"),
                   "reproduced_by_lscm": False}
            # what the three scores share: the normals' colours, and the Horn alignment of the same two layouts
            colours = face_normals(V, F) * 0.5 + 0.5 if c["style"] != "silhouette" else None
            horn = align(ms, uv, F, allow_reflection=c["allow_reflection"])
            rot = ssim_score(V, F, uv, ms, alignment="rotate", horn=horn, colours=colours, **kw)
            aff = ssim_score(V, F, uv, ms, alignment="affine", horn=horn, colours=colours, **kw)["ssim"]
            row.update(ssim_rotate=rot["ssim"], ssim_affine=aff, rotation_deg=rot["rotation_deg"],
                       difference=difference_kind(rot["ssim"], aff, upper))
            try:
                ref, _ = lscm(V, F)
                s = ssim_score(V, F, uv, ref, alignment=c["alignment"], colours=colours, **kw)["ssim"]
                row.update(ssim_lscm=s, reproduced_by_lscm=bool(s > upper), **status())
            except UnwrapError as exc:
                row.update(status(exc.reason, exc.detail, dropped=False))
            rows.append(row)
        return StageResult(rows)
