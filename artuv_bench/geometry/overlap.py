"""UV overlap: triangle pairs whose images share positive area.

Candidates are the pairs of triangles whose bounding boxes overlap (a numpy
uniform grid over the boxes with a sweep along x inside each cell; every pair's
boxes tested directly when there are few triangles).  Without groups, a compiled
sweep (:mod:`.overlap_kernel`, numba) finds the candidates and makes the two
tests below in one pass, with the same decisions.  Pairs that share a UV edge
or a UV vertex (an index in ``F``) are mostly decided by an orientation test
around the shared edge or vertex; the rest go through a vectorised
separating-axis test that discards pairs that only touch, and shapely's exact
clipping measures the few pairs left.

Every test but the shared-index one is a function of the two triangles' corner
coordinates alone, so triangles with bitwise-equal corners (stacked copies of an
island on a tiling texture: millions of pairs in some artist files) form one
class, and each distinct pair of classes goes through the separating-axis test
and shapely once; its answer is the one each of its pairs would get.  When most
triangles are copies, the candidates are found among the classes and expanded
to their members.  Neither changes a result: the same pairs, the same areas.

Touching triangles (a shared edge or vertex) intersect in zero area and never
count; ``rel_tol`` sets the share of the smaller triangle's area above which an
intersection is an overlap, so float noise along shared edges is ignored.
"""
from __future__ import annotations

import itertools

import numpy as np
import shapely

from . import OVERLAP_REL_TOL, SAT_REL_TOL, rows_all, signed_areas_2d
from . import TOPO_EPS as _TOPO_EPS
#: candidate pairs per batch through the exact tests (bounds the memory)
_BATCH = 1 << 20
#: grid cell sides, in median triangle box sides (x is swept inside a cell, so cells are wide)
_CELL_X, _CELL_Y = 16.0, 2.0
#: at most this many grid entries per triangle on average (else the cells grow)
_MAX_ENTRIES = 8
#: the sweep's last entries (at most this many, or a 32nd of all) are paired with the rest of their cells in one go
#: (a negative value: never)
_SWEEP_TAIL = 512


def triangle_polygons(UV: np.ndarray, F: np.ndarray) -> np.ndarray:
    """``(m,)`` shapely polygons of the UV triangles."""
    return shapely.polygons(UV[F])


# ---------------------------------------------------------------- separating axes

def _sat_data(X: np.ndarray, Y: np.ndarray) -> np.ndarray:
    """``(m, 19)`` per triangle, from vertex coordinates ``X, Y (m, 3)``: the vertices
    ``x0 y0 x1 y1 x2 y2``, the unit edge normals ``n0 n1 n2`` (edge e: vertex e -> e+1),
    the triangle's own projection range on them ``lo0..2, hi0..2``, and its size
    (largest box side)."""
    m = len(X)
    D = np.empty((19, m))  # built as columns (what the tests read); returned as its (m, 19) transpose
    D[0:6:2], D[1:6:2] = X.T, Y.T
    for e in range(3):
        f = (e + 1) % 3
        nx, ny = -(Y[:, f] - Y[:, e]), X[:, f] - X[:, e]
        ln = np.maximum(np.sqrt(nx * nx + ny * ny), 1e-300)
        nx, ny = nx / ln, ny / ln
        D[6 + 2 * e], D[7 + 2 * e] = nx, ny
        q0, q1, q2 = (X[:, v] * nx + Y[:, v] * ny for v in range(3))
        D[12 + e] = np.minimum(np.minimum(q0, q1), q2)
        D[15 + e] = np.maximum(np.maximum(q0, q1), q2)
    ext_x = np.maximum(np.maximum(X[:, 0], X[:, 1]), X[:, 2]) - np.minimum(np.minimum(X[:, 0], X[:, 1]), X[:, 2])
    ext_y = np.maximum(np.maximum(Y[:, 0], Y[:, 1]), Y[:, 2]) - np.minimum(np.minimum(Y[:, 0], Y[:, 1]), Y[:, 2])
    D[18] = np.maximum(ext_x, ext_y)
    return D.T


def _sat_separated(DA: np.ndarray, DB: np.ndarray, rel_tol: float) -> np.ndarray:
    """``(k,) bool`` from the ``_sat_data`` rows of the two triangles of each pair."""
    k = np.arange(len(DA))
    return _sat_separated_at(np.ascontiguousarray(DA.T), k, np.ascontiguousarray(DB.T), k, rel_tol)


