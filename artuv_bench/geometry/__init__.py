"""Per-face geometry shared by filters, scores and metrics (vectorised over faces).

Tolerances live here, once: every tolerance of the numeric core (geometry, islands, charts,
overlap, render, metrics), of the curation's cleaning, filter and alignment, and the collapsed-layout
test of the unwrappers is one of the names below; the modules that use one import it (and may
re-export it under the name they documented before).  What stays with its module: the Blender chart
check's thresholds (``methods.chart_check``), solvers' stopping rules, the metrics' definitional
parameters (``metrics.definitions``, the seam-matching distance of ``metrics.seam_quality``), and
guards against division by zero (``max(x, 1e-300)``), which are no tolerance.
"""
from __future__ import annotations

import numpy as np

# --- tolerances (one place) ----------------------------------------------------------------------
#: a 3D triangle is degenerate when twice its area <= AREA_EPS * its longest edge squared
AREA_EPS = 1e-12
#: a valid face is UV-degenerate when sigma2 <= SIGMA_EPS * sigma1 (or sigma1 == 0)
SIGMA_EPS = 1e-12
#: an island whose 3D area is <= this times its squared total edge length is degenerate (filter)
REL_3D_AREA_EPS = 1e-12
#: an island whose UV area is <= this, in UV units (a 1e-6 x 1e-6 square), is collapsed (filter)
UV_AREA_EPS = 1e-12
#: the grid an *artist's* UVs are snapped to before two corners count as the same UV point
#: (files store the two sides of an uncut edge as separate UVs that can differ by float noise);
#: a method's own output shares UVs exactly and is compared with tolerance 0
UV_TOL = 1e-6
#: faces with |UV area| below this times the mean face area are never counted as folded
FOLD_REL_EPS = 1e-9
#: an intersection counts as overlap above this share of the smaller triangle's UV area
OVERLAP_REL_TOL = 1e-6
#: separating-axis tolerance: a gap of ``-SAT_REL_TOL`` times the pair's size still separates
SAT_REL_TOL = 1e-9
#: relative margin of the shared-edge / shared-vertex orientation tests of the overlap search.
#: Far below ``SAT_REL_TOL``: a pair they discard is one the separating-axis test discards too
#: (disjoint interiors, or an overlap thinner than its tolerance), so they change no result.
TOPO_EPS = 1e-12
#: a 3D face is degenerate for :func:`artuv_bench.io.checks.clean_mesh` when its smallest height
#: is below this (trimesh ``nondegenerate_faces(height=...)``, absolute, in mesh units)
FACE_HEIGHT_EPS = 1e-12
#: a layout whose UV extent is <= this along u or v is collapsed: the unwrap did not run
UV_COLLAPSED_EXTENT = 1e-9
#: rasterising: a pixel centre within this many pixels outside a triangle's edge is inside it
RASTER_EPS = 1e-6
#: canonical frame of a layout: a rule decides only between candidates it separates by more
#: than this, relative to the layout's size (:func:`artuv_bench.geometry.align.canonical_angle`)
ALIGN_REL_TOL = 1e-6
#: snap-rounding grid of the retry of a union GEOS cannot form exactly, relative to the layout's
#: extent (:mod:`artuv_bench.metrics.overlap_metrics`)
UNION_GRID_REL = 1e-9


def rows_all(mask: np.ndarray) -> np.ndarray:
    """``(m,) bool``: ``mask.all(axis=(1, ...))`` of a boolean ``(m, ...)`` array: at once when every entry
    is true (the usual case: a whole-array test is many times faster than one per row), else by columns."""
    mask = mask.reshape(len(mask), int(np.prod(mask.shape[1:])))
    if mask.all():
        return np.ones(len(mask), dtype=bool)
    out = mask[:, 0].copy()
    for c in range(1, mask.shape[1]):
        out &= mask[:, c]
    return out


def rows_any(mask: np.ndarray) -> np.ndarray:
    """``(m,) bool``: ``mask.any(axis=(1, ...))`` of a boolean ``(m, ...)`` array (as :func:`rows_all`)."""
    mask = mask.reshape(len(mask), int(np.prod(mask.shape[1:])))
    if not mask.any():
        return np.zeros(len(mask), dtype=bool)
    out = mask[:, 0].copy()
    for c in range(1, mask.shape[1]):
        out |= mask[:, c]
    return out


def faces_inside(faces: list, counts: list) -> np.ndarray:
    """Per chart: whether its faces ``F_i`` (integer, at least one) all index ``0 <= F_i < counts[i]``.

    For many small charts at once (one concatenation and two ``reduceat``, exact for integers)
    instead of a ``min`` and a ``max`` per chart."""
    k = len(faces)
    out = np.zeros(k, dtype=bool)
    sizes = np.array([np.size(F) for F in faces], dtype=np.int64)
    whole = [i for i, F in enumerate(faces) if sizes[i] and isinstance(F, np.ndarray) and F.dtype.kind in "iu"]
    if not whole:
        return out
    flat = np.concatenate([faces[i].reshape(-1) for i in whole]).astype(np.int64, copy=False)
    starts = np.r_[0, np.cumsum(sizes[whole])[:-1]]
    n = np.array([counts[i] for i in whole], dtype=np.int64)
    out[whole] = (np.minimum.reduceat(flat, starts) >= 0) & (np.maximum.reduceat(flat, starts) < n)
    return out


