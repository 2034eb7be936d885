"""libigl's SLIM (symmetric Dirichlet) from a Tutte-style harmonic initialisation.

The same energy as Blender's Minimum Stretch; an explicit alternative backend
for machines without ``bpy`` and for cross-checking it.
"""
from __future__ import annotations

import time

import numpy as np

from . import UnwrapError


def slim(V: np.ndarray, F: np.ndarray, iterations: int = 10) -> tuple[np.ndarray, float]:
    import igl

    V = np.asfortranarray(V, dtype=np.float64)
    F64 = np.ascontiguousarray(F, dtype=np.int64)
    bnd = igl.boundary_loop(F64)
    if len(bnd) < 3:
        raise UnwrapError("slim_no_boundary", "the chart has no boundary loop")
    t0 = time.perf_counter()
    bnd_uv = igl.map_vertices_to_circle(V, np.ascontiguousarray(bnd, dtype=np.int32))
    init = igl.harmonic(np.ascontiguousarray(V), F64, bnd, np.ascontiguousarray(bnd_uv), 1)
    init = np.asfortranarray(init, dtype=np.float64)
    data = igl.slim_precompute(V, np.asfortranarray(F, dtype=np.int32), init,
                               igl.MappingEnergyType.SYMMETRIC_DIRICHLET,
                               np.zeros(0, dtype=np.int32), np.zeros((0, 2), order="F"), 0.0)
    uv = igl.slim_solve(data, int(iterations))
    return np.asarray(uv, dtype=np.float64)[:, :2].copy(), time.perf_counter() - t0
