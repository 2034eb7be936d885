""":func:`artuv_bench.geometry.signed_areas_2d`, compiled (numba): one pass over the faces instead of
three gathers and five array operations.

The same doubles: each area is ``0.5 * (e1x * e2y - e1y * e2x)`` of the rounded edge vectors
``e1 = b - a``, ``e2 = c - a``, as numpy computes it.  Only float64 UVs and faces indexing within the
UVs take this path (numpy's own checks then cannot fail).  ``tests/test_metric_fast_paths.py``
compares the two.
"""
from __future__ import annotations

import numpy as np

from .jit import jit as _jit


def signed_areas_2d(UV, F):
    m = F.shape[0]
    out = np.empty(m)
    for f in range(m):
        i, j, k = F[f, 0], F[f, 1], F[f, 2]
        ax, ay = UV[i, 0], UV[i, 1]
        e1x, e1y = UV[j, 0] - ax, UV[j, 1] - ay
        e2x, e2y = UV[k, 0] - ax, UV[k, 1] - ay
        out[f] = 0.5 * (e1x * e2y - e1y * e2x)
    return out


signed_areas_2d = _jit(signed_areas_2d)
