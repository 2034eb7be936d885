"""Proxies for the paper's "artist-level" score: how tidy each chart's outline is.

The paper's "Artist-Level" is a human rating; these are geometric proxies, not
that score.  Both are computed per chart from its minimum-area bounding
rectangle (shapely ``oriented_envelope``: rotating calipers on the convex hull,
minimum *area* since GEOS 3.12) and averaged over charts weighted by chart UV
area ``sum_f |A_uv,f|``.  Charts with zero UV area or degenerate hulls do not
count; NaN when no chart counts.

* ``rectangularity``: chart UV area / rectangle area, at most 1 (a square 1, a
  right triangle 0.5; a chart that overlaps itself is clipped at 1);
* ``boundary_axis_alignment``: rotate the chart so its rectangle is
  axis-aligned; the UV-length share of its boundary edges within
  ``AXIS_TOL_DEG`` of the u or v axis.
"""
from __future__ import annotations

import numpy as np

from ..geometry import corner_signed_areas_2d
from .definitions import AXIS_TOL_DEG
from .seams import corner_uv_ids, halfedge_keys, uv_boundary


def _finite(corner_uv: np.ndarray) -> np.ndarray:
    return np.isfinite(corner_uv).all(axis=(1, 2))


def chart_rectangles(corner_uv: np.ndarray, labels: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per chart ``c`` (labels ``0..C-1``): ``(angle (C,), rect_area (C,), uv_area (C,))``.

    ``corner_uv : (m, 3, 2)``, ``labels : (m,) int``.  ``angle`` (radians) is the
    direction of one side of the chart's minimum-area bounding rectangle
    (defined modulo pi/2); ``rect_area`` is that rectangle's area (0 for
    collinear or single-point charts); ``uv_area`` the sum of unsigned UV face
    areas.  Faces with non-finite UVs are left out.
    """
    import shapely

    labels = np.asarray(labels, dtype=np.int64)
    C = int(labels.max()) + 1 if len(labels) else 0
    angle, rect, uv_area = np.zeros(C), np.zeros(C), np.zeros(C)
    ok = _finite(corner_uv)
    if not ok.any():
        return angle, rect, uv_area
    T, lab = corner_uv[ok], labels[ok]
    uv_area = np.bincount(lab, np.abs(corner_signed_areas_2d(T)), minlength=C)
    # each chart's distinct UV points, sorted by chart (shapely wants grouped indices)
    uvid = corner_uv_ids(T).reshape(-1)
    k = int(uvid.max()) + 1
    key = np.unique(np.repeat(lab, 3) * k + uvid)
    chart = key // k
    first = np.unique(uvid, return_index=True)[1]
    pts = T.reshape(-1, 2)[first[key % k]]
    present, group = np.unique(chart, return_inverse=True)
    env = shapely.oriented_envelope(shapely.multipoints(pts, indices=group))
    rect[present] = shapely.area(env)
    coords, idx = shapely.get_coordinates(env, return_index=True)
    geom, start, count = np.unique(idx, return_index=True, return_counts=True)
    d = np.zeros((len(geom), 2))
    two = count >= 2
    d[two] = coords[start[two] + 1] - coords[start[two]]
    angle[present[geom]] = np.arctan2(d[:, 1], d[:, 0])
    return angle, rect, uv_area


def _chart_mean(value: np.ndarray, weight: np.ndarray, mask: np.ndarray) -> float:
    w = np.where(mask, weight, 0.0)
    return float(np.where(mask, value, 0.0) @ w / w.sum()) if w.sum() > 0 else float("nan")


def rectangularity(corner_uv: np.ndarray, labels: np.ndarray, rects: tuple | None = None) -> float:
    """UV-area-weighted mean over charts of ``min(1, chart UV area / min-area rectangle area)``.

    ``rects`` from :func:`chart_rectangles`, computed when not given.
    """
    _, rect, uv_area = chart_rectangles(corner_uv, labels) if rects is None else rects
    live = (rect > 0) & (uv_area > 0)
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.minimum(uv_area / rect, 1.0)
    return _chart_mean(ratio, uv_area, live)


def boundary_axis_alignment(pos_id: np.ndarray, corner_uv: np.ndarray, labels: np.ndarray, *,
                            keys: tuple | None = None, rects: tuple | None = None,
                            tol_deg: float = AXIS_TOL_DEG) -> float:
    """UV-area-weighted mean over charts of the aligned share of UV boundary length.

    ``pos_id : (m, 3) int`` welded vertex ids (boundary edges are found as in
    :mod:`.seams`), ``corner_uv : (m, 3, 2)``, ``labels : (m,) int``.  A boundary
    edge of direction ``phi`` in a chart whose rectangle has direction ``theta``
    is aligned when ``(phi - theta) mod 90 deg`` is within ``tol_deg`` of 0 or 90.
    ``keys`` from :func:`.seams.halfedge_keys`, ``rects`` from
    :func:`chart_rectangles`, computed when not given.
    """
    labels = np.asarray(labels, dtype=np.int64)
    ok = _finite(corner_uv)
    if not ok.any():
        return float("nan")
    cuv = np.where(ok[:, None, None], corner_uv, 0.0)
    angle, rect, uv_area = chart_rectangles(corner_uv, labels) if rects is None else rects
    _, edgeuv = halfedge_keys(pos_id, cuv) if keys is None else keys
    boundary = uv_boundary(edgeuv) & np.repeat(ok, 3)
    d = (cuv[:, [1, 2, 0]] - cuv).reshape(-1, 2)
    length = np.hypot(d[:, 0], d[:, 1])
    chart = np.repeat(labels, 3)
    half = np.pi / 2
    delta = np.mod(np.arctan2(d[:, 1], d[:, 0]) - angle[chart], half)
    aligned = np.minimum(delta, half - delta) <= np.deg2rad(tol_deg)
    C = len(angle)
    total = np.bincount(chart, np.where(boundary, length, 0.0), minlength=C)
    good = np.bincount(chart, np.where(boundary & aligned, length, 0.0), minlength=C)
    live = (total > 0) & (rect > 0) & (uv_area > 0)
    with np.errstate(divide="ignore", invalid="ignore"):
        share = good / total
    return _chart_mean(share, uv_area, live)
