"""Rasterising UV layouts (PIL draws the triangles; the frame and colours are ours)."""
from __future__ import annotations

import numpy as np
from PIL import Image, ImageDraw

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


def render_uv(UV: np.ndarray, F: np.ndarray, resolution: int, *, style: str = "silhouette",
              V: np.ndarray | None = None, origin: np.ndarray | None = None,
              scale: float | None = None) -> np.ndarray:
    """Render a UV layout to ``(r, r) float`` (silhouette, 0/1) or ``(r, r, 3) float`` (normals, 0..1).

    ``normals`` colours each face by its 3D normal (``V`` required), as the
    paper's figures do.  Row 0 is the top of the image (v up).
    """
    if origin is None or scale is None:
        origin, scale = frame(UV, resolution=resolution)
    px = (UV - origin) * scale
    px[:, 1] = resolution - px[:, 1]
    tris = px[F]
    if style == "silhouette":
        img = Image.new("L", (resolution, resolution), 0)
        draw = ImageDraw.Draw(img)
        for t in tris:
            draw.polygon([tuple(p) for p in t], fill=255)
        return np.asarray(img, dtype=np.float64) / 255.0
    if style == "normals":
        if V is None:
            raise ValueError("style 'normals' needs the 3D vertices V")
        colours = np.round((face_normals(V, F) * 0.5 + 0.5) * 255).astype(int)
        img = Image.new("RGB", (resolution, resolution), (0, 0, 0))
        draw = ImageDraw.Draw(img)
        for t, c in zip(tris, colours):
            draw.polygon([tuple(p) for p in t], fill=tuple(int(x) for x in c))
        return np.asarray(img, dtype=np.float64) / 255.0
    raise ValueError(f"unknown render style {style!r}; choose from {STYLES}")
