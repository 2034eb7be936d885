"""libigl's SLIM (symmetric Dirichlet) from a Tutte-style harmonic initialisation.

The same energy as Blender's Minimum Stretch; an explicit alternative backend
for machines without ``bpy`` and for cross-checking it.  :func:`slim_rounds`
continues one solver state over rounds (no restart), for the convergence rule of
:mod:`artuv_bench.solvers`.
"""
from __future__ import annotations

import time
from collections.abc import Iterator

import numpy as np

from ..errors import UnwrapError


def _precompute(V: np.ndarray, F: np.ndarray):
    import igl

    V = np.asfortranarray(V, dtype=np.float64)
    F64 = np.ascontiguousarray(F, dtype=np.int64)
    bnd = igl.boundary_loop(F64)
    if len(bnd) < 3:
        raise UnwrapError("slim_no_boundary", "the chart has no boundary loop")
    bnd_uv = igl.map_vertices_to_circle(V, np.ascontiguousarray(bnd, dtype=np.int32))
    init = igl.harmonic(np.ascontiguousarray(V), F64, bnd, np.ascontiguousarray(bnd_uv), 1)
    init = np.asfortranarray(init, dtype=np.float64)
    return igl.slim_precompute(V, np.asfortranarray(F, dtype=np.int32), init,
                               igl.MappingEnergyType.SYMMETRIC_DIRICHLET,
                               np.zeros(0, dtype=np.int32), np.zeros((0, 2), order="F"), 0.0)


def slim_rounds(V: np.ndarray, F: np.ndarray, totals: list[int]) -> Iterator[tuple[np.ndarray, float]]:
    """Yield ``(uv (n, 2), seconds)`` after each total iteration count in ``totals`` (ascending).

    The first round's seconds include the harmonic initialisation and the precomputation.
    """
    import igl

    t0 = time.perf_counter()
    data = _precompute(V, F)
    done = 0
    for total in totals:
        uv = igl.slim_solve(data, int(total - done))
        done = total
        t1 = time.perf_counter()
        yield np.asarray(uv, dtype=np.float64)[:, :2].copy(), t1 - t0
        t0 = t1


def slim(V: np.ndarray, F: np.ndarray, iterations: int = 10) -> tuple[np.ndarray, float]:
    return next(slim_rounds(V, F, [int(iterations)]))
