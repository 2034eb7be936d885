"""Stage 3: keep islands that are usable disks; every dropped island keeps its reason.

Checks, first failing one named: ``degenerate`` (NaN/Inf, zero 3D or UV area),
``fragment`` (fewer than ``min_vertices``), ``too_large`` (``max_vertices`` or
more), ``non_manifold`` (an edge in three or more faces), ``not_disk`` (no
boundary, several boundary loops, or a handle), ``uv_overlap`` (folded triangles
or two triangles overlapping with positive area), and, only when
``drop_cross_island_overlap`` is set, ``overlaps_other_island``; then, only when
``drop_overlapping_objects`` is set (the paper "filtered out cases with overlapping UV
maps"), every island of an object in which any two islands overlap gets
``object_overlap`` (the whole object goes, as the paper's filter would).  Overlap with
other islands is always measured for the islands that pass the per-island checks (within
the same primitive, i.e. the same material: islands of different materials sample different
textures); islands dropped before that get ``-1``.
"""
from __future__ import annotations

import numpy as np
import pyarrow as pa

from ..geometry import REL_3D_AREA_EPS, UV_AREA_EPS, folded_faces, signed_areas_2d, triangle_areas_3d
from ..overlap import overlapping_pairs
from .base import STATUS_FIELDS, Stage, StageResult, status
from .split import island_arrays


def degenerate_reason(V, F, UV) -> str:
    if not (np.isfinite(V).all() and np.isfinite(UV).all()):
        return "non-finite position or UV"
    e = V[F[:, [1, 2, 0]]] - V[F]
    scale = float(np.linalg.norm(e, axis=2).sum()) ** 2
    a3 = triangle_areas_3d(V, F).sum()
    if a3 <= REL_3D_AREA_EPS * max(scale, 1e-300):
        return "zero 3D area"
    auv = np.abs(signed_areas_2d(UV, F)).sum()
    if auv <= UV_AREA_EPS:
        return "zero UV area"
    return ""


class Filter(Stage):
    name = "filter"
    version = "2"
    inputs = ("split",)
    schema = pa.schema([
        ("island_id", pa.string()), ("object_id", pa.string()), ("primitive", pa.int32()),
        ("island", pa.int32()), ("n_vertices", pa.int32()),
        ("n_folded", pa.int32()), ("overlap_pairs", pa.int32()), ("overlap_area", pa.float64()),
        ("cross_overlap_islands", pa.int32()), ("cross_overlap_area", pa.float64()),
        *STATUS_FIELDS,
    ])

    def process(self, inputs, cfg):
        c = cfg["filter"]
        df = inputs["split"]
        df = df[(df["status"] == "ok") & (df["island"] >= 0)] if len(df) else df
        rows = []
        for (_oid, _prim), group in df.groupby(["object_id", "primitive"], sort=True):
            rows.extend(self._primitive(group.to_dict("records"), c))
        if c["drop_overlapping_objects"]:
            overlapping = {r["object_id"] for r in rows if r["cross_overlap_islands"] > 0}
            for r in rows:
                if r["object_id"] in overlapping and r["status"] == "ok":
                    r.update(status("object_overlap", "islands of this object overlap each other in UV"))
        return StageResult(rows)

    def _primitive(self, islands: list[dict], c: dict) -> list[dict]:
        arrays = [island_arrays(r) for r in islands]
        degenerate = [degenerate_reason(*a) for a in arrays]
        checks = [self._shape_reason(r, len(V), deg, c) for r, (V, _F, _UV), deg in zip(islands, arrays, degenerate)]
        cross = self._cross_overlap(arrays, degenerate, [not reason for reason, _ in checks], c["overlap_rel_area"])
        out = []
        for r, (V, F, UV), (reason, detail), (n_other, a_other) in zip(islands, arrays, checks, cross):
            row = {k: r[k] for k in ("island_id", "object_id", "primitive", "island", "n_vertices")}
            row.update(n_folded=-1, overlap_pairs=-1, overlap_area=-1.0,
                       cross_overlap_islands=n_other, cross_overlap_area=a_other)
            if not reason:
                folded = int(folded_faces(UV, F).sum())
                i, _j, area = overlapping_pairs(UV, F, c["overlap_rel_area"])
                row.update(n_folded=folded, overlap_pairs=len(i), overlap_area=float(area.sum()))
                if folded or len(i):
                    reason, detail = "uv_overlap", f"{folded} folded faces, {len(i)} overlapping triangle pairs"
                elif c["drop_cross_island_overlap"] and n_other:
                    reason, detail = "overlaps_other_island", f"overlaps {n_other} other islands"
            row.update(status(reason, detail))
            out.append(row)
        return out

    @staticmethod
    def _shape_reason(r: dict, n: int, deg: str, c: dict) -> tuple[str, str]:
        """The first failing per-island check before overlap, ``("", "")`` if none."""
        if deg:
            return "degenerate", deg
        if n < c["min_vertices"]:
            return "fragment", f"{n} vertices < {c['min_vertices']}"
        if n >= c["max_vertices"]:
            return "too_large", f"{n} vertices >= {c['max_vertices']}"
        if r["nonmanifold_edges"] > 0:
            return "non_manifold", f"{r['nonmanifold_edges']} edges in 3+ faces"
        if r["boundary_loops"] != 1 or r["euler"] != 1:
            return "not_disk", f"{r['boundary_loops']} boundary loops, Euler characteristic {r['euler']}"
        return "", ""

    @staticmethod
    def _cross_overlap(arrays, degenerate, wanted, rel_tol) -> list[tuple[int, float]]:
        """Per wanted island: how many other islands of the primitive it overlaps, and the area.

        Only islands that passed the per-island checks are measured (against every other
        non-degenerate island); the rest get ``(-1, -1.0)``.  Objects with thousands of tiny
        islands stacked on one tiling texture have millions of overlapping pairs among islands
        that are dropped anyway (a fragment over a fragment); measuring them dominated the stage.
        """
        live = [k for k, d in enumerate(degenerate) if not d]
        result = [(0, 0.0) if w else (-1, -1.0) for w in wanted]
        if len(live) < 2 or not any(wanted[k] for k in live):
            return result
        offsets = np.cumsum([0] + [len(arrays[k][0]) for k in live])
        UV = np.concatenate([arrays[k][2] for k in live])
        F = np.concatenate([arrays[k][1] + offsets[n] for n, k in enumerate(live)])
        group = np.concatenate([np.full(len(arrays[k][1]), k) for k in live])
        need = np.concatenate([np.full(len(arrays[k][1]), bool(wanted[k])) for k in live])
        i, j, area = overlapping_pairs(UV, F, rel_tol, group=group, need=need)
        gi, gj = group[i], group[j]
        # per island, the pairs it takes part in, in pair order (as a boolean mask would select them):
        # one stable sort of both ends instead of a mask per island (quadratic with thousands of islands)
        ends = np.concatenate([gi, gj])
        order = np.argsort(ends, kind="stable")
        ends, partner = ends[order], np.concatenate([gj, gi])[order]
        pair = np.concatenate([np.arange(len(i)), np.arange(len(i))])[order]
        live = np.asarray(live)
        for k, lo, hi in zip(live, np.searchsorted(ends, live, "left"), np.searchsorted(ends, live, "right")):
            if hi > lo and wanted[k]:
                result[k] = (len(np.unique(partner[lo:hi])), float(area[np.sort(pair[lo:hi])].sum()))
        return result