def _sat_separated_at(DA: np.ndarray, ia: np.ndarray, DB: np.ndarray, ib: np.ndarray, rel_tol: float) -> np.ndarray:
    """``(k,) bool``: :func:`_sat_separated` of the rows ``ia`` of ``DA`` and ``ib`` of ``DB``, both given as
    columns (``(19, n)``, the transpose of :func:`_sat_data`'s).

    The pairs are separated when any of the twelve tests (six edge normals, two sides) says so; each
    test is made only on the pairs no earlier test separated, with the same arithmetic for each pair
    as when every test is made on every pair, so the answer is the same.
    """
    tol = rel_tol * np.maximum(DA[18][ia], DB[18][ib])
    sep = np.zeros(len(ia), dtype=bool)
    left = np.arange(len(ia))  # the pairs not separated yet
    for S, iS, O, iO in ((DA, ia, DB, ib), (DB, ib, DA, ia)):  # O projected on S's normals
        for e in range(3):
            if not len(left):
                return sep
            s, o = iS[left], iO[left]
            nx, ny = S[6 + 2 * e][s], S[7 + 2 * e][s]
            q0, q1, q2 = (O[2 * v][o] * nx + O[2 * v + 1][o] * ny for v in range(3))
            t = tol[left]
            hit = S[15 + e][s] <= np.minimum(np.minimum(q0, q1), q2) + t
            hit |= np.maximum(np.maximum(q0, q1), q2) <= S[12 + e][s] + t
            sep[left[hit]] = True
            left = left[~hit]
    return sep


def separated(A: np.ndarray, B: np.ndarray, rel_tol: float = SAT_REL_TOL) -> np.ndarray:
    """``(k,) bool``: triangle pairs ``A, B (k, 3, 2)`` whose interiors are disjoint.

    Separating-axis test over the six edge normals; a gap of ``-rel_tol`` times
    the pair's size still counts as separated, so triangles that only touch are.
    """
    A = np.asarray(A, dtype=np.float64)
    B = np.asarray(B, dtype=np.float64)
    return _sat_separated(_sat_data(A[..., 0], A[..., 1]), _sat_data(B[..., 0], B[..., 1]), rel_tol)


# ---------------------------------------------------------------- shared edges and vertices

#: the corner tables of :func:`_topology_disjoint`, indexed by the shared-corner flags ``s0 + 2 s1`` (+ 4 when
#: counter-clockwise).  A shared edge: A's corners u, v (the edge, in A's order after A's unshared corner) and
#: B's unshared corner w.  A shared vertex: its corner p, then the corners after and before it,
#: counter-clockwise around p.
_EDGE_U = np.array([1, 2, 1, 0], dtype=np.int64)   # flags 2 (corner 0 unshared): u, v = 1, 2; 1: 2, 0; 3: 0, 1
_EDGE_V = (_EDGE_U + 1) % 3
_EDGE_W = np.array([0, 1, 0, 2], dtype=np.int64)   # B's first unshared corner
_APEX = np.array([2, 0, 1, 0], dtype=np.int64)
_WEDGE_1 = np.r_[(_APEX + 2) % 3, (_APEX + 1) % 3]  # clockwise (+0): the previous corner; counter-clockwise (+4): the next
_WEDGE_2 = np.r_[(_APEX + 1) % 3, (_APEX + 2) % 3]


