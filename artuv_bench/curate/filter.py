"""Stage 3: keep islands that are usable disks; every dropped island keeps its reason.

Checks, first failing one named: ``degenerate`` (arrays that make no mesh, NaN/Inf, zero 3D or UV area),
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

The per-island checks run for the whole shard at once (each island's sums as its own arrays would
give them, :func:`run_sums`), the overlap tests for a primitive's islands at once
(:mod:`artuv_bench.geometry.overlap`); the rows are those of a check per island, bit for bit.
"""
from __future__ import annotations

import numpy as np
import pyarrow as pa

from ..geometry import FOLD_REL_EPS, REL_3D_AREA_EPS, UV_AREA_EPS, signed_areas_2d
from ..geometry.overlap import overlapping_pairs, overlapping_pairs_within
from .base import STATUS_FIELDS, Stage, StageResult, status
from .split import island_arrays


def degenerate_reason(V, F, UV) -> str:
    return degenerate_reasons([(V, F, UV)])[0]


def run_sums(values: np.ndarray, lengths: np.ndarray) -> np.ndarray:
    """``(k,) float64``: the sums of the consecutive runs of ``values (N,) or (N, c)`` of ``lengths (k,)``
    rows, each equal bit for bit to ``values[lo:hi].sum()`` (numpy's pairwise summation over the run's
    elements): the runs of one length are summed together as the rows of one matrix."""
    lengths = np.asarray(lengths, dtype=np.int64)
    starts = np.cumsum(lengths) - lengths
    width = int(np.prod(values.shape[1:], dtype=np.int64))
    out = np.zeros(len(lengths))
    order = np.argsort(lengths, kind="stable")
    sizes = lengths[order]
    cuts = np.flatnonzero(np.diff(sizes)) + 1
    for lo, hi in zip(np.r_[0, cuts], np.r_[cuts, len(sizes)]):
        n = int(sizes[lo])
        if n == 0:
            continue
        runs = order[lo:hi]
        rows = values[starts[runs][:, None] + np.arange(n)]
        out[runs] = rows.reshape(len(runs), n * width).sum(axis=1)
    return out


def _concatenated(arrays):
    """The islands ``(V, F, UV)`` one after the other: ``V, FV, UV, FUV`` (the faces into the joined
    ``V`` and into the joined ``UV``) and the islands' vertex, UV and face counts."""
    V = [np.asarray(a[0], dtype=np.float64).reshape(-1, 3) for a in arrays]
    UV = [np.asarray(a[2], dtype=np.float64).reshape(-1, 2) for a in arrays]
    F = np.concatenate([np.asarray(a[1], dtype=np.int64).reshape(-1, 3) for a in arrays])
    nv, nuv, nf = (np.array([len(x) for x in xs], dtype=np.int64) for xs in (V, UV, [a[1] for a in arrays]))
    FV = F + np.repeat(np.cumsum(nv) - nv, nf)[:, None]
    FUV = F + np.repeat(np.cumsum(nuv) - nuv, nf)[:, None]
    return np.concatenate(V), FV, np.concatenate(UV), FUV, nv, nuv, nf


#: the degenerate reason of an island whose lists are not rows of 3 (vertices, faces) and 2 (UVs)
UNREADABLE = "island arrays not in rows of 3 (vertices, faces) and 2 (UVs)"
_EMPTY = (np.zeros((0, 3)), np.zeros((0, 3), dtype=np.int64), np.zeros((0, 2)))


def malformed_reasons(arrays) -> list[str]:
    """Per ``(V, F, UV)`` island, why its arrays do not make a mesh (``""`` when they do): not as many
    UVs as vertices, or a face index outside its vertices (a split table written by something else)."""
    if not arrays:
        return []
    nv = np.array([len(a[0]) for a in arrays], dtype=np.int64)
    nf = np.array([len(a[1]) for a in arrays], dtype=np.int64)
    F = np.concatenate([np.asarray(a[1], dtype=np.int64).reshape(-1, 3) for a in arrays])
    outside = ((F < 0) | (F >= np.repeat(nv, nf)[:, None])).any(axis=1)
    outside = np.bincount(np.repeat(np.arange(len(arrays)), nf), weights=outside, minlength=len(arrays)) > 0
    uneven = np.array([len(a[2]) for a in arrays], dtype=np.int64) != nv
    return np.select([uneven, outside], ["not as many UVs as vertices", "face index outside the vertices"],
                     "").tolist()


