"""Stage 4: unwrap every kept island with Minimum Stretch (or libigl SLIM), timed, to convergence.

``[unwrap] iterations`` is the budget and ``tolerance`` the stopping rule (relative change of
the scale-free symmetric Dirichlet energy between rounds; 0 = run exactly ``iterations``):
see :mod:`artuv_bench.unwrap`.  Each row records the iterations used, the final energy and
its last relative change.  An island still changing when the budget is spent is dropped
with reason ``unwrap_not_converged``; its layout stays in the row for inspection.
"""
from __future__ import annotations

import time

import pyarrow as pa

from ..unwrap import NotConverged, UnwrapError, unwrap_chart
from .base import STATUS_FIELDS, Stage, StageResult, ok_rows, status
from .split import island_arrays


class Unwrap(Stage):
    name = "unwrap"
    version = "2"
    inputs = ("split", "filter")
    schema = pa.schema([
        ("island_id", pa.string()), ("object_id", pa.string()), ("backend", pa.string()),
        ("uv_unwrap", pa.list_(pa.float64())),  # (n, 2) flattened, same vertex order as split's uv
        ("iterations", pa.int32()),      # solver iterations of the stored layout (0: none)
        ("energy", pa.float64()),        # scale-free symmetric Dirichlet energy (4 = isometric)
        ("rel_change", pa.float64()),    # relative energy change of the last round (NaN: one round)
        ("converged", pa.bool_()),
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
            row = {"island_id": r["island_id"], "object_id": r["object_id"], "backend": c["backend"],
                   "uv_unwrap": [], "iterations": 0, "energy": float("nan"), "rel_change": float("nan"),
                   "converged": False}
            call = None
            try:
                res = unwrap_chart(V, F, c["backend"], c["iterations"], c["tolerance"], c["first_round"])
                row.update(status())
            except NotConverged as exc:
                res = exc.result
                row.update(status(exc.reason, exc.detail))
            except UnwrapError as exc:
                res = None
                row.update(status(exc.reason, exc.detail, dropped=False))
            except Exception as exc:  # a solver crash on one island must not stop the shard
                res = None
                row.update(status("unwrap_exception", f"{type(exc).__name__}: {exc}"[:400], dropped=False))
            if res is not None:
                row.update(uv_unwrap=res.uv.reshape(-1), iterations=res.iterations, energy=res.energy,
                           rel_change=res.rel_change, converged=res.converged)
                call = res.call_seconds
            rows.append(row)
            timings.append({"row_id": r["island_id"], "seconds": time.perf_counter() - t0, "call_seconds": call})
        return StageResult(rows, timings)