def _topology_disjoint(UV: np.ndarray, FL: tuple, sign: np.ndarray,
                       a: np.ndarray, b: np.ndarray, XY: tuple | None = None) -> np.ndarray:
    """``(k,) bool``: pairs ``a, b`` of triangles ``FL = (F[:, 0], F[:, 1], F[:, 2])`` sharing a UV edge or vertex (by
    index) that do not overlap (beyond far less than the separating-axis tolerance).

    A shared edge: the third vertices lie on opposite sides of the edge's line.
    A shared vertex ``p``: the two wedges at ``p`` are separated by the line of one
    of the four edges through ``p`` (convex wedges with a common apex and disjoint
    interiors always are).  Other pairs, and those not decided, give False.
    ``sign``: the triangles' windings (+1 counter-clockwise, -1 clockwise).  ``XY``: the
    triangles' corner coordinates ``(X.ravel(), Y.ravel())`` with ``X[t, c] = UV[FL[c][t], 0]``
    (made from ``UV`` and ``FL`` when not given); a vertex's coordinates are read at its corner.
    """
    if XY is None:
        X = np.stack([UV[c, 0] for c in FL], axis=1).astype(np.float64, copy=False)
        Y = np.stack([UV[c, 1] for c in FL], axis=1).astype(np.float64, copy=False)
        XY = X.reshape(-1), Y.reshape(-1)
    Xf, Yf = XY
    A0, A1, A2 = (c[a] for c in FL)
    B0, B1, B2 = (c[b] for c in FL)
    e00, e01, e02 = A0 == B0, A0 == B1, A0 == B2
    e10, e11, e12 = A1 == B0, A1 == B1, A1 == B2
    e20, e21, e22 = A2 == B0, A2 == B1, A2 == B2
    mA0, mA1, mA2 = e00 | e01 | e02, e10 | e11 | e12, e20 | e21 | e22
    mB0, mB1 = e00 | e10 | e20, e01 | e11 | e21
    ns = mA0.view(np.int8) + mA1.view(np.int8) + mA2.view(np.int8)
    out = np.zeros(len(a), dtype=bool)

    e = np.flatnonzero(ns == 2)  # a shared edge u -> v (in A's order after A's third vertex)
    if len(e):
        ca = mA0[e].view(np.int8) + (mA1[e].view(np.int8) << 1)  # which of A's corners 0, 1 are shared
        ae, be = 3 * a[e], 3 * b[e]
        iu, iv = ae + _EDGE_U[ca], ae + _EDGE_V[ca]
        iw = be + _EDGE_W[mB0[e].view(np.int8) + (mB1[e].view(np.int8) << 1)]  # B's third vertex, a corner of B
        Ux, Uy = Xf[iu], Yf[iu]
        uvx, uvy = Xf[iv] - Ux, Yf[iv] - Uy
        uwx, uwy = Xf[iw] - Ux, Yf[iw] - Uy
        # A's third vertex lies on the side sign(A) of u -> v: B's must be on the other
        c = sign[a[e]] * (uvx * uwy - uvy * uwx)
        out[e] = c <= _TOPO_EPS * np.sqrt(uvx * uvx + uvy * uvy) * np.sqrt(uwx * uwx + uwy * uwy)

    s = np.flatnonzero(ns == 1)  # one shared vertex p
    if len(s):
        def wedge(M0, M1, sg, base):
            """The apex's corner and the two other corners, counter-clockwise around it."""
            code = M0.view(np.int8) + (M1.view(np.int8) << 1)
            turn = code + ((sg > 0).view(np.int8) << 2)
            return base + _APEX[code], base + _WEDGE_1[turn], base + _WEDGE_2[turn]

        sa, sb = a[s], b[s]
        ip, ia1, ia2 = wedge(mA0[s], mA1[s], sign[sa], 3 * sa)
        _, ib1, ib2 = wedge(mB0[s], mB1[s], sign[sb], 3 * sb)
        Px, Py = Xf[ip], Yf[ip]
        a1x, a1y, a2x, a2y = Xf[ia1] - Px, Yf[ia1] - Py, Xf[ia2] - Px, Yf[ia2] - Py
        b1x, b1y, b2x, b2y = Xf[ib1] - Px, Yf[ib1] - Py, Xf[ib2] - Px, Yf[ib2] - Py
        la1, la2 = np.sqrt(a1x * a1x + a1y * a1y), np.sqrt(a2x * a2x + a2y * a2y)
        lb1, lb2 = np.sqrt(b1x * b1x + b1y * b1y), np.sqrt(b2x * b2x + b2y * b2y)
        c11, m11 = a1x * b1y - a1y * b1x, _TOPO_EPS * la1 * lb1
        c12, m12 = a1x * b2y - a1y * b2x, _TOPO_EPS * la1 * lb2
        c21, m21 = a2x * b1y - a2y * b1x, _TOPO_EPS * la2 * lb1
        c22, m22 = a2x * b2y - a2y * b2x, _TOPO_EPS * la2 * lb2
        out[s] = (((c11 <= m11) & (c12 <= m12))        # B right of the ray p -> a1, A left of it
                  | ((c21 >= -m21) & (c22 >= -m22))    # B left of p -> a2, A right of it
                  | ((c11 >= -m11) & (c21 >= -m21))    # A right of p -> b1, B left of it
                  | ((c12 <= m12) & (c22 <= m22)))     # A left of p -> b2, B right of it
    return out


# ---------------------------------------------------------------- candidate pairs

