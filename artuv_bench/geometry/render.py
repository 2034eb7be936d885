"""Rasterising UV layouts: silhouettes and faces coloured by 3D normal (numpy, vectorised)."""
from __future__ import annotations

import numpy as np

from . import RASTER_EPS, face_normals
from .jit import kernel

#: the compiled span drawing (:mod:`.raster_kernel`; the numpy path without it)
_KERNELS = "artuv_bench.geometry.raster_kernel"

STYLES = ("silhouette", "normals")


def frame(*layouts: np.ndarray, resolution: int, margin_px: int = 0) -> tuple[np.ndarray, float]:
    """A square frame around all layouts: ``(origin (2,), pixels per UV unit)``."""
    pts = np.concatenate(layouts)
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    side = float((hi - lo).max()) or 1.0
    scale = (resolution - 2 * margin_px) / side
    origin = (lo + hi) / 2 - (resolution / 2) / scale
    return origin, scale


def _edges(px: np.ndarray):
    """Counter-clockwise, non-degenerate triangles and their edges as unit-normal lines."""
    px = np.asarray(px, dtype=np.float64)
    e1, e2 = px[:, 1] - px[:, 0], px[:, 2] - px[:, 0]
    cross = e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]
    px = np.where((cross < 0)[:, None, None], px[:, [0, 2, 1]], px)  # one winding for all
    live = np.flatnonzero(cross != 0)
    px = px[live]
    d = px[:, [1, 2, 0]] - px
    length = np.maximum(np.hypot(d[..., 0], d[..., 1]), 1e-300)
    A, B = -d[..., 1] / length, d[..., 0] / length  # A x + B y + C = signed distance in pixels
    C = -(A * px[..., 0] + B * px[..., 1])
    return live, px, A, B, C


def spans(px: np.ndarray, resolution: int, eps: float = RASTER_EPS):
    """Row spans of the pixels whose centres lie in each triangle (edges inclusive, ``eps`` pixels).

    ``px : (m, 3, 2)`` corners in pixel units (x right, y down), either winding.
    Returns ``(face, row, col_start, col_end)`` (end inclusive, possibly empty
    spans dropped), faces ascending.  Vectorised over (triangle, row) pairs.
    """
    live, px, A, B, C = _edges(px)
    y0 = np.clip(np.ceil(px[..., 1].min(axis=1) - 0.5 - eps), 0, resolution).astype(np.int64)
    y1 = np.clip(np.floor(px[..., 1].max(axis=1) - 0.5 + eps), -1, resolution - 1).astype(np.int64)
    h = np.maximum(y1 - y0 + 1, 0)
    rows = kernel(_KERNELS, "span_rows")
    if rows is not None:
        n = int(h.sum())
        face, row, c0, c1 = np.empty(n, np.int64), np.empty(n, np.int64), np.empty(n), np.empty(n)
        k = rows(y0, h, np.ascontiguousarray(A), np.ascontiguousarray(B), np.ascontiguousarray(C), float(eps),
                 int(resolution), face, row, c0, c1)
        return live[face[:k]], row[:k], c0[:k].astype(np.int64), c1[:k].astype(np.int64)
    face = np.repeat(np.arange(len(px)), h)
    row = y0[face] + np.arange(len(face)) - np.repeat(np.cumsum(h) - h, h)
    y = row + 0.5
    lo = np.full(len(face), -np.inf)
    hi = np.full(len(face), np.inf)
    with np.errstate(divide="ignore", invalid="ignore"):
        for e in range(3):
            a, rest = A[face, e], B[face, e] * y + C[face, e] + eps  # a x + rest >= 0
            bound = -rest / a
            lo = np.where(a > 0, np.maximum(lo, bound), lo)
            hi = np.where(a < 0, np.minimum(hi, bound), hi)
            hi = np.where((a == 0) & (rest < 0), -np.inf, hi)
    c0 = np.clip(np.ceil(lo - 0.5), 0, resolution)
    c1 = np.clip(np.floor(hi - 0.5), -1, resolution - 1)
    ok = c1 >= c0
    return live[face[ok]], row[ok], c0[ok].astype(np.int64), c1[ok].astype(np.int64)


