"""UV overlap: triangle pairs whose images share positive area.

Candidates are the pairs of triangles whose bounding boxes overlap (a numpy
uniform grid over the boxes).  Pairs that share a UV edge or a UV vertex (by
index in ``F``) are decided by a cheap exact orientation test where it is
conclusive; the rest go through a vectorised separating-axis test that
discards pairs that only touch, and shapely's exact clipping measures the few
pairs left.

Touching triangles (a shared edge or vertex) intersect in zero area and never
count; ``rel_tol`` sets the share of the smaller triangle's area above which an
intersection is an overlap, so float noise along shared edges is ignored.
"""
from __future__ import annotations

import numpy as np
import shapely

from .geometry import signed_areas_2d

#: candidate pairs tested per batch (bounds the memory)
_CHUNK = 1 << 20
#: grid cell side, in median triangle box sides
_CELL = 2.0
#: relative margin of the shared-edge / shared-vertex orientation tests; far
#: below the separating-axis tolerance (1e-9), so a pair they discard is one the
#: separating-axis test would discard as well
_TOPO_EPS = 1e-12


def triangle_polygons(UV: np.ndarray, F: np.ndarray) -> np.ndarray:
    """``(m,)`` shapely polygons of the UV triangles."""
    return shapely.polygons(UV[F])


def separated(A: np.ndarray, B: np.ndarray, rel_tol: float = 1e-9) -> np.ndarray:
    """``(k,) bool``: triangle pairs ``A, B (k, 3, 2)`` whose interiors are disjoint.

    Separating-axis test over the six edge normals; a gap of ``-rel_tol`` times
    the pair's size still counts as separated, so triangles that only touch are.
    """
    A = np.asarray(A, dtype=np.float64)
    B = np.asarray(B, dtype=np.float64)
    NA, loA, hiA, extA = _sat_data(A)
    NB, loB, hiB, extB = _sat_data(B)
    tol = rel_tol * np.maximum(extA, extB)
    return _sat(A, NA, loA, hiA, B, NB, loB, hiB, tol)


def _sat_data(T: np.ndarray):
    """Per triangle ``T (m, 3, 2)``: unit edge normals ``(m, 3, 2)``, the triangle's own
    projection range on them ``lo, hi (m, 3)``, and its size (largest box side) ``(m,)``."""
    d = np.roll(T, -1, axis=1) - T  # edge e: vertex e -> e + 1
    N = np.empty_like(d)
    N[..., 0] = -d[..., 1]
    N[..., 1] = d[..., 0]
    N /= np.maximum(np.sqrt(N[..., 0] ** 2 + N[..., 1] ** 2), 1e-300)[..., None]
    P = _project(T, N)
    ext = np.maximum(np.ptp(T[..., 0], axis=1), np.ptp(T[..., 1], axis=1))
    return N, P.min(axis=2), P.max(axis=2), ext


def _project(T: np.ndarray, N: np.ndarray) -> np.ndarray:
    """``(k, 3 normals, 3 vertices)``: the vertices of ``T (k, 3, 2)`` projected on ``N (k, 3, 2)``."""
    return T[:, None, :, 0] * N[:, :, None, 0] + T[:, None, :, 1] * N[:, :, None, 1]


def _sat(A, NA, loA, hiA, B, NB, loB, hiB, tol) -> np.ndarray:
    t = tol[:, None]
    Q = _project(B, NA)  # B on A's normals
    sep = ((hiA <= Q.min(axis=2) + t) | (Q.max(axis=2) <= loA + t)).any(axis=1)
    Q = _project(A, NB)  # A on B's normals
    sep |= ((hiB <= Q.min(axis=2) + t) | (Q.max(axis=2) <= loB + t)).any(axis=1)
    return sep


def _cross(p, q):
    return p[:, 0] * q[:, 1] - p[:, 1] * q[:, 0]


def _norm(p):
    return np.sqrt(p[:, 0] ** 2 + p[:, 1] ** 2)


