"""Per-face geometry shared by filters, scores and metrics (vectorised over faces).

Tolerances live here, once.
"""
from __future__ import annotations

import numpy as np

#: relative area below which a triangle counts as degenerate
AREA_EPS = 1e-12


def weld(V: np.ndarray, tol: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """Weld equal positions.  Returns ``(index (n,) int64, unique (k, 3))``.

    ``tol == 0`` welds exactly equal coordinates (``-0.0 == 0.0``); otherwise
    coordinates are snapped to a grid of size ``tol`` first.
    """
    key = V + 0.0  # turns -0.0 into 0.0 so the byte-wise unique agrees with ==
    if tol > 0:
        key = np.round(V / tol)
    _, first, inverse = np.unique(key, axis=0, return_index=True, return_inverse=True)
    return inverse.reshape(-1).astype(np.int64), V[first]


def triangle_areas_3d(V: np.ndarray, F: np.ndarray) -> np.ndarray:
    """``V : (n, 3)``, ``F : (m, 3)`` -> ``(m,)`` unsigned areas."""
    a, b, c = V[F[:, 0]], V[F[:, 1]], V[F[:, 2]]
    return 0.5 * np.linalg.norm(np.cross(b - a, c - a), axis=1)


def signed_areas_2d(UV: np.ndarray, F: np.ndarray) -> np.ndarray:
    """``UV : (n, 2)``, ``F : (m, 3)`` -> ``(m,)`` signed areas (> 0: counter-clockwise)."""
    a, b, c = UV[F[:, 0]], UV[F[:, 1]], UV[F[:, 2]]
    e1, e2 = b - a, c - a
    return 0.5 * (e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0])


def face_normals(V: np.ndarray, F: np.ndarray) -> np.ndarray:
    """``(m, 3)`` unit normals; zero vectors for degenerate faces."""
    a, b, c = V[F[:, 0]], V[F[:, 1]], V[F[:, 2]]
    n = np.cross(b - a, c - a)
    norm = np.linalg.norm(n, axis=1, keepdims=True)
    return np.divide(n, norm, out=np.zeros_like(n), where=norm > 0)


def orientation(UV: np.ndarray, F: np.ndarray) -> int:
    """+1 if the chart is mostly counter-clockwise (by area), -1 if mirrored, 0 if flat."""
    return int(np.sign(signed_areas_2d(UV, F).sum()))


#: faces with |UV area| below this share of the mean face area are not counted as folded
FOLD_REL_EPS = 1e-9


def folded_faces(UV: np.ndarray, F: np.ndarray, rel_eps: float = FOLD_REL_EPS) -> np.ndarray:
    """``(m,) bool``: faces whose UV winding is opposite to the chart's dominant winding.

    A mirrored chart (all faces clockwise) has no folds; a fold is a minority of
    faces turned over.  Faces with |area| below ``rel_eps`` times the mean face area
    are not counted as folded (they are degenerate, handled separately).
    """
    s = signed_areas_2d(UV, F)
    total = np.abs(s).sum()
    if total == 0:
        return np.zeros(len(F), dtype=bool)
    sign = np.sign(s.sum()) or 1.0
    return (s * sign < 0) & (np.abs(s) > rel_eps * total / max(len(F), 1))