def rasterize(px: np.ndarray, resolution: int, eps: float = RASTER_EPS) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Every covered pixel as ``(face (k,), row (k,), col (k,))`` (see :func:`spans`)."""
    return _pixels_of_spans(*spans(px, resolution, eps))


def coverage(px: np.ndarray, resolution: int, eps: float = RASTER_EPS) -> np.ndarray:
    """``(r, r) int``: how many triangles cover each pixel centre (span starts and ends, summed)."""
    _face, row, c0, c1 = spans(px, resolution, eps)
    size = resolution * (resolution + 1)
    diff = (np.bincount(row * (resolution + 1) + c0, minlength=size)
            - np.bincount(row * (resolution + 1) + c1 + 1, minlength=size))
    return np.cumsum(diff.reshape(resolution, resolution + 1)[:, :-1], axis=1)


def silhouette(px: np.ndarray, resolution: int, eps: float = RASTER_EPS) -> np.ndarray:
    """``(r, r) float``: 1 where a pixel centre lies in some triangle, else 0; for a stack
    ``px (k, m, 3, 2)`` of ``k`` layouts, ``(k, r, r)``, all rasterised in one call.

    The covered set of :func:`rasterize`, written as runs: the row spans, as intervals of the
    flattened images, are sorted and merged, and the images are laid out run by run
    (``np.repeat``) instead of pixel by pixel.
    """
    px = np.asarray(px, dtype=np.float64)
    shape = (resolution, resolution) if px.ndim == 3 else (len(px), resolution, resolution)
    face, row, c0, c1 = spans(px.reshape(-1, 3, 2), resolution, eps)  # each triangle on its own
    return _silhouette_of_spans(face // px.shape[-3], row, c0, c1, shape)


def _silhouette_of_spans(layout: np.ndarray, row: np.ndarray, c0: np.ndarray, c1: np.ndarray,
                         shape: tuple) -> np.ndarray:
    """The 0/1 images ``shape`` (``(h, w)`` or ``(k, h, w)``) covered by row spans of layouts ``layout``."""
    h, w = shape[-2:]
    n = int(np.prod(shape))
    if not len(row):
        return np.zeros(shape)
    base = layout * (h * w) + row * w
    start, end = base + c0, base + c1  # flat, end inclusive
    order = np.argsort(start, kind="stable")
    start = start[order]
    reach = np.maximum.accumulate(end[order])  # the furthest pixel covered so far
    first = np.flatnonzero(np.concatenate([[True], start[1:] > reach[:-1] + 1]))  # spans that open a run
    run_start = start[first]
    run_stop = reach[np.append(first[1:] - 1, len(start) - 1)] + 1  # exclusive
    lengths = np.empty(2 * len(first) + 1, dtype=np.int64)  # background, run, background, ..., run, background
    lengths[0] = run_start[0]
    lengths[1::2] = run_stop - run_start
    lengths[2:-1:2] = run_start[1:] - run_stop[:-1]
    lengths[-1] = n - run_stop[-1]
    values = np.zeros(len(lengths))
    values[1::2] = 1.0
    return np.repeat(values, lengths).reshape(shape)


def _pixels_of_spans(face: np.ndarray, row: np.ndarray, c0: np.ndarray, c1: np.ndarray):
    """Every pixel of row spans as ``(face, row, col)``, in the spans' order (as :func:`rasterize`)."""
    n = c1 - c0 + 1
    rep = np.repeat(np.arange(len(face)), n)
    col = c0[rep] + np.arange(len(rep)) - np.repeat(np.cumsum(n) - n, n)
    return face[rep], row[rep], col


def layout_spans(UV: np.ndarray, F: np.ndarray, resolution: int, *, origin: np.ndarray, scale: float):
    """The row spans of every triangle of a stack of layouts ``UV (k, n, 2)`` of the faces ``F`` in the
    frame ``origin, scale``: ``(layout, face, row, col_start, col_end)`` (``face`` within its layout;
    see :func:`spans`), the layouts one after the other, faces ascending within each."""
    UV = np.asarray(UV, dtype=np.float64)
    m = len(F)
    px = (UV - origin) * scale
    px[..., 1] = resolution - px[..., 1]
    face, row, c0, c1 = spans(px[..., F, :].reshape(-1, 3, 2), resolution)
    layout = face // m
    return layout, face - layout * m, row, c0, c1


