"""Flipped faces and overlapped UV area.

Two different things are called "overlap":

* ArtUV's "Overlap %" counts faces with a flipped UV normal: :func:`flipped_pct`
  (relative to the chart's dominant winding, so a mirrored chart is not flipped)
  and :func:`flipped_pct_raw` (``det J < 0``, mirrored charts included);
* a true overlap measure is UV area covered more than once: :func:`overlap_pct`, the
  share of the *used* UV area (the union of the UV triangles) that lies under two or more
  triangles, exact from the pairwise triangle intersections
  (:func:`artuv_bench.geometry.overlap.overlapping_pairs`) united with shapely; a share, so at most
  100 (an island stacked on another is 100% of their area, however many copies);
* the stacking ratio :func:`overlap_stacked_pct` (and :func:`overlap_pct_within`, the same
  within islands) is the *sum over pairs* of intersection areas over the total UV area: a
  region covered by ``k`` triangles counts ``k (k - 1) / 2`` times, so it exceeds 100 for
  reused islands (ten copies of an island: 4,500%); for layouts with at most double coverage
  it is the doubly covered area over the total area.
"""
from __future__ import annotations

import numpy as np

from ..geometry import UNION_GRID_REL, signed_areas_2d
from .definitions import OVERLAP_REL_TOL

Pairs = tuple[np.ndarray, np.ndarray, np.ndarray]


def flipped_faces(det: np.ndarray, area: np.ndarray, valid: np.ndarray, degenerate: np.ndarray,
                  labels: np.ndarray) -> np.ndarray:
    """``(m,) bool``: valid faces whose UV winding is opposite to their chart's dominant winding.

    ``det : (m,)`` det J, ``area : (m,)`` 3D areas, ``degenerate : (m,) bool``
    UV-degenerate faces (never flipped), ``labels : (m,) int`` charts.  A chart's
    dominant winding is the sign of its total signed UV area ``sum det_f A_f``
    (counter-clockwise when zero).
    """
    labels = np.asarray(labels, dtype=np.int64)
    live = valid & ~degenerate
    if not live.any():
        return np.zeros(len(det), dtype=bool)
    signed = np.where(live, det * area, 0.0)
    dominant = np.sign(np.bincount(labels, signed, minlength=int(labels.max()) + 1))
    dominant[dominant == 0] = 1.0
    return live & (signed * dominant[labels] < 0)


def flipped_pct(det, area, valid, degenerate, labels) -> float:
    """% of valid faces in :func:`flipped_faces` (NaN without valid faces)."""
    n = int(valid.sum())
    return 100.0 * flipped_faces(det, area, valid, degenerate, labels).sum() / n if n else float("nan")


def flipped_pct_raw(det: np.ndarray, valid: np.ndarray, degenerate: np.ndarray) -> float:
    """% of valid, non-UV-degenerate faces with ``det J < 0`` among valid faces (mirrored charts count)."""
    n = int(valid.sum())
    return 100.0 * (valid & ~degenerate & (det < 0)).sum() / n if n else float("nan")


def uv_overlap_pairs(UV: np.ndarray, F: np.ndarray, rel_tol: float = OVERLAP_REL_TOL,
                     signed: np.ndarray | None = None) -> Pairs:
    """Overlapping UV triangle pairs ``(i, j, area)`` of ``UV : (k, 2)``, ``F : (m, 3)`` (face ids into ``F``).

    :func:`artuv_bench.geometry.overlap.overlapping_pairs` on the faces with finite UVs.  ``signed``:
    ``signed_areas_2d(UV, F)`` when the caller has it.
    """
    from ..geometry.overlap import overlapping_pairs

    if np.isfinite(UV).all():  # every face is finite: nothing to leave out
        return overlapping_pairs(UV, F, rel_tol, signed=signed)
    ok = np.flatnonzero(np.isfinite(UV[F]).all(axis=(1, 2)))
    i, j, a = overlapping_pairs(UV, F[ok], rel_tol)
    return ok[i], ok[j], a


