"""libigl's LSCM with two boundary pins: the plain conformal map, as a reference layout.

The two boundary vertices farthest apart in 3D are pinned at ``(0, 0)`` and ``(1, 0)``, so the
layout's longest chord lies along u: LSCM has an orientation of its own, as a packer's would.
"""
from __future__ import annotations

import time

import numpy as np

from ..errors import UnwrapError


def lscm(V: np.ndarray, F: np.ndarray) -> tuple[np.ndarray, float]:
    """``(uv (n, 2), seconds inside igl.lscm)`` of a disk chart."""
    import igl

    F64 = np.ascontiguousarray(F, dtype=np.int64)
    bnd = igl.boundary_loop(F64)
    if len(bnd) < 2:
        raise UnwrapError("lscm_no_boundary", "the chart has no boundary loop")
    P = V[bnd]
    d = ((P[:, None] - P[None]) ** 2).sum(-1)
    i, j = np.unravel_index(np.argmax(d), d.shape)
    t0 = time.perf_counter()
    try:
        res = igl.lscm(np.ascontiguousarray(V, dtype=np.float64), F64, np.array([bnd[i], bnd[j]], dtype=np.int64),
                       np.array([[0.0, 0.0], [1.0, 0.0]]))
    except RuntimeError as exc:  # libigl's own failure (its solver found no solution): a reason, not a crash
        raise UnwrapError("lscm_failed", f"libigl LSCM raised: {exc}"[:300]) from None
    secs = time.perf_counter() - t0
    uv = np.asarray(res[0] if isinstance(res, tuple) else res, dtype=np.float64)
    if uv.shape != (len(V), 2) or not np.isfinite(uv).all():
        raise UnwrapError("lscm_failed", "libigl LSCM returned no layout or NaN")
    return uv, secs
