"""The per-face arithmetic of :mod:`artuv_bench.metrics.jacobian`, compiled (numba): one pass per face
instead of a dozen numpy passes over every face.

Each value is the numpy code's, bit for bit: the same operations in the same order (numpy sums the
three terms of a row from the left, ``np.cross`` is ``a1 b2 - a2 b1`` of rounded products), with
numpy's NaN rules for ``maximum`` and ``minimum``.  ``tests/test_metric_fast_paths.py`` compares
them on random, degenerate, huge and non-finite faces.
"""
from __future__ import annotations

import math

import numpy as np

from ..geometry.jit import jit as _jit


def _nanmax(x, y):  # np.maximum: NaN if either is
    if x != x or y != y:
        return math.nan
    return x if x >= y else y


def _nanmin(x, y):  # np.minimum: NaN if either is
    if x != x or y != y:
        return math.nan
    return x if x <= y else y


_nanmax = _jit(_nanmax, inline="always")
_nanmin = _jit(_nanmin, inline="always")


def triangle_frames(X, area_eps):
    """``X (m, 3, 3)`` -> ``(a, b, c, twice_area, ok)`` of :func:`..jacobian.triangle_frames`."""
    m = X.shape[0]
    a = np.empty(m)
    b = np.empty(m)
    c = np.empty(m)
    tw = np.empty(m)
    ok = np.empty(m, dtype=np.bool_)
    for f in range(m):
        x0, y0, z0 = X[f, 0, 0], X[f, 0, 1], X[f, 0, 2]
        x1, y1, z1 = X[f, 1, 0], X[f, 1, 1], X[f, 1, 2]
        x2, y2, z2 = X[f, 2, 0], X[f, 2, 1], X[f, 2, 2]
        ux, uy, uz = x1 - x0, y1 - y0, z1 - z0
        vx, vy, vz = x2 - x0, y2 - y0, z2 - z0
        aa = ux * ux + uy * uy + uz * uz
        af = math.sqrt(aa)
        cx = uy * vz - uz * vy
        cy = uz * vx - ux * vz
        cz = ux * vy - uy * vx
        t = math.sqrt(cx * cx + cy * cy + cz * cz)
        wx, wy, wz = x2 - x1, y2 - y1, z2 - z1
        longest2 = _nanmax(_nanmax(af * af, vx * vx + vy * vy + vz * vz), wx * wx + wy * wy + wz * wz)
        a[f] = af
        tw[f] = t
        b[f] = (ux * vx + uy * vy + uz * vz) / af
        c[f] = t / af
        finite = True
        for k in range(3):
            for j in range(3):
                if not math.isfinite(X[f, k, j]):
                    finite = False
        ok[f] = finite and t > area_eps * longest2 and longest2 > 0
    return a, b, c, tw, ok


def face_jacobians(a, b, c, ok, U):
    """``U (m, 3, 2)`` and the frames -> ``(J (m, 2, 2), valid (m,))`` of :func:`..jacobian.face_jacobians`."""
    m = U.shape[0]
    J = np.empty((m, 2, 2))
    valid = np.empty(m, dtype=np.bool_)
    for f in range(m):
        u0, v0, u1, v1, u2, v2 = U[f, 0, 0], U[f, 0, 1], U[f, 1, 0], U[f, 1, 1], U[f, 2, 0], U[f, 2, 1]
        du0, dv0, du1, dv1 = u1 - u0, v1 - v0, u2 - u0, v2 - v0
        af, cf = a[f], c[f]
        ba = b[f] / af
        j00, j10 = du0 / af, dv0 / af
        j01, j11 = (du1 - du0 * ba) / cf, (dv1 - dv0 * ba) / cf
        good = (ok[f] and math.isfinite(u0) and math.isfinite(v0) and math.isfinite(u1) and math.isfinite(v1)
                and math.isfinite(u2) and math.isfinite(v2) and math.isfinite(j00) and math.isfinite(j01)
                and math.isfinite(j10) and math.isfinite(j11))
        valid[f] = good
        if good:
            J[f, 0, 0], J[f, 0, 1], J[f, 1, 0], J[f, 1, 1] = j00, j01, j10, j11
        else:
            J[f, 0, 0] = J[f, 0, 1] = J[f, 1, 0] = J[f, 1, 1] = math.nan
    return J, valid


def singular_values(J):
    """``J (m, 2, 2)`` -> ``(sigma1, sigma2, det)`` of :func:`..jacobian.singular_values`."""
    m = J.shape[0]
    s1 = np.empty(m)
    s2 = np.empty(m)
    det = np.empty(m)
    for f in range(m):
        p, q, r, s = J[f, 0, 0], J[f, 0, 1], J[f, 1, 0], J[f, 1, 1]
        one = math.hypot((p + s) / 2, (r - q) / 2) + math.hypot((p - s) / 2, (r + q) / 2)
        d = p * s - q * r
        two = abs(d) / one if one > 0 else 0.0
        s1[f] = one
        det[f] = d
        s2[f] = math.nan if one != one else _nanmin(two, one)
    return s1, s2, det


# error_model="numpy": a division by zero gives inf or NaN, as numpy's does, instead of raising
triangle_frames = _jit(triangle_frames, error_model="numpy")
face_jacobians = _jit(face_jacobians, error_model="numpy")
singular_values = _jit(singular_values, error_model="numpy")
