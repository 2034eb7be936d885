"""The candidate search of :func:`artuv_bench.geometry.overlap.overlapping_pairs`, compiled (numba).

:func:`tested_pairs` returns, as keys ``a * n + b`` (``a < b``), the pairs of live triangles that the
numpy path keeps before shapely measures them: boxes overlapping with positive area, not told apart
by a shared UV edge or vertex (``overlap._topology_disjoint``), not separated by the separating-axis
test (``overlap._sat_separated_at``, on the rows ``overlap._sat_data`` makes, here made once per triangle from
its corners).  The two tests are written here pair by pair with the numpy code's operations in its order,
on the same doubles, so every decision is the same; the numpy path sorts its keys before measuring,
so the order in which pairs are found does not matter.

The boxes are swept along x inside horizontal bands (a box is entered in every band it crosses; a
pair is reported in the band that holds the bottom of the two boxes' intersection, so once).
``tests/test_metric_fast_paths.py`` compares the keys with the numpy path's on random, stacked and
real layouts.  Without numba (or with ``ARTUV_BENCH_NUMBA=0``) the numpy path runs alone.
"""
from __future__ import annotations

import numpy as np

from .jit import jit as _jit

_EDGE_U = np.array([1, 2, 1, 0], dtype=np.int64)
_EDGE_V = (_EDGE_U + 1) % 3
_EDGE_W = np.array([0, 1, 0, 2], dtype=np.int64)
_APEX = np.array([2, 0, 1, 0], dtype=np.int64)
_WEDGE_1 = np.r_[(_APEX + 2) % 3, (_APEX + 1) % 3]
_WEDGE_2 = np.r_[(_APEX + 1) % 3, (_APEX + 2) % 3]


def _topology_disjoint(a, b, c0, c1, c2, sign, Xf, Yf, eps, EU, EV, EW, AP, W1, W2):
    """``overlap._topology_disjoint`` of one pair."""
    A0, A1, A2 = c0[a], c1[a], c2[a]
    B0, B1, B2 = c0[b], c1[b], c2[b]
    e00, e01, e02 = A0 == B0, A0 == B1, A0 == B2
    e10, e11, e12 = A1 == B0, A1 == B1, A1 == B2
    e20, e21, e22 = A2 == B0, A2 == B1, A2 == B2
    mA0, mA1, mA2 = e00 or e01 or e02, e10 or e11 or e12, e20 or e21 or e22
    mB0, mB1 = e00 or e10 or e20, e01 or e11 or e21
    ns = int(mA0) + int(mA1) + int(mA2)
    if ns == 2:
        ca = int(mA0) + (int(mA1) << 1)
        iu, iv = 3 * a + EU[ca], 3 * a + EV[ca]
        iw = 3 * b + EW[int(mB0) + (int(mB1) << 1)]
        Ux, Uy = Xf[iu], Yf[iu]
        uvx, uvy = Xf[iv] - Ux, Yf[iv] - Uy
        uwx, uwy = Xf[iw] - Ux, Yf[iw] - Uy
        c = sign[a] * (uvx * uwy - uvy * uwx)
        return c <= eps * np.sqrt(uvx * uvx + uvy * uvy) * np.sqrt(uwx * uwx + uwy * uwy)
    if ns == 1:
        code_a = int(mA0) + (int(mA1) << 1)
        turn_a = code_a + (int(sign[a] > 0) << 2)
        ip, ia1, ia2 = 3 * a + AP[code_a], 3 * a + W1[turn_a], 3 * a + W2[turn_a]
        code_b = int(mB0) + (int(mB1) << 1)
        turn_b = code_b + (int(sign[b] > 0) << 2)
        ib1, ib2 = 3 * b + W1[turn_b], 3 * b + W2[turn_b]
        Px, Py = Xf[ip], Yf[ip]
        a1x, a1y, a2x, a2y = Xf[ia1] - Px, Yf[ia1] - Py, Xf[ia2] - Px, Yf[ia2] - Py
        b1x, b1y, b2x, b2y = Xf[ib1] - Px, Yf[ib1] - Py, Xf[ib2] - Px, Yf[ib2] - Py
        la1, la2 = np.sqrt(a1x * a1x + a1y * a1y), np.sqrt(a2x * a2x + a2y * a2y)
        lb1, lb2 = np.sqrt(b1x * b1x + b1y * b1y), np.sqrt(b2x * b2x + b2y * b2y)
        c11, m11 = a1x * b1y - a1y * b1x, eps * la1 * lb1
        c12, m12 = a1x * b2y - a1y * b2x, eps * la1 * lb2
        c21, m21 = a2x * b1y - a2y * b1x, eps * la2 * lb1
        c22, m22 = a2x * b2y - a2y * b2x, eps * la2 * lb2
        return (((c11 <= m11) and (c12 <= m12)) or ((c21 >= -m21) and (c22 >= -m22))
                or ((c11 >= -m11) and (c21 >= -m21)) or ((c12 <= m12) and (c22 <= m22)))
    return False


_topology_disjoint = _jit(_topology_disjoint, inline="always")