def weld(V: np.ndarray, tol: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """Weld equal positions.  Returns ``(index (n,) int64, unique (k, 3))``.

    ``tol == 0`` welds exactly equal coordinates (``-0.0 == 0.0``); otherwise
    coordinates are snapped to a grid of size ``tol`` first.
    """
    key = V + 0.0  # turns -0.0 into 0.0 so the byte-wise unique agrees with ==
    if tol > 0:
        key = np.round(V / tol)
    if key.ndim == 2 and len(key) and np.isfinite(key).all():
        # np.unique(axis=0)'s answer from a lexicographic sort of the columns (stable, so each
        # position's first vertex comes first): ids are the ranks of the sorted distinct rows
        order = np.lexsort(key.T[::-1])
        ks = key[order]
        new = np.empty(len(ks), dtype=bool)
        new[0] = True
        new[1:] = rows_any(ks[1:] != ks[:-1])
        inverse = np.empty(len(ks), dtype=np.int64)
        inverse[order] = np.cumsum(new) - 1
        return inverse, V[order[new]]
    _, first, inverse = np.unique(key, axis=0, return_index=True, return_inverse=True)
    return inverse.reshape(-1).astype(np.int64), V[first]


def triangle_areas_3d(V: np.ndarray, F: np.ndarray) -> np.ndarray:
    """``V : (n, 3)``, ``F : (m, 3)`` -> ``(m,)`` unsigned areas."""
    a, b, c = V[F[:, 0]], V[F[:, 1]], V[F[:, 2]]
    return 0.5 * np.linalg.norm(np.cross(b - a, c - a), axis=1)


def corner_areas_3d(X: np.ndarray) -> np.ndarray:
    """``X : (m, 3, 3)`` corner positions -> ``(m,)`` unsigned areas (:func:`triangle_areas_3d`'s arithmetic)."""
    return 0.5 * np.linalg.norm(np.cross(X[:, 1] - X[:, 0], X[:, 2] - X[:, 0]), axis=1)


def signed_areas_2d(UV: np.ndarray, F: np.ndarray) -> np.ndarray:
    """``UV : (n, 2)``, ``F : (m, 3)`` -> ``(m,)`` signed areas (> 0: counter-clockwise)."""
    if (isinstance(UV, np.ndarray) and UV.dtype == np.float64 and UV.ndim == 2 and UV.shape[1] == 2
            and isinstance(F, np.ndarray) and F.dtype.kind in "iu" and F.ndim == 2 and F.shape[1] == 3
            and len(F) > 64 and F.min() >= 0 and F.max() < len(UV)):
        from .jit import kernel
        compiled = kernel("artuv_bench.geometry.areas_kernel", "signed_areas_2d")
        if compiled is not None:
            from numba.core.errors import NumbaError
            try:
                return compiled(UV, F)
            except NumbaError:  # where it cannot compile: numpy below (the same doubles)
                pass
    a, b, c = UV[F[:, 0]], UV[F[:, 1]], UV[F[:, 2]]
    e1, e2 = b - a, c - a
    return 0.5 * (e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0])


def corner_signed_areas_2d(T: np.ndarray) -> np.ndarray:
    """``T : (m, 3, 2)`` corner UVs -> ``(m,)`` signed areas (:func:`signed_areas_2d`'s arithmetic)."""
    e1, e2 = T[:, 1] - T[:, 0], T[:, 2] - T[:, 0]
    return 0.5 * (e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0])


def face_normals(V: np.ndarray, F: np.ndarray) -> np.ndarray:
    """``(m, 3)`` unit normals; zero vectors for degenerate faces."""
    a, b, c = V[F[:, 0]], V[F[:, 1]], V[F[:, 2]]
    n = np.cross(b - a, c - a)
    norm = np.linalg.norm(n, axis=1, keepdims=True)
    return np.divide(n, norm, out=np.zeros_like(n), where=norm > 0)


def orientation(UV: np.ndarray, F: np.ndarray) -> int:
    """+1 if the chart is mostly counter-clockwise (by area), -1 if mirrored, 0 if flat."""
    return int(np.sign(signed_areas_2d(UV, F).sum()))


def folded_faces(UV: np.ndarray, F: np.ndarray, rel_eps: float = FOLD_REL_EPS) -> np.ndarray:
    """``(m,) bool``: faces whose UV winding is opposite to the chart's dominant winding.

    A mirrored chart (all faces clockwise) has no folds; a fold is a minority of
    faces turned over.  Faces with |area| below ``rel_eps`` times the mean face area
    are not counted as folded (they are degenerate, handled separately).
    """
    s = signed_areas_2d(UV, F)
    total = np.abs(s).sum()
    if total == 0:
        return np.zeros(len(F), dtype=bool)
    sign = np.sign(s.sum()) or 1.0
    return (s * sign < 0) & (np.abs(s) > rel_eps * total / max(len(F), 1))
