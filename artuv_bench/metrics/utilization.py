"""UV utilization of the unit square.

Definition: ``utilization = 100 * area([0, 1]^2 ∩ ⋃_f T_f)``, the area of the union
of the UV triangles clipped to the unit square (whose area is 1).  Area outside
the square does not count; area covered more than once counts once.  That is
"UV area inside the square minus multiply covered area", exactly, for any
number of layers.

Computed exactly: triangles that overlap no other contribute their clipped area
(their interiors are disjoint from all others); the triangles in overlapping
pairs are clipped and united with shapely.  Faces with non-finite UVs are
ignored.
"""
from __future__ import annotations

import numpy as np


def clipped_areas(UV: np.ndarray, F: np.ndarray, areas: np.ndarray | None = None,
                  corner_uv: np.ndarray | None = None) -> np.ndarray:
    """``(m,) float64``: area of each UV triangle inside ``[0, 1]^2`` (0 for non-finite faces).

    Triangles inside the square keep their area, triangles outside score 0, and
    only the ones crossing its border are clipped (shapely, exact up to float
    rounding).  ``areas``: the unsigned UV areas (:func:`.overlap_metrics.uv_areas`) when the caller
    has them; ``corner_uv``: ``UV[F]`` when the caller has it.
    """
    import shapely

    T = UV[F] if corner_uv is None else corner_uv
    (ax, ay), (bx, by), (cx, cy) = T[:, 0].T, T[:, 1].T, T[:, 2].T
    area = np.abs(0.5 * ((bx - ax) * (cy - ay) - (by - ay) * (cx - ax))) if areas is None else areas  # uv_areas
    finite = np.isfinite(ax) & np.isfinite(ay) & np.isfinite(bx) & np.isfinite(by) & np.isfinite(cx) & np.isfinite(cy)
    lox, loy = np.minimum(np.minimum(ax, bx), cx), np.minimum(np.minimum(ay, by), cy)
    hix, hiy = np.maximum(np.maximum(ax, bx), cx), np.maximum(np.maximum(ay, by), cy)
    inside = finite & (lox >= 0) & (loy >= 0) & (hix <= 1) & (hiy <= 1)
    outside = ~finite | (hix <= 0) | (hiy <= 0) | (lox >= 1) | (loy >= 1)
    out = np.where(inside, area, 0.0)
    cross = np.flatnonzero(~inside & ~outside & (area > 0))
    if len(cross):
        box = shapely.box(0.0, 0.0, 1.0, 1.0)
        out[cross] = shapely.area(shapely.intersection(shapely.polygons(T[cross]), box))
    return out


def utilization(UV: np.ndarray, F: np.ndarray, pairs: tuple | None = None, areas: np.ndarray | None = None,
                corner_uv: np.ndarray | None = None) -> float:
    """``100 * area([0, 1]^2 ∩ union of UV triangles)`` (module docstring), in %.

    ``UV : (k, 2)``, ``F : (m, 3)``; ``pairs`` from
    :func:`.overlap_metrics.uv_overlap_pairs` and ``areas`` from :func:`.overlap_metrics.uv_areas`,
    computed when not given; ``corner_uv``: ``UV[F]`` when the caller has it.  NaN for no faces.
    """
    import shapely

    from .overlap_metrics import uv_overlap_pairs

    if len(F) == 0:
        return float("nan")
    clipped = clipped_areas(UV, F, areas, corner_uv)
    i, j, _ = uv_overlap_pairs(UV, F) if pairs is None else pairs
    involved = np.zeros(len(F), dtype=bool)
    involved[i] = involved[j] = True
    total = float(clipped[~involved].sum())
    keep = np.flatnonzero(involved & (clipped > 0))
    if len(keep):
        box = shapely.box(0.0, 0.0, 1.0, 1.0)
        from .overlap_metrics import _extent, robust_union
        union = robust_union(shapely.polygons(UV[F[keep]]), lambda: _extent(UV))
        total += float(shapely.area(shapely.intersection(union, box)))
    return 100.0 * total