def _sat_row(Xf, Yf, t, row):
    """``overlap._sat_data`` of triangle ``t`` (its corners ``Xf[3t:3t+3], Yf[3t:3t+3]``) into ``row (19,)``."""
    for v in range(3):
        row[2 * v] = Xf[3 * t + v]
        row[2 * v + 1] = Yf[3 * t + v]
    for e in range(3):
        f = (e + 1) % 3
        nx = -(row[2 * f + 1] - row[2 * e + 1])
        ny = row[2 * f] - row[2 * e]
        ln = max(np.sqrt(nx * nx + ny * ny), 1e-300)
        nx, ny = nx / ln, ny / ln
        row[6 + 2 * e], row[7 + 2 * e] = nx, ny
        q0 = row[0] * nx + row[1] * ny
        q1 = row[2] * nx + row[3] * ny
        q2 = row[4] * nx + row[5] * ny
        row[12 + e] = min(min(q0, q1), q2)
        row[15 + e] = max(max(q0, q1), q2)
    ext_x = max(max(row[0], row[2]), row[4]) - min(min(row[0], row[2]), row[4])
    ext_y = max(max(row[1], row[3]), row[5]) - min(min(row[1], row[3]), row[5])
    row[18] = max(ext_x, ext_y)


_sat_row = _jit(_sat_row, inline="always")


def _separated(R, a, b, rel_tol):
    """``overlap._sat_separated_at`` of the pair ``a, b``, from their :func:`_sat_row` rows ``R[a], R[b]``
    (read in place: no row views)."""
    t = rel_tol * max(R[a, 18], R[b, 18])
    for side in range(2):
        s, o = (a, b) if side == 0 else (b, a)
        for e in range(3):
            nx, ny = R[s, 6 + 2 * e], R[s, 7 + 2 * e]
            q0 = R[o, 0] * nx + R[o, 1] * ny
            q1 = R[o, 2] * nx + R[o, 3] * ny
            q2 = R[o, 4] * nx + R[o, 5] * ny
            if R[s, 15 + e] <= min(min(q0, q1), q2) + t:
                return True
            if max(max(q0, q1), q2) <= R[s, 12 + e] + t:
                return True
    return False


_separated = _jit(_separated, inline="always")


def tested_pairs(x0, y0, x1, y1, order, band0, band1, n_bands, c0, c1, c2, sign, Xf, Yf,
                 sat_tol, topo_eps):
    """Keys ``a * n + b`` (``a < b``, unsorted) of the pairs kept (module docstring).

    ``order``: the triangles by ``x0`` (any order of ties); ``band0, band1``: each box's first and
    last band (``0 <= band0 <= band1 < n_bands``, from the same floor on ``y0`` and ``y1``, so a box's
    bands hold all of its height)."""
    n = len(x0)
    count = np.zeros(n_bands + 1, dtype=np.int64)
    for t in range(n):
        for k in range(band0[t], band1[t] + 1):
            count[k + 1] += 1
    for k in range(n_bands):
        count[k + 1] += count[k]
    fill = count[:-1].copy()
    entry = np.empty(count[n_bands], dtype=np.int64)
    for r in range(n):  # in x0 order: each band's entries stay in x0 order
        t = order[r]
        for k in range(band0[t], band1[t] + 1):
            entry[fill[k]] = t
            fill[k] += 1
    # the boxes again, entry by entry (the sweep reads them in this order)
    ex0, ex1, ey0, ey1 = x0[entry], x1[entry], y0[entry], y1[entry]
    eb0 = band0[entry]
    R = np.empty((n, 19))  # every triangle's separating-axis row, once (a triangle meets many others)
    for t in range(n):
        _sat_row(Xf, Yf, t, R[t])
    out = np.empty(1024, dtype=np.int64)
    m = 0
    for k in range(n_bands):
        for p in range(count[k], count[k + 1]):
            xi1, yi0, yi1, bi = ex1[p], ey0[p], ey1[p], eb0[p]
            for q in range(p + 1, count[k + 1]):
                if not ex0[q] < xi1:   # later entries start further right
                    break
                if not (yi0 < ey1[q] and ey0[q] < yi1):
                    continue
                if max(bi, eb0[q]) != k:  # the pair is reported in its intersection's bottom band
                    continue
                i, j = entry[p], entry[q]
                a, b = (i, j) if i < j else (j, i)
                if _topology_disjoint(a, b, c0, c1, c2, sign, Xf, Yf, topo_eps,
                                      _EDGE_U, _EDGE_V, _EDGE_W, _APEX, _WEDGE_1, _WEDGE_2):
                    continue
                if _separated(R, a, b, sat_tol):
                    continue
                if m == len(out):
                    grown = np.empty(2 * len(out), dtype=np.int64)
                    grown[:m] = out[:m]
                    out = grown
                out[m] = a * n + b
                m += 1
    return out[:m]


tested_pairs = _jit(tested_pairs)


_MIX_1, _MIX_2 = np.uint64(29), np.uint64(31)
_MUL = np.uint64(0xBF58476D1CE4E5B9)


def distinct_hashes(C):
    """``overlap._all_distinct`` of the corner bits ``C (m, 6) uint64``: the same hash of each row, and
    whether no two are equal, found with a hash table instead of a sort (the same answer)."""
    m, w = C.shape
    size = 16
    while size < 2 * m:
        size *= 2
    mask = np.uint64(size - 1)
    table = np.empty(size, dtype=np.uint64)
    used = np.zeros(size, dtype=np.bool_)
    for r in range(m):
        h = C[r, 0]
        for k in range(1, w):
            h ^= h >> _MIX_1
            h *= _MUL
            h += C[r, k]
        h ^= h >> _MIX_2
        s = np.int64(h & mask)
        while used[s]:
            if table[s] == h:
                return False
            s = (s + 1) & (size - 1)
        used[s] = True
        table[s] = h
    return True


distinct_hashes = _jit(distinct_hashes)