def degenerate_reasons(arrays) -> list[str]:
    """:func:`degenerate_reason` of each ``(V, F, UV)`` island, the per-face terms computed for all at
    once and summed per island as its own arrays would be (:func:`run_sums`): the same sums, the same
    comparisons.  Islands whose arrays are malformed (:func:`malformed_reasons`) are not measured: that
    is their reason."""
    if not arrays:
        return []
    bad_arrays = malformed_reasons(arrays)
    arrays = [_EMPTY if b else a for a, b in zip(arrays, bad_arrays)]
    V, FV, UV, FUV, nv, nuv, nf = _concatenated(arrays)
    bad = (run_sums((~np.isfinite(V).all(axis=1)).astype(np.float64), nv) > 0) | \
        (run_sums((~np.isfinite(UV).all(axis=1)).astype(np.float64), nuv) > 0)
    with np.errstate(invalid="ignore", over="ignore"):  # islands with non-finite values are decided first
        e = V[FV[:, [1, 2, 0]]] - V[FV]
        scale = run_sums(np.linalg.norm(e, axis=2), nf) ** 2
        a3 = 0.5 * run_sums(np.linalg.norm(np.cross(e[:, 0], -e[:, 2]), axis=1), nf)
        d = UV[FUV[:, [1, 2]]] - UV[FUV[:, [0, 0]]]
        auv = 0.5 * run_sums(np.abs(d[:, 0, 0] * d[:, 1, 1] - d[:, 0, 1] * d[:, 1, 0]), nf)
        zero_3d = a3 <= REL_3D_AREA_EPS * np.maximum(scale, 1e-300)
        zero_uv = auv <= UV_AREA_EPS
    reasons = np.select([bad, zero_3d, zero_uv], ["non-finite position or UV", "zero 3D area", "zero UV area"], "")
    return [b or r for b, r in zip(bad_arrays, reasons.tolist())]