def _topology_disjoint(T, FL, sign, a, b) -> np.ndarray:
    """``(k,) bool``: pairs ``a, b`` sharing a UV edge or vertex (by index) whose interiors
    are certainly disjoint (or overlap by far less than the separating-axis tolerance).

    A shared edge: the third vertices lie strictly on opposite sides of the edge's line.
    A shared vertex ``p``: the two triangles' wedges at ``p`` are separated by the line
    of one of the four edges through ``p``.  Pairs not decided here return False.
    """
    FA, FB = FL[a], FL[b]
    eq = [[FA[:, k] == FB[:, l] for l in range(3)] for k in range(3)]
    mA = [eq[k][0] | eq[k][1] | eq[k][2] for k in range(3)]
    mB = [eq[0][l] | eq[1][l] | eq[2][l] for l in range(3)]
    ns = mA[0].view(np.int8) + mA[1].view(np.int8) + mA[2].view(np.int8)
    # the shared vertex (one shared) or the sum of the shared ones' positions (two shared)
    kA = mA[1].view(np.int8) + 2 * mA[2].view(np.int8)
    kB = mB[1].view(np.int8) + 2 * mB[2].view(np.int8)
    out = np.zeros(len(a), dtype=bool)

    e = np.flatnonzero(ns == 2)  # shared edge
    if len(e):
        ea, eb, n = a[e], b[e], np.arange(len(e))
        ka = 3 - kA[e]  # A's third vertex
        kb = 3 - kB[e]
        TA = T[ea]
        u = TA[n, (ka + 1) % 3]
        uv = TA[n, (ka + 2) % 3] - u
        uw = T[eb, kb] - u
        # (A3, u, v) is A's own vertex order, so A3 lies on the side sign(A) of u -> v
        c = sign[ea] * _cross(uv, uw)
        out[e] = c <= _TOPO_EPS * _norm(uv) * _norm(uw)

    s = np.flatnonzero(ns == 1)  # shared vertex
    if len(s):
        sa, sb, n = a[s], b[s], np.arange(len(s))
        ka, kb = kA[s].astype(np.intp), kB[s].astype(np.intp)
        TA, TB = T[sa], T[sb]
        p = TA[n, ka]
        # the other two vertices of each, counter-clockwise around p
        oA = np.where(sign[sa] < 0, 2, 1)
        oB = np.where(sign[sb] < 0, 2, 1)
        a1 = TA[n, (ka + oA) % 3] - p
        a2 = TA[n, (ka + 3 - oA) % 3] - p
        b1 = TB[n, (kb + oB) % 3] - p
        b2 = TB[n, (kb + 3 - oB) % 3] - p
        la1, la2, lb1, lb2 = _norm(a1), _norm(a2), _norm(b1), _norm(b2)
        c11, m11 = _cross(a1, b1), _TOPO_EPS * la1 * lb1
        c12, m12 = _cross(a1, b2), _TOPO_EPS * la1 * lb2
        c21, m21 = _cross(a2, b1), _TOPO_EPS * la2 * lb1
        c22, m22 = _cross(a2, b2), _TOPO_EPS * la2 * lb2
        out[s] = (((c11 <= m11) & (c12 <= m12))        # B right of the ray p -> a1, A left of it
                  | ((c21 >= -m21) & (c22 >= -m22))    # B left of p -> a2, A right of it
                  | ((c11 >= -m11) & (c21 >= -m21))    # A right of p -> b1, B left of it
                  | ((c12 <= m12) & (c22 <= m22)))     # A left of p -> b2, B right of it
    return out


def _grid_entries(lo: np.ndarray, hi: np.ndarray):
    """Entries ``(triangle, cell x, cell y)`` of a uniform grid over the boxes ``lo, hi (m, 2)``,
    and the low corner cell ``(m, 2)`` of each box."""
    m = len(lo)
    origin = lo.min(axis=0)
    span = float((hi.max(axis=0) - origin).max())
    ext = (hi - lo).max(axis=1)
    h = _CELL * float(np.median(ext))
    if not h > 0:
        h = span if span > 0 else 1.0
    h = max(h, span * 2.0 ** -30)  # cell coordinates stay small integers
    while True:
        c0 = np.floor((lo - origin) / h).astype(np.int64)
        c1 = np.floor((hi - origin) / h).astype(np.int64)
        nxy = c1 - c0 + 1
        cnt = nxy[:, 0] * nxy[:, 1]
        if cnt.sum() <= 16 * m + 1024:
            break
        h *= 2.0
    tri = np.repeat(np.arange(m), cnt)
    local = np.arange(len(tri)) - np.repeat(np.cumsum(cnt) - cnt, cnt)
    ny = nxy[tri, 1]
    cx = c0[tri, 0] + local // ny
    cy = c0[tri, 1] + local % ny
    return c0, tri, cx, cy