def _box_pairs(x0: np.ndarray, y0: np.ndarray, x1: np.ndarray, y1: np.ndarray, group: np.ndarray | None = None):
    """Yield batches ``(a, b)``, ``a < b``, of all pairs of boxes ``[x0, x1] x [y0, y1]``
    (each of positive width and height) that overlap with positive area, each pair once;
    with ``group``, only the pairs of boxes of one group.

    A uniform grid of cells; inside a cell the boxes are sorted by ``x0`` and swept.
    A pair is reported only in the cell holding the low corner of the intersection
    of its boxes.  With groups, every group has its own cells.
    """
    m = len(x0)
    ox, oy = x0.min(), y0.min()
    span = max(x1.max() - ox, y1.max() - oy)
    med = float(np.median(np.maximum(x1 - x0, y1 - y0)))
    hx, hy = _CELL_X * med, _CELL_Y * med
    floor = max(span * 2.0 ** -30, 1e-300)  # cell coordinates stay small integers
    hx, hy = max(hx, floor), max(hy, floor)
    while True:
        cx0 = np.floor((x0 - ox) / hx).astype(np.int64)
        cy0 = np.floor((y0 - oy) / hy).astype(np.int64)
        nx = np.floor((x1 - ox) / hx).astype(np.int64) - cx0 + 1
        ny = np.floor((y1 - oy) / hy).astype(np.int64) - cy0 + 1
        if (nx * ny.astype(np.float64)).sum() <= _MAX_ENTRIES * m + 1024:  # float: no overflow
            break
        hx, hy = 2 * hx, 2 * hy
    perm = np.argsort(x0, kind="stable")  # entries in x0 order: a stable sort by cell keeps it
    c = (nx * ny)[perm]
    tri = np.repeat(perm, c)
    local = np.arange(len(tri)) - np.repeat(np.cumsum(c) - c, c)
    nyt = ny[tri]
    ex, ey = local // nyt, local % nyt  # cell offsets from the box's low corner cell
    key = (cx0[tri] + ex) * (int(cy0.max() + ny.max()) + 1) + (cy0[tri] + ey)
    order = np.argsort(key, kind="stable") if group is None else np.lexsort((key, group[tri]))
    tri, key = tri[order], key[order]
    # 1: the box starts in this cell in x, 2: in y; a pair's low corner cell is where
    # (in x, and in y) one of the two boxes starts
    code = (ex[order] == 0).view(np.uint8) | ((ey[order] == 0).view(np.uint8) << 1)
    E = len(tri)
    cut = key[1:] != key[:-1]
    if group is not None:
        gt = group[tri]
        cut |= gt[1:] != gt[:-1]
    start = np.flatnonzero(np.r_[True, cut])
    end = np.r_[start[1:], E]
    follow = np.repeat(end, end - start) - np.arange(E) - 1  # later entries of the same cell
    bx0, bx1, by0, by1 = x0[tri], x1[tri], y0[tri], y1[tri]
    P = np.flatnonzero(follow > 0)
    buf_a, buf_b, size, d = [], [], 0, 1
    few = max(_SWEEP_TAIL, E >> 5) if _SWEEP_TAIL >= 0 else -1  # -1: sweep to the end
    last = False
    while len(P):
        Q = P + d
        if len(P) <= few:  # the sweep's tail: the few entries left against all the rest of their cells at once
            rest = follow[P] - d + 1
            n_rest = int(rest.sum())
            if n_rest <= max(1 << 16, 4 * E):
                P = np.repeat(P, rest)
                Q = P + d + (np.arange(n_rest) - np.repeat(np.cumsum(rest) - rest, rest))
                last = True
        # sweep: Q starts at or right of P (in x0 order), so x-overlap is x0[Q] < x1[P];
        # once that fails it fails for every later Q of the cell
        live = bx0[Q] < bx1[P]
        P, Q = P[live], Q[live]
        k = ((code[P] | code[Q]) == 3) & (by0[P] < by1[Q]) & (by0[Q] < by1[P])
        if k.any():
            ta, tb = tri[P[k]], tri[Q[k]]
            buf_a.append(np.minimum(ta, tb))
            buf_b.append(np.maximum(ta, tb))
            size += len(ta)
            if size >= _BATCH:
                yield np.concatenate(buf_a), np.concatenate(buf_b)
                buf_a, buf_b, size = [], [], 0
        if last:
            break
        d += 1
        P = P[follow[P] >= d]
    if size:
        yield np.concatenate(buf_a), np.concatenate(buf_b)


# ---------------------------------------------------------------- classes of equal triangles