def folded_counts(arrays) -> list[int]:
    """``folded_faces(UV, F).sum()`` of each ``(V, F, UV)`` island, for all at once (the per-island sums
    by :func:`run_sums`: the same thresholds)."""
    if not arrays:
        return []
    _V, _FV, UV, FUV, _nv, _nuv, nf = _concatenated(arrays)
    s = signed_areas_2d(UV, FUV)
    total = run_sums(np.abs(s), nf)
    sign = np.sign(run_sums(s, nf))
    sign[sign == 0] = 1.0
    with np.errstate(invalid="ignore"):
        folded = (s * np.repeat(sign, nf) < 0) & (np.abs(s) > np.repeat(FOLD_REL_EPS * total / np.maximum(nf, 1), nf))
    counts = run_sums(folded.astype(np.float64), nf).astype(np.int64)
    counts[total == 0] = 0
    return counts.tolist()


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

    #: the split columns the checks read
    _COLUMNS = ("island_id", "object_id", "primitive", "island", "n_vertices", "nonmanifold_edges", "boundary_loops",
                "euler", "vertices", "faces", "uv")

    def process(self, inputs, cfg):
        c = cfg["filter"]
        df = inputs["split"]
        df = df[(df["status"] == "ok") & (df["island"] >= 0)] if len(df) else df
        rows = []
        if len(df):
            # the primitives in groupby's order (sorted keys, rows in table order), only the columns
            # read here turned into records, once
            code = df.groupby(["object_id", "primitive"], sort=True).ngroup().to_numpy(dtype=np.float64)
            order = np.flatnonzero(code >= 0)  # rows of no group (null keys) are in none
            order = order[np.argsort(code[order], kind="stable")]
            records = df.iloc[order][list(self._COLUMNS)].to_dict("records")
            # the per-island checks, for the whole shard at once
            arrays = [self._arrays(r) for r in records]
            unreadable = [a is None for a in arrays]
            arrays = [_EMPTY if a is None else a for a in arrays]
            degenerate = [UNREADABLE if u else d for u, d in zip(unreadable, degenerate_reasons(arrays))]
            checks = [self._shape_reason(r, len(a[0]), d, c) for r, a, d in zip(records, arrays, degenerate)]
            ask = [k for k, (reason, _) in enumerate(checks) if not reason]
            folded = [-1] * len(records)
            for k, n in zip(ask, folded_counts([arrays[k] for k in ask])):
                folded[k] = n
            cuts = np.flatnonzero(np.diff(code[order])) + 1
            for lo, hi in zip(np.r_[0, cuts], np.r_[cuts, len(order)]):
                rows.extend(self._primitive(records[lo:hi], arrays[lo:hi], degenerate[lo:hi], checks[lo:hi],
                                            folded[lo:hi], c))
        if c["drop_overlapping_objects"]:
            overlapping = {r["object_id"] for r in rows if r["cross_overlap_islands"] > 0}
            for r in rows:
                if r["object_id"] in overlapping and r["status"] == "ok":
                    r.update(status("object_overlap", "islands of this object overlap each other in UV"))
        return StageResult(rows)

    def _primitive(self, islands: list[dict], arrays: list, degenerate: list[str], checks: list[tuple[str, str]],
                   folded: list[int], c: dict) -> list[dict]:
        """The rows of one primitive's islands, from their arrays, per-island checks and folded-face
        counts (those of the islands that passed the checks): the overlap measured here."""
        wanted = [not reason for reason, _ in checks]
        cross = self._cross_overlap(arrays, degenerate, wanted, c["overlap_rel_area"])
        own = self._own_overlap(arrays, wanted, c["overlap_rel_area"])
        out = []
        for n, r in enumerate(islands):
            (reason, detail), (n_other, a_other) = checks[n], cross[n]
            row = {k: r[k] for k in ("island_id", "object_id", "primitive", "island", "n_vertices")}
            row.update(n_folded=-1, overlap_pairs=-1, overlap_area=-1.0,
                       cross_overlap_islands=n_other, cross_overlap_area=a_other)
            if not reason:
                n_pairs, area = own[n]
                row.update(n_folded=folded[n], overlap_pairs=n_pairs, overlap_area=area)
                if folded[n] or n_pairs:
                    reason, detail = "uv_overlap", f"{folded[n]} folded faces, {n_pairs} overlapping triangle pairs"
                elif c["drop_cross_island_overlap"] and n_other:
                    reason, detail = "overlaps_other_island", f"overlaps {n_other} other islands"
            row.update(status(reason, detail))
            out.append(row)
        return out

    @staticmethod
    def _arrays(r: dict):
        """The island's ``(V, F, UV)``, None if its lists do not make rows (:data:`UNREADABLE`)."""
        try:
            return island_arrays(r)
        except (ValueError, TypeError):
            return None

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
    def _own_overlap(arrays, wanted, rel_tol) -> dict[int, tuple[int, float]]:
        """Per wanted island: its overlapping triangle pairs and their total area.

        The islands are measured together, each only against itself (:func:`overlapping_pairs_within`:
        the same pairs and areas as a call per island); the islands' triangles are consecutive, so an
        island's pairs are one run of the result, summed as the island's own array would be.
        """
        ask = [k for k, w in enumerate(wanted) if w]
        if not ask:
            return {}
        offsets = np.cumsum([0] + [len(arrays[k][0]) for k in ask])
        UV = np.concatenate([arrays[k][2] for k in ask])
        F = np.concatenate([arrays[k][1] + offsets[n] for n, k in enumerate(ask)])
        group = np.concatenate([np.full(len(arrays[k][1]), n) for n, k in enumerate(ask)])
        i, _j, area = overlapping_pairs_within(UV, F, group, rel_tol)
        gi, n = group[i], np.arange(len(ask))
        return {k: (int(hi - lo), float(area[lo:hi].sum()))
                for k, lo, hi in zip(ask, np.searchsorted(gi, n, "left"), np.searchsorted(gi, n, "right"))}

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
        # per island, the pairs it takes part in, in pair order (as a boolean mask would select them).
        # Pairs come sorted by (i, j) and the islands' triangles are consecutive, in island order: the
        # pairs whose first triangle is island k's are one run of gi, and those whose second one is
        # (a stable sort by gj keeps them in pair order) all come before that run, their first triangle
        # being in an earlier island.
        by_j = np.argsort(gj.astype(np.uint16) if len(arrays) <= 1 << 16 else gj, kind="stable")
        gj_sorted = gj[by_j]
        ask = np.asarray([k for k in live if wanted[k]])
        ranges = zip(ask, np.searchsorted(gi, ask, "left"), np.searchsorted(gi, ask, "right"),
                     np.searchsorted(gj_sorted, ask, "left"), np.searchsorted(gj_sorted, ask, "right"))
        for k, a0, a1, b0, b1 in ranges:
            if a1 > a0 or b1 > b0:
                as_j = by_j[b0:b1]
                partner = np.concatenate([gi[as_j], gj[a0:a1]])
                result[k] = (len(np.unique(partner)), float(area[np.concatenate([as_j, np.arange(a0, a1)])].sum()))
        return result
