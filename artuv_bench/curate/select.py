"""Stage 6: keep the "manually adjusted" islands (ssim_min <= SSIM <= ssim_max).

The paper also hand-picked islands "with meaningful semantic information and
well-organized layouts".  We cannot hand-pick; ``[select] hook`` names an optional
``"module:function"`` that receives the candidate rows (a DataFrame with the
score columns) and returns one reason string per row ("" keeps it).  With no hook,
nothing is hand-picked and the dataset card says so.
"""
from __future__ import annotations


import pyarrow as pa

from ..registry import load_spec
from .base import STATUS_FIELDS, Stage, StageResult, ok_rows, status
from .split import GEOMETRY_FIELDS, ISLAND_KEY_FIELDS

DATASET_SCHEMA = pa.schema([
    *ISLAND_KEY_FIELDS, ("n_vertices", pa.int32()), ("n_faces", pa.int32()),
    *GEOMETRY_FIELDS, ("uv_minstretch", pa.list_(pa.float64())),
    ("ssim", pa.float64()), ("l1_aligned", pa.float64()),
])


def load_hook(spec: str):
    if not spec:
        return None
    return load_spec(spec, "a select hook function")


class Select(Stage):
    name = "select"
    version = "1"
    inputs = ("split", "unwrap", "score")
    schema = pa.schema([
        ("island_id", pa.string()), ("object_id", pa.string()), ("ssim", pa.float64()), *STATUS_FIELDS,
    ])

    def process(self, inputs, cfg):
        c = cfg["select"]
        scored = ok_rows(inputs["score"])
        rows, keep = [], []
        hook = load_hook(c["hook"])
        for s in scored.to_dict("records"):
            x = s["ssim"]
            if x < c["ssim_min"]:
                st = status("ssim_below_min", f"SSIM {x:.3f} < {c['ssim_min']}: the automatic unwrap differs too much")
            elif x > c["ssim_max"]:
                st = status("ssim_above_max", f"SSIM {x:.3f} > {c['ssim_max']}: not manually adjusted")
            else:
                st = status()
            rows.append({"island_id": s["island_id"], "object_id": s["object_id"], "ssim": x, **st})
        if hook is not None:
            cand = [r for r in rows if r["status"] == "ok"]
            if cand:
                ids = {r["island_id"] for r in cand}
                reasons = list(hook(scored[scored["island_id"].isin(ids)].reset_index(drop=True)))
                for r, why in zip(cand, reasons):
                    if why:
                        r.update(status("hook", str(why)))
        keep = any(r["status"] == "ok" for r in rows)
        data = []
        if keep:
            geo = inputs["split"].set_index("island_id")
            unw = inputs["unwrap"].set_index("island_id")
            sco = scored.set_index("island_id")
            for iid in [r["island_id"] for r in rows if r["status"] == "ok"]:
                g = geo.loc[iid]
                data.append({"island_id": iid, **{k: g[k] for k in ("object_id", "primitive", "primitive_name", "island",
                             "n_vertices", "n_faces", "vertices", "faces", "uv")},
                             "uv_minstretch": unw.loc[iid, "uv_unwrap"],
                             "ssim": sco.loc[iid, "ssim"], "l1_aligned": sco.loc[iid, "l1_aligned"]})
        return StageResult(rows, extra={"dataset": (DATASET_SCHEMA, data)})
