"""Stage 4: unwrap every kept island with Minimum Stretch (or libigl SLIM), timed."""
from __future__ import annotations

import time

import pyarrow as pa

from ..unwrap import UnwrapError, unwrap_chart
from .base import STATUS_FIELDS, Stage, StageResult, ok_rows, status
from .split import island_arrays


class Unwrap(Stage):
    name = "unwrap"
    version = "1"
    inputs = ("split", "filter")
    schema = pa.schema([
        ("island_id", pa.string()), ("object_id", pa.string()), ("backend", pa.string()),
        ("uv_unwrap", pa.list_(pa.float64())),  # (n, 2) flattened, same vertex order as split's uv
        *STATUS_FIELDS,
    ])

    def process(self, inputs, cfg):
        c = cfg["unwrap"]
        keep = set(ok_rows(inputs["filter"])["island_id"]) if len(inputs["filter"]) else set()
        split = inputs["split"]
        rows, timings = [], []
        for r in split[split["island_id"].isin(keep)].to_dict("records"):
            V, F, _ = island_arrays(r)
            t0 = time.perf_counter()
            row = {"island_id": r["island_id"], "object_id": r["object_id"], "backend": c["backend"], "uv_unwrap": []}
            call = None
            try:
                res = unwrap_chart(V, F, c["backend"], c["iterations"])
                row["uv_unwrap"] = res.uv.reshape(-1)
                call = res.call_seconds
                row.update(status())
            except UnwrapError as exc:
                row.update(status(exc.reason, exc.detail, dropped=False))
            except Exception as exc:  # a solver crash on one island must not stop the shard
                row.update(status("unwrap_exception", f"{type(exc).__name__}: {exc}"[:400], dropped=False))
            rows.append(row)
            timings.append({"row_id": r["island_id"], "seconds": time.perf_counter() - t0, "call_seconds": call})
        return StageResult(rows, timings)
