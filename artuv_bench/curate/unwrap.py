"""Stage 4: unwrap every kept island with Minimum Stretch (or libigl SLIM), timed, to convergence.

``[unwrap] iterations`` is the budget and ``tolerance`` the stopping rule (relative change of
the scale-free symmetric Dirichlet energy between rounds; 0 = run exactly ``iterations``):
see :mod:`artuv_bench.solvers`.  Each row records the iterations used, the final energy and
its last relative change.  An island still changing when the budget is spent is dropped
with reason ``unwrap_not_converged``; its layout stays in the row for inspection.

``[unwrap] batch = true`` (blender backend only; default false) unwraps a shard's islands
together, one Blender call per round for every island still going
(:func:`artuv_bench.solvers.unwrap_charts`).  Its layouts are *not* the per-island ones
(Blender's result for an island depends on the other islands of its call; docs/performance.md,
"Batched unwrap"), so the key enters the fingerprint when true.  Per-island ``seconds`` and
``call_seconds`` in ``unwrap/_timings/`` are then shares, by faces, of the batched calls; each
call's real time is in ``unwrap/_batches/``.
"""
from __future__ import annotations

import time

import numpy as np
import pyarrow as pa

from ..solvers import NotConverged, UnwrapError, unwrap_charts, unwrap_each
from .base import STATUS_FIELDS, Stage, StageResult, ok_rows, status

BATCH_SCHEMA = pa.schema([
    ("call", pa.int32()), ("iterations", pa.int32()), ("islands", pa.int32()), ("faces", pa.int64()),
    ("call_seconds", pa.float64()), ("seconds", pa.float64()),
])
from .split import island_mesh

#: the split columns the stage reads
_COLUMNS = ("island_id", "object_id", "vertices", "faces")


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
        kept = split.loc[split["island_id"].isin(keep), list(_COLUMNS)]
        # (the columns as lists: a dict per row from to_dict("records") was a fifth of the Python here)
        records = [dict(zip(_COLUMNS, values)) for values in zip(*(kept[col].tolist() for col in _COLUMNS))]
        if c.get("batch") and c["backend"] == "blender" and records:
            return self._batched(records, c)
        charts = [island_mesh(r) for r in records]
        results, seconds = unwrap_each(charts, c["backend"], c["iterations"], c["tolerance"], c["first_round"],
                                       frames=shard_frames(charts))
        rows, timings = [], []
        for r, res, secs in zip(records, results, seconds):
            row, call = _row(r, c["backend"], res)
            rows.append(row)
            timings.append({"row_id": r["island_id"], "seconds": secs, "call_seconds": call})
        return StageResult(rows, timings)

    def _batched(self, records, c):
        t0 = time.perf_counter()
        charts = [island_mesh(r) for r in records]
        try:
            results, calls = unwrap_charts(charts, c["iterations"], c["tolerance"], c["first_round"])
        except Exception as exc:  # the batched call itself crashed: every island gets the crash
            results, calls = [exc] * len(charts), []
        faces = [len(F) for _, F in charts]
        rows, timings = [], []
        for r, res in zip(records, results):
            row, call = _row(r, "blender", res)
            rows.append(row)
            timings.append({"row_id": r["island_id"], "call_seconds": call, "seconds": 0.0})
        total = time.perf_counter() - t0
        for t, m in zip(timings, faces):  # the stage's time, shared by faces like the calls
            t["seconds"] = total * m / max(sum(faces), 1)
        batches = [{"call": i, "iterations": b.iterations, "islands": b.charts, "faces": b.faces,
                    "call_seconds": b.call_seconds, "seconds": b.seconds} for i, b in enumerate(calls)]
        return StageResult(rows, timings, extra={"unwrap/_batches": (BATCH_SCHEMA, batches)})


def shard_frames(charts: list) -> list:
    """:func:`~artuv_bench.metrics.jacobian.triangle_frames` of every chart ``(V, F)``, computed in one
    call over the shard's faces and cut per chart (``None`` for a chart whose corners cannot be
    gathered: its unwrap then fails as it would have).  Every value is per face, so each chart's
    are the bits of its own call; the energy of each round reuses them."""
    from ..metrics.jacobian import triangle_frames

    X, at = [], []
    for V, F in charts:
        try:
            x = np.asarray(V, dtype=np.float64)[np.asarray(F)]
        except (IndexError, TypeError, ValueError):
            x = None
        at.append(x is not None and x.ndim == 3 and x.shape[1:] == (3, 3))
        if at[-1]:
            X.append(x)
    if not X:
        return [None] * len(charts)
    cut = np.r_[0, np.cumsum([len(x) for x in X])].tolist()
    frames = triangle_frames(np.concatenate(X))
    parts = (tuple(f[lo:hi] for f in frames) for lo, hi in zip(cut[:-1], cut[1:]))
    return [next(parts) if ok else None for ok in at]


def _row(r: dict, backend: str, res) -> tuple[dict, float | None]:
    """The unwrap row of split row ``r`` from a :class:`ChartUV` or the exception raised instead."""
    row = {"island_id": r["island_id"], "object_id": r["object_id"], "backend": backend,
           "uv_unwrap": [], "iterations": 0, "energy": float("nan"), "rel_change": float("nan"),
           "converged": False}
    if isinstance(res, NotConverged):
        row.update(status(res.reason, res.detail))
        res = res.result
    elif isinstance(res, UnwrapError):
        row.update(status(res.reason, res.detail, dropped=False))
        res = None
    elif isinstance(res, Exception):
        row.update(status("unwrap_exception", f"{type(res).__name__}: {res}"[:400], dropped=False))
        res = None
    else:
        row.update(status())
    if res is None:
        return row, None
    row.update(uv_unwrap=res.uv.reshape(-1), iterations=res.iterations, energy=res.energy,
               rel_change=res.rel_change, converged=res.converged)
    return row, res.call_seconds
