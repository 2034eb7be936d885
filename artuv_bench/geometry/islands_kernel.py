"""The island labels of :func:`artuv_bench.geometry.islands.island_labels`, compiled (numba): a
union-find over the faces sharing a half-edge UV key, instead of a sparse graph and scipy's
connected components.

The labels are the same integers: the components are the same (faces joined by a shared key), and
both number them in order of each component's first face.  ``tests/test_metric_fast_paths.py``
compares the two.
"""
from __future__ import annotations

import numpy as np

from .jit import jit as _jit


def _root(parent, f):
    while parent[f] != f:
        parent[f] = parent[parent[f]]  # path halving
        f = parent[f]
    return f


_root = _jit(_root, inline="always")


def island_labels(edgeuv, k):
    """``edgeuv (3m,)`` dense keys ``0..k-1`` -> ``(m,) int64`` labels, numbered by first face."""
    m = len(edgeuv) // 3
    parent = np.arange(m)
    first = np.full(k, -1, dtype=np.int64)
    for h in range(3 * m):
        f = h // 3
        key = edgeuv[h]
        if first[key] < 0:
            first[key] = f
            continue
        a, b = _root(parent, f), _root(parent, first[key])
        if a != b:
            if a < b:
                parent[b] = a
            else:
                parent[a] = b
    label = np.full(m, -1, dtype=np.int64)
    out = np.empty(m, dtype=np.int64)
    n = 0
    for f in range(m):
        r = _root(parent, f)
        if label[r] < 0:
            label[r] = n
            n += 1
        out[f] = label[r]
    return out


island_labels = _jit(island_labels)
