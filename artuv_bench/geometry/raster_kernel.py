"""Compiled rasterising (numba): the row spans of :func:`artuv_bench.geometry.render.spans` and the
drawing of :func:`~artuv_bench.geometry.render.draw_spans`, what their numpy code computes, bit for
bit: the same IEEE operations in the same order on each (triangle, row), numpy's NaN rules for
``maximum``/``minimum``/``clip``, division by zero as numpy's (``error_model="numpy"``).  Loaded
through :func:`artuv_bench.geometry.jit.kernel`; without it the numpy path runs.
"""
from __future__ import annotations

import numpy as np

from .jit import jit


def fill_faces(layout, face, row, c0, c1, h, w, which):
    """``which[(layout * h + row) * w + c] = face + 1`` for every ``c`` of every span, spans in order
    (where faces overlap, the later one stays, as numpy's assignment and ``render_uv`` leave it)."""
    for s in range(len(face)):
        base = (layout[s] * h + row[s]) * w
        f = face[s] + 1
        for c in range(c0[s], c1[s] + 1):
            which[base + c] = f


fill_faces = jit(fill_faces)


def gather_rows(table, which, out):
    """``out[ch] = table[ch][which]`` for every channel ``ch``."""
    n = which.size
    for ch in range(table.shape[0]):
        t = table[ch]
        o = out[ch]
        for p in range(n):
            o[p] = t[which[p]]


gather_rows = jit(gather_rows)


def span_rows(y0, h, A, B, C, eps, resolution, face, row, c0, c1):
    """Every (triangle ``f``, row ``y0[f] + t``, ``t < h[f]``) in that order: the span of pixel centres
    inside the triangle's three edges ``A x + B y + C + eps >= 0``, kept when not empty.  Writes
    ``face, row, c0, c1`` (float columns, as numpy's before its cast) and returns how many."""
    k = 0
    inf = np.inf
    for f in range(len(y0)):
        for t in range(h[f]):
            r = y0[f] + t
            y = r + 0.5
            lo = -inf
            hi = inf
            for e in range(3):
                a = A[f, e]
                rest = B[f, e] * y + C[f, e] + eps
                bound = -rest / a
                if a > 0:  # np.maximum: NaN if either is NaN
                    lo = np.nan if (lo != lo or bound != bound) else (bound if bound > lo else lo)
                if a < 0:
                    hi = np.nan if (hi != hi or bound != bound) else (bound if bound < hi else hi)
                if a == 0 and rest < 0:
                    hi = -inf
            s0 = np.ceil(lo - 0.5)      # np.clip(., 0, resolution): NaN stays NaN
            if s0 < 0:
                s0 = 0.0
            elif s0 > resolution:
                s0 = float(resolution)
            s1 = np.floor(hi - 0.5)     # np.clip(., -1, resolution - 1)
            if s1 < -1:
                s1 = -1.0
            elif s1 > resolution - 1:
                s1 = float(resolution - 1)
            if s1 >= s0:
                face[k] = f
                row[k] = r
                c0[k] = s0
                c1[k] = s1
                k += 1
    return k


span_rows = jit(span_rows, error_model="numpy")