def draw_spans(layout_span, k: int, F: np.ndarray, styles=STYLES, *, window: tuple[int, int, int, int],
               V: np.ndarray | None = None, colours: np.ndarray | None = None) -> dict:
    """The images of :func:`layout_spans` output, cropped to ``window = (y0, y1, x0, x1)`` (which must
    hold every span): ``{style: (k, h, w[, 3])}``, each pixel what :func:`render_uv` draws there.

    The normals' channels lie channel by channel in memory (the array is a view of ``(3, k, h, w)``), so
    each channel of each layout is one contiguous image."""
    styles = tuple(styles)
    for st in styles:
        if st not in STYLES:
            raise ValueError(f"unknown render style {st!r}; choose from {STYLES}")
    layout, face, row, c0, c1 = layout_span
    y0, y1, x0, x1 = window
    h, w = y1 - y0, x1 - x0
    row, c0, c1 = row - y0, c0 - x0, c1 - x0
    out = {}
    if "silhouette" in styles and "normals" not in styles:
        out["silhouette"] = _silhouette_of_spans(layout, row, c0, c1, (k, h, w))
    if "normals" in styles:
        if colours is None:
            if V is None:
                raise ValueError("style 'normals' needs the 3D vertices V")
            colours = face_normals(V, F) * 0.5 + 0.5
        table = np.zeros((3, len(F) + 1))
        table[:, 1:] = np.asarray(colours, dtype=np.float64).T
        which = np.zeros(k * h * w, dtype=np.int64)  # 0: background, else the face + 1
        img = np.empty((3, k * h * w))
        fill, gather = kernel(_KERNELS, "fill_faces"), kernel(_KERNELS, "gather_rows")
        if fill is not None and gather is not None:
            fill(layout, face, row, c0, c1, h, w, which)
            gather(table, which, img)
        else:
            # every covered pixel, as an index into the k flattened images, in the spans' order (faces
            # ascending within each layout, as render_uv writes them: where faces overlap the last one shows)
            n = c1 - c0 + 1
            rep = np.repeat(np.arange(len(face)), n)
            start = (layout * h + row) * w + c0
            pixel = start[rep] + np.arange(len(rep)) - np.repeat(np.cumsum(n) - n, n)
            which[pixel] = (face + 1)[rep]
            for ch in range(3):
                np.take(table[ch], which, out=img[ch], mode="clip")  # (every index is in range)
        out["normals"] = np.moveaxis(img.reshape(3, k, h, w), 0, -1)
        if "silhouette" in styles:  # the covered pixels are those with a face
            out["silhouette"] = (which != 0).astype(np.float64).reshape(k, h, w)
    return {st: out[st] for st in styles}


def render_layouts(UV: np.ndarray, F: np.ndarray, resolution: int, styles=STYLES, *,
                   V: np.ndarray | None = None, origin: np.ndarray, scale: float,
                   colours: np.ndarray | None = None) -> dict:
    """Several styles of a stack of layouts ``UV (k, n, 2)`` of the same faces, rasterised once.

    Returns ``{style: (k, r, r[, 3])}``, each image exactly what :func:`render_uv` draws for that
    layout and style in the frame ``origin, scale``: the row spans of every triangle of every
    layout are found once (:func:`layout_spans`; :func:`spans` treats each triangle on its own) and
    drawn in each style (:func:`draw_spans`).
    """
    sp = layout_spans(UV, F, resolution, origin=origin, scale=scale)
    return draw_spans(sp, len(UV), F, styles, window=(0, resolution, 0, resolution), V=V, colours=colours)


def render_uv(UV: np.ndarray, F: np.ndarray, resolution: int, *, style: str = "silhouette",
              V: np.ndarray | None = None, origin: np.ndarray | None = None,
              scale: float | None = None, colours: np.ndarray | None = None) -> np.ndarray:
    """Render a UV layout to ``(r, r) float`` (silhouette, 0/1) or ``(r, r, 3) float`` (normals, 0..1).

    A pixel is covered when its centre lies in a triangle.  ``normals`` colours
    each face by its 3D normal (``V`` required), as the paper's figures do;
    ``colours (m, 3)`` in 0..1 overrides the colours.  Row 0 is the top (v up).
    ``UV (k, n, 2)``, layouts of the same faces, gives ``(k, r, r[, 3])`` in one frame
    (silhouettes are rasterised in one call), each image as a single layout's would be.
    """
    if np.ndim(UV) == 3:
        if origin is None or scale is None:
            origin, scale = frame(*UV, resolution=resolution)
        if style != "silhouette":
            return np.stack([render_uv(U, F, resolution, style=style, V=V, origin=origin, scale=scale,
                                       colours=colours) for U in UV])
    elif origin is None or scale is None:
        origin, scale = frame(UV, resolution=resolution)
    px = (UV - origin) * scale
    px[..., 1] = resolution - px[..., 1]
    if style == "silhouette":
        return silhouette(px[..., F, :], resolution)
    face, row, col = rasterize(px[F], resolution)
    if style == "normals":
        if colours is None:
            if V is None:
                raise ValueError("style 'normals' needs the 3D vertices V")
            colours = face_normals(V, F) * 0.5 + 0.5
        img = np.zeros((resolution, resolution, 3))
        img[row, col] = colours[face]
        return img
    raise ValueError(f"unknown render style {style!r}; choose from {STYLES}")