def _corner_classes(X: np.ndarray, Y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(cls (m,), rep (k,))``: triangles whose corners ``X, Y (m, 3)`` (float64, in
    ``F``'s order) are equal bit for bit share a class; ``rep[c]`` is one triangle of class ``c``."""
    m = len(X)
    C = np.ascontiguousarray(np.concatenate([X, Y], axis=1)).view(np.uint64)  # bits: -0.0 is not 0.0
    order = np.lexsort(C.T[::-1])
    S = C[order]
    new = np.ones(m, dtype=bool)
    new[1:] = (S[1:] != S[:-1]).any(axis=1)
    cls = np.empty(m, dtype=np.int64)
    cls[order] = np.cumsum(new) - 1
    return cls, order[new]


def _all_distinct(X: np.ndarray, Y: np.ndarray) -> bool:
    """Whether no two triangles of ``X, Y (m, 3)`` have bitwise-equal corners (in ``F``'s order), from a
    hash of the corner bits: distinct hashes are distinct corners; any equal hashes answer False (then
    :func:`_corner_classes` decides)."""
    C = np.ascontiguousarray(np.concatenate([X, Y], axis=1)).view(np.uint64)
    from .jit import kernel
    compiled = kernel("artuv_bench.geometry.overlap_kernel", "distinct_hashes")
    if compiled is not None:
        from numba.core.errors import NumbaError
        try:
            return bool(compiled(C))
        except NumbaError:  # where it cannot compile: the sort below (the same answer)
            pass
    h = C[:, 0].copy()
    for k in range(1, C.shape[1]):
        h ^= h >> np.uint64(29)
        h *= np.uint64(0xBF58476D1CE4E5B9)
        h += C[:, k]
    h ^= h >> np.uint64(31)
    h.sort()
    return not (h[1:] == h[:-1]).any()


def _classes(X: np.ndarray, Y: np.ndarray) -> tuple[np.ndarray | None, np.ndarray | None]:
    """:func:`_corner_classes`, or ``(None, None)`` when every triangle is its own class (nothing to share)."""
    if _all_distinct(X, Y):
        return None, None
    return _corner_classes(X, Y)


def _class_pairs(cls: np.ndarray, n_cls: int, a: np.ndarray, b: np.ndarray):
    """The distinct ordered class pairs of the triangle pairs ``a, b``: ``(ca, cb, inverse)``."""
    key = cls[a]
    key *= n_cls
    key += cls[b]
    if n_cls * n_cls <= max(len(key), 1 << 16):  # a table over all class pairs instead of a sort
        seen = np.zeros(n_cls * n_cls, dtype=bool)
        seen[key] = True
        uniq = np.flatnonzero(seen)
        slot = np.cumsum(seen) - 1
        inv = slot[key]
    else:
        uniq, inv = np.unique(key, return_inverse=True)
    return uniq // n_cls, uniq % n_cls, inv.reshape(-1)


def _products(oa: np.ndarray, la: np.ndarray, ob: np.ndarray, lb: np.ndarray):
    """Yield batches ``(seg, ia, ib)``: every ``(oa[s] + u, ob[s] + v)``, ``u < la[s]``, ``v < lb[s]``
    of the segments ``s``, about ``_BATCH`` at a time (a segment's rows are cut to fit)."""
    keep = (la > 0) & (lb > 0)
    seg = np.flatnonzero(keep)
    oa, la, ob, lb = oa[keep], la[keep], ob[keep], lb[keep]
    # cut the rows of segments larger than a batch: pieces of at most `rows` rows each
    rows = np.maximum(_BATCH // lb, 1)
    n_piece = -(-la // rows)
    if (n_piece > 1).any():
        piece = np.repeat(np.arange(len(la)), n_piece)
        first = np.arange(len(piece)) - np.repeat(np.cumsum(n_piece) - n_piece, n_piece)
        start = first * rows[piece]
        seg, ob, lb = seg[piece], ob[piece], lb[piece]
        oa, la = oa[piece] + start, np.minimum(la[piece] - start, rows[piece])
    size = la * lb
    end = np.cumsum(size)
    lo = 0
    while lo < len(size):
        base = end[lo] - size[lo]
        hi = max(int(np.searchsorted(end, base + _BATCH, "right")), lo + 1)
        s = size[lo:hi]
        k = np.repeat(np.arange(lo, hi), s)
        local = np.arange(int(s.sum())) - np.repeat(end[lo:hi] - s - base, s)
        yield seg[k], oa[k] + local // lb[k], ob[k] + local % lb[k]
        lo = hi


def _stacked_pairs(x0, y0, x1, y1, cls, rep, nd, sat_separated):
    """Yield batches ``(a, b)``, ``a < b``, of the triangle pairs (at least one of them needed,
    when ``nd`` is given) whose boxes overlap and that the separating-axis test does not separate,
    found among the classes of equal triangles and expanded to their members.

    The boxes and the separating-axis test are functions of the corners (the test is symmetric
    in its two triangles), so a pair of triangles passes both exactly when its pair of classes
    does; a triangle's pairs within its own class are those of the class with itself.
    """
    n_cls = len(rep)
    r = rep
    pa, pb = [], []
    own = np.arange(n_cls)  # a class with itself: equal boxes overlap
    for a, b in itertools.chain([(own, own)], _box_pairs(x0[r], y0[r], x1[r], y1[r])):
        k = ~sat_separated(rep[a], rep[b])
        pa.append(a[k])
        pb.append(b[k])
    pa, pb = np.concatenate(pa), np.concatenate(pb)
    # members by class, the needed ones first
    needed = np.ones(len(cls), dtype=bool) if nd is None else nd
    members = np.lexsort((~needed, cls))
    count = np.bincount(cls, minlength=n_cls)
    start = np.cumsum(count) - count
    n_need = np.bincount(cls, weights=needed, minlength=n_cls).astype(np.int64)
    same = pa == pb
    # the needed of one class x all of the other, and (two classes) its not needed x the other's needed
    qa, qb = pa[~same], pb[~same]
    oa = np.concatenate([start[pa], start[qa] + n_need[qa]])
    la = np.concatenate([n_need[pa], count[qa] - n_need[qa]])
    ob = np.concatenate([start[pb], start[qb]])
    lb = np.concatenate([count[pb], n_need[qb]])
    self_seg = np.concatenate([same, np.zeros(int((~same).sum()), dtype=bool)])
    for seg, ia, ib in _products(oa, la, ob, lb):
        a, b = members[ia], members[ib]
        k = a != b
        if nd is not None:  # two needed members of one class: the pair once
            k &= ~self_seg[seg] | ~nd[b] | (a < b)
        else:
            k &= ~self_seg[seg] | (a < b)
        a, b = a[k], b[k]
        yield np.minimum(a, b), np.maximum(a, b)


def _shared_vertex(FL: np.ndarray, g: np.ndarray) -> np.ndarray | None:
    """``(m,) bool``: triangles with a vertex index that a triangle of another group also uses;
    a pair from two groups can share an index only if both are marked.  None: all are."""
    flat = FL.reshape(-1)
    order = np.argsort(flat, kind="stable")
    fs, gs = flat[order], np.repeat(g, 3)[order]
    mixed = fs[1:][(fs[1:] == fs[:-1]) & (gs[1:] != gs[:-1])]  # vertices in two or more groups
    if len(mixed) == 0:
        return np.zeros(len(FL), dtype=bool)
    mark = np.zeros(int(flat.max()) + 1, dtype=bool)
    mark[mixed] = True
    mark = mark[FL].any(axis=1)
    return None if mark.all() else mark


def _small_pairs(x0, y0, x1, y1):
    """The pairs ``a < b`` of boxes overlapping with positive area, tested one by one (few boxes)."""
    a, b = np.triu_indices(len(x0), k=1)
    k = (x0[a] < x1[b]) & (x0[b] < x1[a]) & (y0[a] < y1[b]) & (y0[b] < y1[a])
    yield a[k], b[k]


# ---------------------------------------------------------------- overlapping pairs

#: at most this many triangles: candidate pairs by testing every pair's boxes (no grid)
_SMALL = 96
#: at most this share of distinct triangles (by corners): pairs found among the classes
_STACKED = 0.5


class _Triangles:
    """The live triangles of ``UV, F`` (positive UV area, finite) and what every test needs of them."""

    def __init__(self, UV: np.ndarray, F: np.ndarray, signed: np.ndarray | None = None):
        F = np.asarray(F, dtype=np.int64).reshape(-1, 3)
        UV = np.asarray(UV)
        signed = signed_areas_2d(UV, F) if signed is None else signed
        self.area = np.abs(signed)  # in the input's precision: which triangles are degenerate, the threshold
        UV = UV.astype(np.float64, copy=False)  # the geometry in float64
        live = np.flatnonzero((self.area > 0) & np.isfinite(self.area))
        FL = F[live]
        X, Y = UV[FL, 0], UV[FL, 1]
        fin = rows_all(np.isfinite(X)) & rows_all(np.isfinite(Y))
        if not fin.all():
            live, FL, X, Y = live[fin], FL[fin], X[fin], Y[fin]
        self.UV, self.live, self.FL, self.X, self.Y = UV, live, FL, X, Y
        self.n = len(live)
        if self.n < 2:
            return
        self.sign = np.sign(signed[live] if signed.dtype == np.float64 else signed_areas_2d(UV, FL))  # windings
        self.x0 = np.minimum(np.minimum(X[:, 0], X[:, 1]), X[:, 2])
        self.x1 = np.maximum(np.maximum(X[:, 0], X[:, 1]), X[:, 2])
        self.y0 = np.minimum(np.minimum(Y[:, 0], Y[:, 1]), Y[:, 2])
        self.y1 = np.maximum(np.maximum(Y[:, 0], Y[:, 1]), Y[:, 2])
        small = FL.max(initial=0) < 2 ** 31  # the indices are only compared: int32 halves what is read
        self.cols = tuple(np.ascontiguousarray(FL[:, k], dtype=np.int32 if small else np.int64) for k in range(3))
        self.XY = X.reshape(-1), Y.reshape(-1)  # corner coordinates, for the shared-index test
        self.D = None  # separating-axis data of all triangles (as columns), made once many pairs need it

    @property
    def boxes(self):
        return self.x0, self.y0, self.x1, self.y1

    def separated(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        X, Y = self.X, self.Y
        if self.D is None and 4 * len(a) < len(X):
            return _sat_separated(_sat_data(X[a], Y[a]), _sat_data(X[b], Y[b]), SAT_REL_TOL)
        if self.D is None:
            self.D = _sat_data(X, Y).T
        return _sat_separated_at(self.D, a, self.D, b, SAT_REL_TOL)

    def measure(self, batches, rel_tol: float, g=None, nd=None, shared=None, cls=None, rep=None,
                checked: bool = False):
        """``(i, j, area)`` of the candidate pairs ``batches`` yields (``a < b``, each pair once) that
        overlap: from different groups ``g``, at least one needed ``nd``, not told apart by their
        shared indices (only pairs of triangles both marked in ``shared`` can have one), nor by the
        separating-axis test (unless ``checked``: the batches passed it), by more than ``rel_tol``
        of the smaller triangle's area.  With classes of equal triangles ``cls, rep``, each
        distinct pair of classes is tested and measured once."""
        n, empty = self.n, np.zeros(0, dtype=np.int64)
        n_cls = n if rep is None else len(rep)
        dedup = n_cls < n
        keep = []  # the pairs as keys a * n + b (one array, not two: some objects have millions of pairs)
        for a, b in batches:
            if g is not None:
                k = g[a] != g[b]
                a, b = a[k], b[k]
            if nd is not None and not checked:
                k = nd[a] | nd[b]
                a, b = a[k], b[k]
            # most candidates only touch along an edge/vertex; pairs without a common index never do
            if shared is None:
                k = ~_topology_disjoint(self.UV, self.cols, self.sign, a, b, self.XY)
            else:
                k = np.ones(len(a), dtype=bool)
                t = np.flatnonzero(shared[a] & shared[b])
                if len(t):
                    k[t] = ~_topology_disjoint(self.UV, self.cols, self.sign, a[t], b[t], self.XY)
            if not checked:
                a, b = a[k], b[k]
                if len(a) == 0:
                    continue
                if dedup:  # one separating-axis test per distinct pair of classes, on a representative pair
                    ca, cb, inv = _class_pairs(cls, n_cls, a, b)
                    k = ~self.separated(rep[ca], rep[cb])[inv]
                else:
                    k = ~self.separated(a, b)
            a, b = a[k], b[k]
            if len(a):
                a *= n
                a += b
                keep.append(a)
        if not keep:
            return empty, empty, np.zeros(0)
        key = np.concatenate(keep) if len(keep) > 1 else keep[0]
        del keep
        return self.areas(key, rel_tol, cls, rep)

    def areas(self, key: np.ndarray, rel_tol: float, cls=None, rep=None):
        """``(i, j, area)`` of the pairs ``key = a * n + b`` (distinct, ``a < b``, any order) that overlap by
        more than ``rel_tol`` of the smaller triangle's area, by shapely (once per distinct pair of classes)."""
        n = self.n
        n_cls = n if rep is None else len(rep)
        dedup = n_cls < n
        key.sort()  # pairs are distinct: sorting the keys sorts them by (a, b)
        a, b = np.divmod(key, n)
        del key
        if dedup:  # shapely once per distinct ordered pair of classes: the same coordinates, the same area
            ca, cb, pinv = _class_pairs(cls, n_cls, a, b)
            ta, tb = rep[ca], rep[cb]
        else:
            ta, tb, pinv = a, b, None
        used, inv = np.unique(np.concatenate([ta, tb]), return_inverse=True)
        polys = shapely.polygons(self.UV[self.FL[used]])
        inter = shapely.area(shapely.intersection(polys[inv[:len(ta)]], polys[inv[len(ta):]]))
        # the threshold is a function of the corners too (the areas are the input's): decided per class pair
        live, area = self.live, self.area
        hit = inter > rel_tol * np.minimum(area[live[ta]], area[live[tb]])
        if pinv is not None:
            hit, inter = hit[pinv], inter[pinv]
        if not hit.all():
            a, b, inter = a[hit], b[hit], inter[hit]
        return live[a], live[b], inter


def overlapping_pairs(UV: np.ndarray, F: np.ndarray, rel_tol: float = OVERLAP_REL_TOL,
                      group: np.ndarray | None = None, need: np.ndarray | None = None,
                      signed: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Pairs ``(i, j)``, ``i < j``, of UV triangles overlapping with positive area, and the areas.

    With ``group : (m,) int`` only pairs from different groups are returned
    (overlap between islands); without it, every pair (overlap inside a chart).  With
    ``need : (m,) bool`` only pairs with at least one needed triangle are measured (the
    islands a caller asks about, against everything else).
    Degenerate triangles (zero UV area) take part in no pair, nor do triangles with
    non-finite UVs.  Pairs come sorted by ``(i, j)``; the areas are shapely's.  ``signed``:
    ``signed_areas_2d(UV, F)`` when the caller has it.
    """
    T = _Triangles(UV, F, signed)
    if T.n < 2:
        empty = np.zeros(0, dtype=np.int64)
        return empty, empty, np.zeros(0)
    g = None if group is None else np.asarray(group)[T.live]
    nd = None if need is None else np.asarray(need, dtype=bool)[T.live]
    shared = None if g is None else _shared_vertex(T.FL, g)
    cls = rep = None
    if T.n > _SMALL:
        cls, rep = _classes(T.X, T.Y)
    stacked = rep is not None and len(rep) <= _STACKED * T.n
    if stacked:  # the separating-axis test is done on the classes, before the expansion to triangles
        batches = _stacked_pairs(*T.boxes, cls, rep, nd, T.separated)
    elif g is None and nd is None and T.n > _SMALL:
        key = _compiled_keys(T)
        if key is not None:
            if not len(key):
                empty = np.zeros(0, dtype=np.int64)
                return empty, empty, np.zeros(0)
            return T.areas(key, rel_tol, cls, rep)
        batches = _box_pairs(*T.boxes)
    else:
        batches = (_small_pairs if T.n <= _SMALL else _box_pairs)(*T.boxes)
    return T.measure(batches, rel_tol, g, nd, shared, cls, rep, checked=stacked)


def _compiled_keys(T: _Triangles) -> np.ndarray | None:
    """The keys ``a * n + b`` of the pairs :meth:`_Triangles.measure` keeps from :func:`_box_pairs`'
    candidates (no groups, none needed), by the compiled sweep (:mod:`.overlap_kernel`); None without it
    (numba missing, switched off, or unable to compile it).  The band height starts at the grid's cell
    height and doubles until the bands hold at most ``_MAX_ENTRIES`` entries per triangle."""
    from .jit import kernel

    compiled = kernel("artuv_bench.geometry.overlap_kernel", "tested_pairs")
    if compiled is None:
        return None
    x0, y0, x1, y1 = T.boxes
    oy = y0.min()
    span = max(float(y1.max() - oy), float(x1.max() - x0.min()))
    med = float(np.median(np.maximum(x1 - x0, y1 - y0)))
    hy = max(_CELL_Y * med, span * 2.0 ** -30, 1e-300)
    while True:
        band0 = np.floor((y0 - oy) / hy).astype(np.int64)
        band1 = np.floor((y1 - oy) / hy).astype(np.int64)
        n_bands = int(band1.max()) + 1
        if (band1 - band0 + 1).sum() <= _MAX_ENTRIES * T.n + 1024 and n_bands <= 4 * T.n + 1024:
            break
        hy *= 2
    order = np.argsort(x0, kind="stable")
    c0, c1, c2 = (np.ascontiguousarray(c, dtype=np.int64) for c in T.cols)
    from numba.core.errors import NumbaError
    try:
        return compiled(x0, y0, x1, y1, order, band0, band1, n_bands, c0, c1, c2,
                        np.ascontiguousarray(T.sign, dtype=np.float64), np.ascontiguousarray(T.XY[0]),
                        np.ascontiguousarray(T.XY[1]), SAT_REL_TOL, _TOPO_EPS)
    except NumbaError:  # it compiles on first use: where it cannot, the numpy path (the same pairs)
        return None


def overlapping_pairs_within(UV: np.ndarray, F: np.ndarray, group: np.ndarray,
                             rel_tol: float = OVERLAP_REL_TOL) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`overlapping_pairs` of each group's triangles on their own, for all groups at once (many
    charts without a call each): the pairs ``(i, j)``, ``i < j``, within one group that overlap, in
    ``(i, j)`` order, with the same areas as each group's own call gives its pairs."""
    T = _Triangles(UV, F)
    if T.n < 2:
        empty = np.zeros(0, dtype=np.int64)
        return empty, empty, np.zeros(0)
    g = np.asarray(group)[T.live]
    cls = rep = None
    if T.n > _SMALL:
        cls, rep = _classes(T.X, T.Y)
    if T.n <= _SMALL:
        a, b = next(_small_pairs(*T.boxes))
        k = g[a] == g[b]
        batches = [(a[k], b[k])]
    else:
        batches = _box_pairs(*T.boxes, group=g)
    return T.measure(batches, rel_tol, cls=cls, rep=rep)


def overlap_area(UV: np.ndarray, F: np.ndarray, rel_tol: float = OVERLAP_REL_TOL) -> float:
    """Total pairwise overlap area inside one chart (0 for an injective layout)."""
    return float(overlapping_pairs(UV, F, rel_tol)[2].sum())
