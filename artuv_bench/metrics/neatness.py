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

from ..geometry import corner_signed_areas_2d, rows_all
from .definitions import AXIS_TOL_DEG
from .seams import corner_uv_ids, first_index, halfedge_keys, uv_boundary


def _finite(corner_uv: np.ndarray) -> np.ndarray:
    return rows_all(np.isfinite(corner_uv))


def chart_rectangles(corner_uv: np.ndarray, labels: np.ndarray, uvid: np.ndarray | None = None,
                     areas: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per chart ``c`` (labels ``0..C-1``): ``(angle (C,), rect_area (C,), uv_area (C,))``.

    ``corner_uv : (m, 3, 2)``, ``labels : (m,) int``.  ``angle`` (radians) is the
    direction of one side of the chart's minimum-area bounding rectangle
    (defined modulo pi/2); ``rect_area`` is that rectangle's area (0 for
    collinear or single-point charts); ``uv_area`` the sum of unsigned UV face
    areas.  Faces with non-finite UVs are left out.  ``uvid``: :func:`.seams.corner_uv_ids`
    of ``corner_uv`` when the caller has it (all corners finite); ``areas``: the faces' unsigned UV
    areas, ``abs(signed_areas_2d(UV, FUV))`` of the same corners, when the caller has them (the same bits
    as :func:`corner_signed_areas_2d`'s).
    """
    import shapely

    labels = np.asarray(labels, dtype=np.int64)
    C = int(labels.max()) + 1 if len(labels) else 0
    angle, rect, uv_area = np.zeros(C), np.zeros(C), np.zeros(C)
    ok = _finite(corner_uv)
    if not ok.any():
        return angle, rect, uv_area
    T, lab = corner_uv[ok], labels[ok]
    face_area = np.abs(corner_signed_areas_2d(T)) if areas is None else np.asarray(areas)[ok]
    uv_area = np.bincount(lab, face_area, minlength=C)
    # each chart's distinct UV points, sorted by chart (shapely wants grouped indices)
    uvid = (corner_uv_ids(T) if uvid is None or not ok.all() else uvid).reshape(-1)
    k = int(uvid.max()) + 1
    first = first_index(uvid, k)
    lab3 = np.repeat(lab, 3)
    dense = bool((first < len(uvid)).all())  # every id 0..k-1 used
    own = lab3[first] if dense else None  # the chart of each UV point's first corner
    if dense and (lab3 == own[uvid]).all():  # each UV point in one chart: its key once
        key = np.sort(own * k + np.arange(k))
    else:
        key = np.unique(lab3 * k + uvid)
    chart = key // k
    pts = T.reshape(-1, 2)[first[key % k]]
    present, group = _runs(chart)
    keep = _hull_candidates(pts, group, len(present))  # the rectangle depends on the hull only
    env = shapely.oriented_envelope(_multipoints(pts[keep], group[keep], len(present)))
    rect[present] = shapely.area(env)
    coords, idx = shapely.get_coordinates(env, return_index=True)
    geom, start = _runs(idx)[0], np.flatnonzero(np.r_[True, idx[1:] != idx[:-1]])
    count = np.diff(np.r_[start, len(idx)])
    d = np.zeros((len(geom), 2))
    two = count >= 2
    d[two] = coords[start[two] + 1] - coords[start[two]]
    angle[present[geom]] = np.arctan2(d[:, 1], d[:, 0])
    return angle, rect, uv_area


def _runs(sorted_ids: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``np.unique(sorted_ids, return_inverse=True)`` of a sorted array, without the sort."""
    new = np.empty(len(sorted_ids), dtype=bool)
    new[:1] = True
    new[1:] = sorted_ids[1:] != sorted_ids[:-1]
    return sorted_ids[new], np.cumsum(new) - 1


def _multipoints(pts: np.ndarray, group: np.ndarray, n: int):
    """``shapely.multipoints(pts, indices=group)`` for ``group`` sorted, ``0..n-1`` all present (the same
    geometries), built from well-known binary: no shapely point object per point."""
    import shapely

    rec = np.empty(len(pts), dtype=[("order", "u1"), ("type", "<u4"), ("x", "<f8"), ("y", "<f8")])
    rec["order"], rec["type"], rec["x"], rec["y"] = 1, 1, pts[:, 0], pts[:, 1]  # little-endian points
    body = rec.tobytes()
    count = np.bincount(group, minlength=n)
    head = np.empty(n, dtype=[("order", "u1"), ("type", "<u4"), ("n", "<u4")])
    head["order"], head["type"], head["n"] = 1, 4, count  # little-endian multipoints of `count` points
    hb, size = head.tobytes(), rec.itemsize
    ends = (np.cumsum(count) * size).tolist()
    starts = [0] + ends[:-1]
    wkb = np.empty(n, dtype=object)
    wkb[:] = [hb[9 * g: 9 * g + 9] + body[s: e] for g, (s, e) in enumerate(zip(starts, ends))]
    return shapely.from_wkb(wkb)


#: relative margin of :func:`_hull_candidates`: a point closer than this (times the chart's squared
#: extent) to the inner quadrilateral's boundary is kept, so float rounding never drops a hull vertex
_HULL_MARGIN = 1e-9


def _hull_candidates(pts: np.ndarray, group: np.ndarray, n: int) -> np.ndarray:
    """``(p,) bool``: the points of ``pts : (p, 2)`` (grouped by ``group : (p,)`` sorted, ``0..n-1``) that may lie
    on their group's convex hull: all but those strictly inside the octagon of the group's extreme points
    in x, y, x + y and x - y (Akl-Toussaint), which lies inside the hull.  Dropping them changes no hull.
    Compiled (:mod:`.neatness_kernel`, the same mask) when numba is there and every point is finite."""
    from ..geometry.jit import kernel

    x, y = pts[:, 0], pts[:, 1]
    compiled = kernel("artuv_bench.metrics.neatness_kernel", "hull_candidates")
    if compiled is not None and len(pts) and np.isfinite(pts).all():
        start = np.flatnonzero(np.r_[True, group[1:] != group[:-1]])
        return compiled(np.ascontiguousarray(x, dtype=np.float64), np.ascontiguousarray(y, dtype=np.float64),
                        start, _HULL_MARGIN)
    start = np.flatnonzero(np.r_[True, group[1:] != group[:-1]])

    def extreme(v, reduce):
        best = reduce.reduceat(v, start)
        idx = np.flatnonzero(v == best[group])  # sorted, so each group's first is where the group changes
        g = group[idx]
        return pts[idx[np.r_[True, g[1:] != g[:-1]]]]

    s, d = x + y, x - y
    # counter-clockwise (the directions each point is extreme in turn by 45 degrees): left, bottom-left,
    # bottom, bottom-right, right, top-right, top, top-left
    octagon = [extreme(x, np.minimum), extreme(s, np.minimum), extreme(y, np.minimum), extreme(d, np.maximum),
               extreme(x, np.maximum), extreme(s, np.maximum), extreme(y, np.maximum), extreme(d, np.minimum)]
    span = np.maximum(np.maximum.reduceat(x, start) - np.minimum.reduceat(x, start),
                      np.maximum.reduceat(y, start) - np.minimum.reduceat(y, start))
    tol = (_HULL_MARGIN * span * span)[group]
    inside = np.ones(len(pts), dtype=bool)
    sides = np.zeros(len(pts), dtype=np.int8)
    for a, b in zip(octagon, octagon[1:] + octagon[:1]):
        A, B = a[group], b[group]
        same = (A[:, 0] == B[:, 0]) & (A[:, 1] == B[:, 1])  # two extremes at one point: no side there
        inside &= same | ((B[:, 0] - A[:, 0]) * (y - A[:, 1]) - (B[:, 1] - A[:, 1]) * (x - A[:, 0]) > tol)
        sides += ~same
    return ~(inside & (sides > 0))  # a group whose extremes are all one point has no inside


def _chart_mean(value: np.ndarray, weight: np.ndarray, mask: np.ndarray) -> float:
    w = np.where(mask, weight, 0.0)
    # pairwise sums, not a BLAS dot (distortion._wmean)
    return float((np.where(mask, value, 0.0) * w).sum() / w.sum()) if w.sum() > 0 else float("nan")


def rectangularity(corner_uv: np.ndarray, labels: np.ndarray, rects: tuple | None = None) -> float:
    """UV-area-weighted mean over charts of ``min(1, chart UV area / min-area rectangle area)``.

    ``rects`` from :func:`chart_rectangles`, computed when not given.
    """
    _, rect, uv_area = chart_rectangles(corner_uv, labels) if rects is None else rects
    live = (rect > 0) & (uv_area > 0)
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.minimum(uv_area / rect, 1.0)
    return _chart_mean(ratio, uv_area, live)


def boundary_edges(pos_id: np.ndarray, corner_uv: np.ndarray, labels: np.ndarray, *,
                   keys: tuple | None = None) -> tuple[np.ndarray, ...]:
    """The UV boundary half-edges of every chart, what :func:`boundary_axis_alignment` measures
    whatever the reference directions: ``(chart (b,) int64, phi (b,), length (b,))`` of each
    boundary half-edge in half-edge order (``3 f + e`` being edge ``e`` of face ``f``; ``phi``: its
    UV direction in radians).  Arguments as :func:`boundary_axis_alignment`'s.
    """
    labels = np.asarray(labels, dtype=np.int64)
    ok = _finite(corner_uv)
    all_ok = corner_uv.dtype == np.float64 and ok.all()
    cuv = corner_uv if all_ok else np.where(ok[:, None, None], corner_uv, 0.0)  # (the same values)
    _, edgeuv = halfedge_keys(pos_id, cuv) if keys is None else keys
    h = np.flatnonzero(uv_boundary(edgeuv) & np.repeat(ok, 3))
    f, e = h // 3, h % 3
    d = cuv[f, (e + 1) % 3] - cuv[f, e]
    return labels[f], np.arctan2(d[:, 1], d[:, 0]), np.hypot(d[:, 0], d[:, 1])


def boundary_axis_alignment(pos_id: np.ndarray, corner_uv: np.ndarray, labels: np.ndarray, *,
                            keys: tuple | None = None, rects: tuple | None = None,
                            tol_deg: float = AXIS_TOL_DEG, edges: tuple | None = None) -> float:
    """UV-area-weighted mean over charts of the aligned share of UV boundary length.

    ``pos_id : (m, 3) int`` welded vertex ids (boundary edges are found as in
    :mod:`.seams`), ``corner_uv : (m, 3, 2)``, ``labels : (m,) int``.  A boundary
    edge of direction ``phi`` in a chart whose rectangle has direction ``theta``
    is aligned when ``(phi - theta) mod 90 deg`` is within ``tol_deg`` of 0 or 90.
    ``keys`` from :func:`.seams.halfedge_keys`, ``rects`` from
    :func:`chart_rectangles`, ``edges`` from :func:`boundary_edges`, computed when not given.
    """
    ok = _finite(corner_uv)
    if not ok.any():
        return float("nan")
    angle, rect, uv_area = chart_rectangles(corner_uv, labels) if rects is None else rects
    chart, phi, length = boundary_edges(pos_id, corner_uv, labels, keys=keys) if edges is None else edges
    half = np.pi / 2
    delta = np.mod(phi - angle[chart], half)
    aligned = np.minimum(delta, half - delta) <= np.deg2rad(tol_deg)
    C = len(angle)
    # per chart, the sums over its boundary half-edges in half-edge order (the other half-edges would add 0.0)
    total = np.bincount(chart, length, minlength=C)
    good = np.bincount(chart, np.where(aligned, length, 0.0), minlength=C)
    live = (total > 0) & (rect > 0) & (uv_area > 0)
    with np.errstate(divide="ignore", invalid="ignore"):
        share = good / total
    return _chart_mean(share, uv_area, live)
