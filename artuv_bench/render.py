"""Rasterising UV layouts: silhouettes and faces coloured by 3D normal (numpy, vectorised)."""
from __future__ import annotations

import numpy as np

from .geometry import face_normals

STYLES = ("silhouette", "normals")


def frame(*layouts: np.ndarray, resolution: int, margin_px: int = 0) -> tuple[np.ndarray, float]:
    """A square frame around all layouts: ``(origin (2,), pixels per UV unit)``."""
    pts = np.concatenate(layouts)
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    side = float((hi - lo).max()) or 1.0
    scale = (resolution - 2 * margin_px) / side
    origin = (lo + hi) / 2 - (resolution / 2) / scale
    return origin, scale


def rasterize(px: np.ndarray, resolution: int, eps: float = 1e-6) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Pixels whose centres lie in each triangle (edges inclusive, ``eps`` in pixels).

    ``px : (m, 3, 2)`` triangle corners in pixel units (x right, y down).
    Returns ``(face (k,), row (k,), col (k,))``, faces in ascending order, so a
    later face paints over an earlier one.  Vectorised over all pixels of all
    triangles' bounding boxes; either winding is accepted.
    """
    lo = np.clip(np.ceil(px.min(axis=1) - 0.5 - eps), 0, resolution - 1).astype(np.int64)
    hi = np.clip(np.floor(px.max(axis=1) - 0.5 + eps), -1, resolution - 1).astype(np.int64)
    w = np.maximum(hi[:, 0] - lo[:, 0] + 1, 0)
    h = np.maximum(hi[:, 1] - lo[:, 1] + 1, 0)
    n = w * h
    face = np.repeat(np.arange(len(px)), n)
    if len(face) == 0:
        return face, face, face
    k = np.arange(len(face)) - np.repeat(np.cumsum(n) - n, n)
    col = lo[face, 0] + k % w[face]
    row = lo[face, 1] + k // w[face]
    p = np.column_stack([col + 0.5, row + 0.5])
    a, b, c = px[face, 0], px[face, 1], px[face, 2]

    def edge(u, v):
        return (v[:, 0] - u[:, 0]) * (p[:, 1] - u[:, 1]) - (v[:, 1] - u[:, 1]) * (p[:, 0] - u[:, 0])

    e0, e1, e2 = edge(a, b), edge(b, c), edge(c, a)
    scale = np.maximum(np.abs(np.stack([e0, e1, e2])).max(axis=0), 1.0)
    tol = eps * scale
    inside = ((e0 >= -tol) & (e1 >= -tol) & (e2 >= -tol)) | ((e0 <= tol) & (e1 <= tol) & (e2 <= tol))
    return face[inside], row[inside], col[inside]


def render_uv(UV: np.ndarray, F: np.ndarray, resolution: int, *, style: str = "silhouette",
              V: np.ndarray | None = None, origin: np.ndarray | None = None,
              scale: float | None = None, colours: np.ndarray | None = None) -> np.ndarray:
    """Render a UV layout to ``(r, r) float`` (silhouette, 0/1) or ``(r, r, 3) float`` (normals, 0..1).

    A pixel is covered when its centre lies in a triangle.  ``normals`` colours
    each face by its 3D normal (``V`` required), as the paper's figures do;
    ``colours (m, 3)`` in 0..1 overrides the colours.  Row 0 is the top (v up).
    """
    if origin is None or scale is None:
        origin, scale = frame(UV, resolution=resolution)
    px = (UV - origin) * scale
    px[:, 1] = resolution - px[:, 1]
    face, row, col = rasterize(px[F], resolution)
    if style == "silhouette":
        img = np.zeros((resolution, resolution))
        img[row, col] = 1.0
        return img
    if style == "normals":
        if colours is None:
            if V is None:
                raise ValueError("style 'normals' needs the 3D vertices V")
            colours = face_normals(V, F) * 0.5 + 0.5
        img = np.zeros((resolution, resolution, 3))
        img[row, col] = colours[face]
        return img
    raise ValueError(f"unknown render style {style!r}; choose from {STYLES}")