def uv_areas(UV: np.ndarray, F: np.ndarray) -> np.ndarray:
    """``(m,) float64`` unsigned UV triangle areas (NaN where a UV is not finite)."""
    return np.abs(signed_areas_2d(UV, F))


def _total_uv_area(UV, F, areas: np.ndarray | None = None) -> float:
    s = uv_areas(UV, F) if areas is None else areas
    return float(s[np.isfinite(s)].sum())


def robust_union(geoms, extent):
    """``shapely.union_all(geoms)``; where GEOS's exact noding fails on near-degenerate input (a
    ``TopologyException``, seen on layouts of many stacked charts) the union is formed again with snap
    rounding on a grid of ``UNION_GRID_REL * extent``, which moves vertices by at most that much.
    ``extent``: a float, or a function giving it (called only then)."""
    import shapely
    from shapely.errors import GEOSException

    try:
        return shapely.union_all(geoms)
    except GEOSException:
        extent = extent() if callable(extent) else extent
        return shapely.union_all(geoms, grid_size=max(extent, 1e-300) * UNION_GRID_REL)


def _extent(UV: np.ndarray) -> float:
    ok = np.isfinite(UV).all(axis=1)
    return float(np.ptp(UV[ok], axis=0).max()) if ok.any() else 1.0


def overlap_pct(UV: np.ndarray, F: np.ndarray, pairs: Pairs | None = None, areas: np.ndarray | None = None) -> float:
    """% of the used UV area covered more than once (module docstring): the union of the
    pairwise intersections over the union of the triangles, x 100; in [0, 100].

    Triangles in no overlapping pair add their own area to the used area; only the others
    are united (shapely), so a layout without overlap costs nothing beyond the pair search.
    ``areas`` from :func:`uv_areas`, computed when not given.
    """
    import shapely

    areas = uv_areas(UV, F) if areas is None else areas
    finite = np.isfinite(areas)
    if not areas[finite].sum() > 0:
        return float("nan")
    i, j, a = uv_overlap_pairs(UV, F) if pairs is None else pairs
    keep = a > 0
    i, j = i[keep], j[keep]
    if len(i) == 0:
        return 0.0
    involved = np.unique(np.r_[i, j])
    tris = shapely.polygons(UV[F[involved]])
    ii, jj = np.searchsorted(involved, i), np.searchsorted(involved, j)  # positions in `involved`
    extent = lambda: _extent(UV)  # noqa: E731  (only where a union needs the retry)
    twice = float(robust_union(shapely.intersection(tris[ii], tris[jj]), extent).area)
    others = np.ones(len(F), dtype=bool)
    others[involved] = False
    used = float(areas[others & finite].sum()) + float(robust_union(tris, extent).area)
    return float(min(100.0, 100.0 * twice / used)) if used > 0 else float("nan")


def overlap_stacked_pct(UV: np.ndarray, F: np.ndarray, pairs: Pairs | None = None,
                        areas: np.ndarray | None = None) -> float:
    """Sum of pairwise UV intersection areas / total UV area x 100 (module docstring).

    ``pairs`` from :func:`uv_overlap_pairs`, ``areas`` from :func:`uv_areas`, computed when not given.
    """
    total = _total_uv_area(UV, F, areas)
    if not total > 0:
        return float("nan")
    i, j, a = uv_overlap_pairs(UV, F) if pairs is None else pairs
    return 100.0 * float(a.sum()) / total


def overlap_pct_within(UV: np.ndarray, F: np.ndarray, labels: np.ndarray, pairs: Pairs | None = None,
                       areas: np.ndarray | None = None) -> float:
    """As :func:`overlap_pct`, counting only pairs of faces in the same island (``labels : (m,)``)."""
    total = _total_uv_area(UV, F, areas)
    if not total > 0:
        return float("nan")
    i, j, a = uv_overlap_pairs(UV, F) if pairs is None else pairs
    labels = np.asarray(labels)
    return 100.0 * float(a[labels[i] == labels[j]].sum()) / total
