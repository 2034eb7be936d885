"""UV overlap: triangle pairs whose images share positive area.

Candidates come from shapely's STRtree, a vectorised separating-axis test
discards pairs that only touch, and shapely's exact clipping measures the rest.

Touching triangles (a shared edge or vertex) intersect in zero area and never
count; ``rel_tol`` sets the share of the smaller triangle's area above which an
intersection is an overlap, so float noise along shared edges is ignored.
"""
from __future__ import annotations

import numpy as np
import shapely

from .geometry import signed_areas_2d


def triangle_polygons(UV: np.ndarray, F: np.ndarray) -> np.ndarray:
    """``(m,)`` shapely polygons of the UV triangles."""
    return shapely.polygons(UV[F])


def separated(A: np.ndarray, B: np.ndarray, rel_tol: float = 1e-9) -> np.ndarray:
    """``(k,) bool``: triangle pairs ``A, B (k, 3, 2)`` whose interiors are disjoint.

    Separating-axis test over the six edge normals; a gap of ``-rel_tol`` times
    the pair's size still counts as separated, so triangles that only touch are.
    """
    size = np.maximum(np.ptp(A, axis=1).max(axis=1), np.ptp(B, axis=1).max(axis=1))
    tol = rel_tol * size
    sep = np.zeros(len(A), dtype=bool)
    for T in (A, B):
        for e in range(3):
            d = T[:, (e + 1) % 3] - T[:, e]
            n = np.column_stack([-d[:, 1], d[:, 0]])
            n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)
            pa = np.einsum("kij,kj->ki", A, n)
            pb = np.einsum("kij,kj->ki", B, n)
            sep |= (pa.max(axis=1) <= pb.min(axis=1) + tol) | (pb.max(axis=1) <= pa.min(axis=1) + tol)
    return sep


def overlapping_pairs(UV: np.ndarray, F: np.ndarray, rel_tol: float = 1e-6,
                      group: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Pairs ``(i, j)``, ``i < j``, of UV triangles overlapping with positive area, and the areas.

    With ``group : (m,) int`` only pairs from different groups are returned
    (overlap between islands); without it, every pair (overlap inside a chart).
    Degenerate triangles (zero UV area) take part in no pair.
    """
    area = np.abs(signed_areas_2d(UV, F))
    live = np.flatnonzero(area > 0)
    empty = np.zeros(0, dtype=np.int64)
    if len(live) < 2:
        return empty, empty, np.zeros(0)
    polys = triangle_polygons(UV, F[live])
    tree = shapely.STRtree(polys)
    a, b = tree.query(polys, predicate="intersects")
    keep = a < b
    if group is not None:
        keep &= group[live[a]] != group[live[b]]
    a, b = a[keep], b[keep]
    tri = UV[F[live]]
    maybe = ~separated(tri[a], tri[b])  # most candidates only touch: skip the exact clipping for them
    a, b = a[maybe], b[maybe]
    if len(a) == 0:
        return empty, empty, np.zeros(0)
    inter = shapely.area(shapely.intersection(polys[a], polys[b]))
    i, j = live[a], live[b]
    hit = inter > rel_tol * np.minimum(area[i], area[j])
    return i[hit], j[hit], inter[hit]


def overlap_area(UV: np.ndarray, F: np.ndarray, rel_tol: float = 1e-6) -> float:
    """Total pairwise overlap area inside one chart (0 for an injective layout)."""
    return float(overlapping_pairs(UV, F, rel_tol)[2].sum())
