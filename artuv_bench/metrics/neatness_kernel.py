"""The octagon filter of :func:`artuv_bench.metrics.neatness._hull_candidates`, compiled (numba).

:func:`hull_candidates` gives the same mask as the numpy code, for finite points: each group's eight
extreme points are the first point (in input order) reaching the group's minimum or maximum of ``x``,
``x + y``, ``y`` and ``x - y``, and a point is dropped when it lies strictly inside (by more than the
margin) every side of the octagon they make, with the numpy code's arithmetic in its order.
``tests/test_metric_fast_paths.py`` compares the two masks.
"""
from __future__ import annotations

import numpy as np

from ..geometry.jit import jit as _jit


def hull_candidates(x, y, start, margin):
    """``(p,) bool`` for the points ``x, y (p,)`` in groups starting at ``start (n,)`` (sorted, the first 0)."""
    p = len(x)
    n = len(start)
    keep = np.empty(p, dtype=np.bool_)
    ox = np.empty(8)
    oy = np.empty(8)
    best = np.empty(8)
    at = np.empty(8, dtype=np.int64)
    for g in range(n):
        lo = start[g]
        hi = start[g + 1] if g + 1 < n else p
        # the extremes, counter-clockwise: min x, min x+y, min y, max x-y, max x, max x+y, max y, min x-y
        at[:] = lo
        for r in range(lo, hi):
            xs, ys = x[r], y[r]
            v0, v1, v2, v3 = xs, xs + ys, ys, xs - ys
            if r == lo:
                best[0], best[1], best[2], best[3] = v0, v1, v2, v3
                best[4], best[5], best[6], best[7] = v0, v1, v2, v3
                continue
            if v0 < best[0]:
                best[0], at[0] = v0, r
            if v1 < best[1]:
                best[1], at[1] = v1, r
            if v2 < best[2]:
                best[2], at[2] = v2, r
            if v3 > best[3]:
                best[3], at[3] = v3, r
            if v0 > best[4]:
                best[4], at[4] = v0, r
            if v1 > best[5]:
                best[5], at[5] = v1, r
            if v2 > best[6]:
                best[6], at[6] = v2, r
            if v3 < best[7]:
                best[7], at[7] = v3, r
        for k in range(8):
            ox[k], oy[k] = x[at[k]], y[at[k]]
        span = max(best[4] - best[0], best[6] - best[2])
        tol = margin * span * span
        for r in range(lo, hi):
            xs, ys = x[r], y[r]
            inside = True
            sides = 0
            for k in range(8):
                m = (k + 1) % 8
                Ax, Ay, Bx, By = ox[k], oy[k], ox[m], oy[m]
                same = (Ax == Bx) and (Ay == By)
                if not same:
                    sides += 1
                    if not ((Bx - Ax) * (ys - Ay) - (By - Ay) * (xs - Ax) > tol):
                        inside = False
            keep[r] = not (inside and sides > 0)
    return keep


hull_candidates = _jit(hull_candidates)