def _candidate_chunks(lo: np.ndarray, hi: np.ndarray):
    """Yield ``(a, b)``, ``a < b``: every pair whose boxes overlap with positive area, once each."""
    c0, tri, cx, cy = _grid_entries(lo, hi)
    NY = int(cy.max()) + 1
    key = cx * NY + cy
    order = np.argsort(key, kind="stable")  # stable: triangle ids ascend inside a cell
    tri, key = tri[order], key[order]
    # a pair is reported only in the cell holding the low corner of the boxes' intersection:
    # that is the cell where (in x, and in y) one of the two boxes starts
    code = ((c0[tri, 0] == cx[order]).view(np.uint8) | ((c0[tri, 1] == cy[order]).view(np.uint8) << 1))
    E = len(tri)
    start = np.flatnonzero(np.r_[True, key[1:] != key[:-1]])
    end = np.r_[start[1:], E]
    follow = np.repeat(end, end - start) - np.arange(E) - 1  # later entries of the same cell
    x0, y0, x1, y1 = (np.ascontiguousarray(c) for c in (lo[tri, 0], lo[tri, 1], hi[tri, 0], hi[tri, 1]))
    idx = np.flatnonzero(follow > 0)
    buf_a, buf_b, size = [], [], 0
    d = 1
    while len(idx):
        P, Q = idx, idx + d
        k = (code[P] | code[Q]) == 3
        k &= (x0[P] < x1[Q]) & (x0[Q] < x1[P]) & (y0[P] < y1[Q]) & (y0[Q] < y1[P])
        if k.any():
            buf_a.append(tri[P[k]])
            buf_b.append(tri[Q[k]])
            size += len(buf_a[-1])
            if size >= _CHUNK:
                yield np.concatenate(buf_a), np.concatenate(buf_b)
                buf_a, buf_b, size = [], [], 0
        d += 1
        idx = idx[follow[idx] >= d]
    if size:
        yield np.concatenate(buf_a), np.concatenate(buf_b)


def overlapping_pairs(UV: np.ndarray, F: np.ndarray, rel_tol: float = 1e-6,
                      group: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Pairs ``(i, j)``, ``i < j``, of UV triangles overlapping with positive area, and the areas.

    With ``group : (m,) int`` only pairs from different groups are returned
    (overlap between islands); without it, every pair (overlap inside a chart).
    Degenerate triangles (zero UV area) take part in no pair, nor do triangles
    with non-finite UVs.  Pairs come sorted by ``(i, j)``.
    """
    UV = np.asarray(UV, dtype=np.float64)
    F = np.asarray(F, dtype=np.int64).reshape(-1, 3)
    signed = signed_areas_2d(UV, F)
    area = np.abs(signed)
    live = np.flatnonzero((area > 0) & np.isfinite(area))
    empty = np.zeros(0, dtype=np.int64)
    if len(live) < 2:
        return empty, empty, np.zeros(0)
    FL = F[live]
    T = UV[FL]
    if not np.isfinite(T).all():
        ok = np.isfinite(T).all(axis=(1, 2))
        live, FL, T = live[ok], FL[ok], T[ok]
        if len(live) < 2:
            return empty, empty, np.zeros(0)
    sign = np.sign(signed[live])
    g = None if group is None else np.asarray(group)[live]
    N, lo_s, hi_s, ext = _sat_data(T)
    lo, hi = T.min(axis=1), T.max(axis=1)

    keep_a, keep_b = [], []
    for a, b in _candidate_chunks(lo, hi):
        if g is not None:
            k = g[a] != g[b]
            a, b = a[k], b[k]
        if len(a) == 0:
            continue
        k = ~_topology_disjoint(T, FL, sign, a, b)
        a, b = a[k], b[k]
        if len(a) == 0:
            continue
        tol = 1e-9 * np.maximum(ext[a], ext[b])
        k = ~_sat(T[a], N[a], lo_s[a], hi_s[a], T[b], N[b], lo_s[b], hi_s[b], tol)
        keep_a.append(a[k])
        keep_b.append(b[k])
    if not keep_a:
        return empty, empty, np.zeros(0)
    a, b = np.concatenate(keep_a), np.concatenate(keep_b)
    if len(a) == 0:
        return empty, empty, np.zeros(0)
    o = np.lexsort((b, a))
    a, b = a[o], b[o]
    used, inv = np.unique(np.concatenate([a, b]), return_inverse=True)
    polys = shapely.polygons(T[used])
    inter = shapely.area(shapely.intersection(polys[inv[:len(a)]], polys[inv[len(a):]]))
    i, j = live[a], live[b]
    hit = inter > rel_tol * np.minimum(area[i], area[j])
    return i[hit], j[hit], inter[hit]


def overlap_area(UV: np.ndarray, F: np.ndarray, rel_tol: float = 1e-6) -> float:
    """Total pairwise overlap area inside one chart (0 for an injective layout)."""
    return float(overlapping_pairs(UV, F, rel_tol)[2].sum())
