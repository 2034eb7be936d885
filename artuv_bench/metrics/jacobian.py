"""Per-face Jacobian of the 3D -> UV map and its singular values (vectorised over faces).

Each 3D triangle ``x1, x2, x3`` is put in a local orthonormal frame: ``t1`` along
``x2 - x1``, ``t2`` in the triangle's plane, so that ``x1 -> (0, 0)``,
``x2 -> (a, 0)``, ``x3 -> (b, c)`` with ``a, c > 0``.  Then

    J = [u2 - u1, u3 - u1] . [x2 - x1, x3 - x1]^-1      (2 x 2, columns are edges)

``det [x2 - x1, x3 - x1] = a c = 2 A > 0``, so ``det J`` has the sign of the UV
triangle's signed area: ``det J < 0`` is a face whose UV winding is clockwise
(flipped with respect to the face's own 3D orientation).
"""
from __future__ import annotations

import numpy as np

from ..geometry import AREA_EPS, rows_all


def triangle_frames(X: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The 3D half of :func:`face_jacobians`, shared by every layout of a mesh.

    ``X : (m, 3, 3) float64`` corner positions -> ``(a, b, c, twice_area, ok)``, each ``(m,)``:
    the local frame coordinates ``x2 -> (a, 0)``, ``x3 -> (b, c)`` (module docstring), twice
    the face area, and whether the 3D triangle is finite and not degenerate.
    """
    X = np.asarray(X, dtype=np.float64)
    out = _compiled("triangle_frames", X, AREA_EPS) if X.ndim == 3 and X.shape[1:] == (3, 3) else None
    if out is not None:
        return out
    e1, e2 = X[:, 1] - X[:, 0], X[:, 2] - X[:, 0]
    a = np.linalg.norm(e1, axis=1)
    twice_area = np.linalg.norm(np.cross(e1, e2), axis=1)
    longest2 = np.maximum(np.maximum(a * a, (e2 * e2).sum(1)), ((X[:, 2] - X[:, 1]) ** 2).sum(1))
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        b = (e1 * e2).sum(1) / a          # x3's coordinate along t1
        c = twice_area / a                # x3's height over the edge x1x2
    ok = rows_all(np.isfinite(X)) & (twice_area > AREA_EPS * longest2) & (longest2 > 0)
    return a, b, c, twice_area, ok


def face_jacobians(X: np.ndarray, U: np.ndarray, frames: tuple | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Jacobians of the 3D->UV map.

    ``X : (m, 3, 3) float64`` corner positions, ``U : (m, 3, 2) float64`` corner UVs
    -> ``J (m, 2, 2) float64`` (``J[f] @ d3`` maps a tangent vector in the local
    frame to UV) and ``valid (m,) bool``: the 3D triangle is not degenerate
    (``2A > AREA_EPS * longest_edge^2``) and all of ``X[f]``, ``U[f]``, ``J[f]``
    are finite.  Invalid faces get NaN Jacobians.  ``frames``: :func:`triangle_frames`
    of ``X`` when the caller has it.
    """
    a, b, c, _, ok = triangle_frames(X) if frames is None else frames
    U = np.asarray(U, dtype=np.float64)
    out = _compiled("face_jacobians", *(np.asarray(v, dtype=np.float64) for v in (a, b, c)),
                    np.asarray(ok, dtype=bool), U) if U.ndim == 3 and U.shape[1:] == (3, 2) else None
    if out is not None:
        return out
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        d = U[:, 1:] - U[:, :1]           # (m, 2 edges, 2 uv)
        J = np.empty((len(U), 2, 2))
        J[:, :, 0] = d[:, 0] / a[:, None]
        J[:, :, 1] = (d[:, 1] - d[:, 0] * (b / a)[:, None]) / c[:, None]
    valid = ok & rows_all(np.isfinite(U))
    valid &= rows_all(np.isfinite(J))
    J[~valid] = np.nan
    return J, valid


def singular_values(J: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``J : (m, 2, 2)`` -> ``(sigma1, sigma2, det)``, each ``(m,) float64``, ``sigma1 >= sigma2 >= 0``.

    Closed form for 2x2 matrices ``[[p, q], [r, s]]``: with ``E = (p+s)/2``,
    ``H = (r-q)/2``, ``F = (p-s)/2``, ``G = (r+q)/2``, ``sigma1 = |(E,H)| + |(F,G)|``
    and ``sigma2 = |det| / sigma1`` (more accurate than ``||(E,H)| - |(F,G)||``).
    NaN rows stay NaN.
    """
    out = _compiled("singular_values", J) if J.dtype == np.float64 and J.ndim == 3 and J.shape[1:] == (2, 2) else None
    if out is not None:
        return out
    p, q, r, s = J[:, 0, 0], J[:, 0, 1], J[:, 1, 0], J[:, 1, 1]
    s1 = np.hypot((p + s) / 2, (r - q) / 2) + np.hypot((p - s) / 2, (r + q) / 2)
    det = p * s - q * r
    with np.errstate(divide="ignore", invalid="ignore"):
        s2 = np.where(s1 > 0, np.abs(det) / s1, 0.0)
    s2 = np.where(np.isnan(s1), np.nan, np.minimum(s2, s1))
    return s1, s2, det


def _compiled(name: str, *args):
    """``name(*args)`` of :mod:`.jacobian_kernel` (the numpy code's bits, in one pass per face), or None
    where kernels are off, numba is missing or it cannot compile it (then the numpy code runs)."""
    from ..geometry.jit import kernel

    fn = kernel("artuv_bench.metrics.jacobian_kernel", name)
    if fn is None:
        return None
    from numba.core.errors import NumbaError
    try:
        return fn(*args)
    except NumbaError:
        return None


def mesh_jacobians(mesh) -> tuple[np.ndarray, np.ndarray]:
    """:func:`face_jacobians` of a :class:`~artuv_bench.geometry.mesh.Mesh` with corner UVs."""
    return face_jacobians(mesh.V[mesh.F], mesh.corner_uv)
