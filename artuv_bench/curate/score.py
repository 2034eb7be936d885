"""Stage 5: SSIM between renders of the artist UV and the Minimum Stretch UV.

The paper (Sec. 3) says only that SSIM compares the Minimum Stretch result with the
original UV.  How the two are placed before rendering is ours, and explicit config:
``[score] alignment`` (``none``, ``box``, ``translate_scale``, ``quarter``, ``axis``, ``rotate``
= Horn, ``affine``), ``allow_reflection``, ``style`` (``silhouette``, ``normals``, ``both``) and
``resolution``; both are drawn in one frame and compared with scikit-image's SSIM.  The placement
and the score are :mod:`artuv_bench.metrics.similarity` (shared with the evaluation's artist
proxies; re-exported here).
"""
from __future__ import annotations

import numpy as np
import pandas as pd
import pyarrow as pa

from ..geometry.align import box_angle  # noqa: F401  (also imported from here)
from ..metrics.similarity import (ALIGNMENTS, SCORE_STYLES, axis_align, placed, ssim_score,  # noqa: F401
                                  structural_similarity, unit_box, unit_tile)
from .base import STATUS_FIELDS, Stage, StageResult, ok_rows, status
from .split import island_arrays


class Score(Stage):
    name = "score"
    version = "2"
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
        split = inputs["split"]
        ids = unwrapped["island_id"].to_numpy()
        at = pd.Index(split["island_id"]).get_indexer(ids)  # raises if split's ids repeat
        if (at < 0).any():
            raise KeyError(ids[at < 0][0])
        geometry = zip(*(split[k].to_numpy()[at] for k in ("vertices", "faces", "uv")))
        rows = []
        for iid, oid, uv_unwrap, (verts, faces, uv) in zip(ids, unwrapped["object_id"].to_numpy(),
                                                           unwrapped["uv_unwrap"].to_numpy(), geometry):
            V, F, uv = island_arrays({"vertices": verts, "faces": faces, "uv": uv})
            uvm = np.asarray(uv_unwrap, dtype=np.float64).reshape(-1, 2)
            row = {"island_id": iid, "object_id": oid}
            try:
                row.update(ssim_score(V, F, uv, uvm, resolution=c["resolution"], style=c["style"],
                                      allow_reflection=c["allow_reflection"], margin_px=c["margin_px"],
                                      alignment=c["alignment"]))
                row.update(status())
            except Exception as exc:
                row.update(ssim=float("nan"), l1_aligned=float("nan"), rotation_deg=float("nan"), reflected=False)
                row.update(status("score_exception", f"{type(exc).__name__}: {exc}"[:400], dropped=False))
            rows.append(row)
        return StageResult(rows)
