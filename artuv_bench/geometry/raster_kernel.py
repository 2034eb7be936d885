"""Compiled drawing of row spans (numba): what :func:`artuv_bench.geometry.render.draw_spans` draws
with numpy, pixel for pixel (pure data movement: no arithmetic on values).  Loaded through
:func:`artuv_bench.geometry.jit.kernel`; without it the numpy path runs.
"""
from __future__ import annotations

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
