"""Similarity of two UV layouts of one chart: the placement (alignment) and the rendered SSIM.

Used by the curation's score stage (Minimum Stretch against the artist UV) and by the evaluation's
artist proxies (a method's chart against the artist's).  See :func:`placed` for the alignments and
:func:`ssim_score` for the score; :func:`structural_similarity` gives scikit-image's value bit for
bit but filters only the bounding box of the drawn pixels.
"""
from __future__ import annotations

import numpy as np

from ..geometry.align import align, box_angle, quarter_turn_nearest
from ..geometry.jit import kernel
from ..geometry.render import draw_spans, frame, layout_spans


def ssim_kernel():
    """The compiled :func:`~artuv_bench.metrics.ssim_kernel.ssim_maps`, or ``None`` (numba missing or
    unusable, or switched off by ``ARTUV_BENCH_NUMBA=0``: :mod:`artuv_bench.geometry.jit`): then
    scipy and numpy compute the same values."""
    return kernel("artuv_bench.metrics.ssim_kernel", "ssim_maps")


def ssim_maps(X: np.ndarray, Y: np.ndarray, win_size: int, data_range: float) -> np.ndarray:
    """``np.stack([_ssim_map(x, y, win_size, data_range) for x, y in zip(X, Y)])`` for float64 stacks
    ``X, Y (p, h, w)``: by the compiled kernel when there is one (:func:`ssim_kernel`), bit for bit."""
    compiled = ssim_kernel()
    if compiled is None or X.dtype != np.float64 or Y.dtype != np.float64 or min(X.shape[1:], default=0) < 1:
        return np.stack([_ssim_map(np.ascontiguousarray(x), np.ascontiguousarray(y), win_size, data_range)
                         for x, y in zip(X, Y)]) if len(X) else np.empty(X.shape)
    S = np.empty(X.shape)
    compiled(X, Y, int(win_size), (0.01 * data_range) ** 2, (0.03 * data_range) ** 2, S)
    return S


def _ssim_map(x: np.ndarray, y: np.ndarray, win_size: int, data_range: float, K1: float = 0.01,
              K2: float = 0.03) -> np.ndarray:
    """scikit-image's SSIM map (uniform window, sample covariance), operation for operation.

    Two shortcuts keep every value: ``filter(x * x)`` is ``filter(x)`` when ``x * x == x``
    (a 0/1 silhouette), and ``ux * ux`` (in ``vx``) and ``ux ** 2`` (in ``B1``) are one product.
    """
    from scipy.ndimage import uniform_filter

    NP = win_size ** x.ndim
    cov_norm = NP / (NP - 1)
    ux = uniform_filter(x, size=win_size)
    uy = uniform_filter(y, size=win_size)
    xx, yy = x * x, y * y
    uxx = ux if np.array_equal(xx, x) else uniform_filter(xx, size=win_size)
    uyy = uy if np.array_equal(yy, y) else uniform_filter(yy, size=win_size)
    uxy = uniform_filter(np.multiply(x, y, out=xx), size=win_size)  # (xx's buffer reused)
    ux2, uy2 = ux * ux, uy * uy
    vx = uxx - ux2       # vx = cov_norm * (uxx - ux * ux)
    vx *= cov_norm
    vy = uyy - uy2
    vy *= cov_norm
    vxy = ux * uy        # vxy = cov_norm * (uxy - ux * uy)
    np.subtract(uxy, vxy, out=vxy)
    vxy *= cov_norm
    R = data_range
    C1 = (K1 * R) ** 2
    C2 = (K2 * R) ** 2
    A1 = ux              # A1 = 2 * ux * uy + C1 (ux, and uxx if it is ux, are not needed after this)
    A1 *= 2
    A1 *= uy
    A1 += C1
    A2 = vxy             # A2 = 2 * vxy + C2
    A2 *= 2
    A2 += C2
    B1 = ux2             # B1 = ux ** 2 + uy ** 2 + C1
    B1 += uy2
    B1 += C1
    B2 = vx              # B2 = vx + vy + C2
    B2 += vy
    B2 += C2
    B1 *= B2             # D = B1 * B2
    A1 *= A2
    A1 /= B1             # S = (A1 * A2) / D
    return A1


def structural_similarity(im1: np.ndarray, im2: np.ndarray, *, data_range: float,
                          channel_axis: int | None = None, win_size: int = 7) -> float:
    """``skimage.metrics.structural_similarity(im1, im2, data_range=..., channel_axis=..., win_size=...)``
    bit for bit, for images that are 0 outside a small part (renders on a blank background).

    scipy's uniform filter is a running sum along each axis in turn: along a line it stays
    exactly 0 until the window meets a nonzero pixel and, once the window has passed the last
    one, it keeps its last value to the end of the line.  So the filtered images, filtered on
    the bounding box of the nonzero pixels of both images grown by ``win_size // 2 + 1`` pixels,
    are exactly 0 above and left of the box and repeat the box's last row and column below
    and right of it (the box's own edges see only zeros, as the full image does there).  The SSIM
    map is elementwise in the filtered images: it is exactly 1 where they are 0, and repeats
    the box's edges below and right.  The map is rebuilt at full size and averaged as
    scikit-image does, so the mean is the same sum in the same order.  Images without that
    room, or not float64, go to scikit-image itself.
    """
    def skimage_ssim(*args, **kw):
        from skimage.metrics import structural_similarity
        return structural_similarity(*args, **kw)

    if channel_axis is not None:  # as scikit-image: channel by channel, then the channels' mean
        im1, im2 = np.moveaxis(im1, channel_axis, -1), np.moveaxis(im2, channel_axis, -1)
        if im1.shape != im2.shape:
            return skimage_ssim(im1, im2, data_range=data_range, channel_axis=-1, win_size=win_size)
        mssim = np.empty(im1.shape[-1], dtype=np.float64)
        for ch in range(len(mssim)):
            mssim[ch] = structural_similarity(im1[..., ch], im2[..., ch], data_range=data_range,
                                              win_size=win_size)
        return mssim.mean()
    reference = lambda: skimage_ssim(im1, im2, data_range=data_range, win_size=win_size)  # noqa: E731
    if (im1.ndim != 2 or im1.shape != im2.shape or im1.dtype != np.float64 or im2.dtype != np.float64
            or win_size % 2 != 1 or min(im1.shape) < win_size):
        return reference()
    pad = (win_size - 1) // 2
    drawn = im1 != 0
    drawn |= im2 != 0
    rows, cols = np.flatnonzero(drawn.any(axis=1)), np.flatnonzero(drawn.any(axis=0))
    if not len(rows):  # nothing drawn: the map is all ones
        S = np.ones(im1.shape)
        return S[pad:S.shape[0] - pad, pad:S.shape[1] - pad].mean(dtype=np.float64)  # as crop(S, pad).mean(...)
    window = _grown_box(rows[0], rows[-1], cols[0], cols[-1], im1.shape, win_size)
    if window is None:
        return reference()
    y0, y1, x0, x1 = window
    box = ssim_maps(im1[None, y0:y1, x0:x1], im2[None, y0:y1, x0:x1], win_size, data_range)
    return _box_means(box, im1.shape, window, pad)[0]


def structural_similarities(pairs, *, data_range: float, win_size: int = 7) -> list:
    """``[structural_similarity(a, b, data_range=..., win_size=...) for a, b in pairs]``, bit for bit,
    for pairs of images drawn from one coverage (the channels and styles of two renders): one box for all.

    Each pair's filtered images are exact on any box that holds its drawn pixels grown by
    ``win_size // 2 + 1`` (see :func:`structural_similarity`), so every pair is computed on the
    union of the pairs' boxes; a pair with nothing drawn gets an all-ones map, which
    is what the full images give.  When that box is too small, each pair goes to
    :func:`structural_similarity` on its own.
    """
    pad = (win_size - 1) // 2
    shape = pairs[0][0].shape if pairs else None
    one_by_one = lambda: [structural_similarity(a, b, data_range=data_range, win_size=win_size)  # noqa: E731
                          for a, b in pairs]
    if not pairs or any(a.ndim != 2 or a.shape != shape or b.shape != shape or a.dtype != np.float64
                        or b.dtype != np.float64 for a, b in pairs) or win_size % 2 != 1 or min(shape) < win_size:
        return one_by_one()
    drawn = np.zeros(shape, dtype=bool)
    for a, b in pairs:
        drawn |= a != 0
        drawn |= b != 0
    rows, cols = np.flatnonzero(drawn.any(axis=1)), np.flatnonzero(drawn.any(axis=0))
    if not len(rows):
        return one_by_one()
    window = _grown_box(rows[0], rows[-1], cols[0], cols[-1], shape, win_size)
    if window is None:
        return one_by_one()
    y0, y1, x0, x1 = window
    boxes = ssim_maps(np.stack([a[y0:y1, x0:x1] for a, _ in pairs]), np.stack([b[y0:y1, x0:x1] for _, b in pairs]),
                      win_size, data_range)
    return _box_means(boxes, shape, window, pad)


def _grown_box(top: int, bottom: int, left: int, right: int, shape: tuple[int, int],
               win_size: int) -> tuple[int, int, int, int] | None:
    """The box of the drawn pixels (rows ``top..bottom``, columns ``left..right``, inclusive) grown by
    ``win_size // 2 + 1`` and clipped to the image, as ``(y0, y1, x0, x1)``; ``None`` when it is
    narrower than the window (no room for the box argument of :func:`structural_similarity`)."""
    pad = (win_size - 1) // 2
    H, W = shape
    y0, y1 = max(int(top) - pad - 1, 0), min(int(bottom) + pad + 2, H)
    x0, x1 = max(int(left) - pad - 1, 0), min(int(right) + pad + 2, W)
    if y1 - y0 < win_size or x1 - x0 < win_size:
        return None
    return y0, y1, x0, x1


def _box_means(boxes: np.ndarray, shape: tuple[int, int], window: tuple[int, int, int, int], pad: int) -> list:
    """The mean SSIM of each full map rebuilt from its box (see :func:`structural_similarity`), as
    scikit-image averages it: the same array, the same crop, the same sum."""
    H, W = shape
    y0, y1, x0, x1 = window
    out = []
    S = np.ones(shape)
    for box in boxes:
        S[y0:y1, x0:x1] = box
        S[y1:, x0:x1] = box[-1]
        S[y0:y1, x1:] = box[:, -1:]
        S[y1:, x1:] = box[-1, -1]
        out.append(S[pad:H - pad, pad:W - pad].mean(dtype=np.float64))  # (the ones outside the box stay)
    return out


#: the SSIM window (scikit-image's default), in pixels
_WIN = 7


def _span_window(layout_span, resolution: int, win_size: int) -> tuple[int, int, int, int] | None:
    """:func:`structural_similarities`' box for images drawn from these spans: every covered pixel of
    every layout, grown by ``win_size // 2 + 1`` and clipped to the image; ``None`` when nothing is
    covered or the box is narrower than the window (then the full images are scored)."""
    _layout, _face, row, c0, c1 = layout_span
    if not len(row) or resolution < win_size:
        return None
    return _grown_box(row.min(), row.max(), c0.min(), c1.max(), (resolution, resolution), win_size)


ALIGNMENTS = ("none", "box", "translate_scale", "quarter", "axis", "rotate", "affine")
SCORE_STYLES = ("silhouette", "normals", "both")


def unit_tile(uv: np.ndarray) -> np.ndarray:
    """Shift a layout by whole texture tiles so its box centre lies in ``[0, 1)^2``.

    A tiling texture repeats every unit, so a whole-tile shift keeps what the island samples;
    it puts islands laid out on other tiles (UDIM-style or repeated textures) where
    ``alignment = "none"`` can see them.
    """
    centre = (uv.min(axis=0) + uv.max(axis=0)) / 2
    return uv - np.floor(centre)


def unit_box(uv: np.ndarray) -> np.ndarray:
    """Translate and uniformly scale a layout into the unit square (its box's longer side = 1)."""
    lo, hi = uv.min(axis=0), uv.max(axis=0)
    side = float((hi - lo).max()) or 1.0
    return (uv - lo) / side + (1.0 - (hi - lo) / side) / 2


def axis_align(source: np.ndarray, target: np.ndarray) -> np.ndarray:
    """Normalised ``source`` turned to its box's axes, then by the quarter turn closest to ``target``.

    What an automatic pipeline does to orientation (packers lay islands along their boxes),
    with the artist's choice among the four box-aligned orientations granted: a layout that
    differs from the artist's only by a box-aligned turn scores as identical.
    """
    from ..geometry.align import normalise

    Q, P = normalise(source), normalise(target)
    return quarter_turn_nearest(Q, P, box_angle(Q))


def placed(uv_unwrap: np.ndarray, uv_artist: np.ndarray, F: np.ndarray, alignment: str,
           allow_reflection: bool, horn=None) -> tuple[np.ndarray, np.ndarray, bool, bool]:
    """The two layouts as compared: ``(artist, unwrap, unit_frame, reflected)``.

    ``none``: the artist UV where the artist put it (whole-tile shifted into the unit square,
    :func:`unit_tile`) and the unwrap as its backend placed it in the unit square (fitted to
    the square by its box, which is what Blender's own packing does to one island);
    ``box``: each layout fitted to the unit square by its own box; ``translate_scale``:
    both centred and scaled to RMS radius 1; ``quarter``: then the unwrap turned by the quarter
    turn closest to the artist's, and no other angle (the orientation as returned counts, up to
    the four orientations of the same box: the orientation-aware artist proxy); ``axis``: then the unwrap turned to its
    minimum-area box's axes and by the quarter turn closest to the artist's
    (:func:`axis_align`); ``rotate``: instead rotated onto the artist UV by any angle (Horn);
    ``affine``: the least-squares affine map of the unwrap onto the artist UV (any rotation,
    mirroring and non-uniform scale or shear: what is left is shape), both then normalised
    by the artist UV's centre and RMS radius.  Mirroring (``allow_reflection``, by winding) applies to every alignment but
    ``none``.  ``unit_frame``: render in the fixed unit-square frame rather than a frame
    fitted around both.  ``horn``: the Horn :func:`~artuv_bench.geometry.align.align` of the same two
    layouts with the same ``allow_reflection``, when the caller has it (not computed again).
    """
    from ..geometry.align import normalise
    from ..geometry import orientation

    if alignment not in ALIGNMENTS:
        raise ValueError(f"unknown score alignment {alignment!r}; choose from {ALIGNMENTS}")
    if alignment == "none":
        return unit_tile(uv_artist), unit_box(uv_unwrap), True, False
    reflected = horn.reflected if horn is not None else \
        bool(allow_reflection and orientation(uv_unwrap, F) * orientation(uv_artist, F) < 0)
    src = uv_unwrap * np.array([-1.0, 1.0]) if reflected else uv_unwrap
    if alignment == "box":
        return unit_box(uv_artist), unit_box(src), True, reflected
    # the Horn alignment's target is the normalised artist UV (the same function of the same float64 array)
    P = horn.target if horn is not None and uv_artist.dtype == np.float64 else normalise(uv_artist)
    if alignment == "translate_scale":
        return P, normalise(src), False, reflected
    if alignment == "affine":
        X = np.c_[uv_unwrap, np.ones(len(uv_unwrap))]
        A, *_ = np.linalg.lstsq(X, uv_artist, rcond=None)
        c = uv_artist.mean(axis=0)
        r = float(np.sqrt(((uv_artist - c) ** 2).sum(axis=1).mean())) or 1.0
        return (uv_artist - c) / r, (X @ A - c) / r, False, False
    if alignment == "axis":  # axis_align(src, uv_artist)
        Q = normalise(src)
        return P, quarter_turn_nearest(Q, P, box_angle(Q)), False, reflected
    if alignment == "quarter":
        return P, quarter_turn_nearest(normalise(src), P), False, reflected
    al = horn if horn is not None else align(uv_unwrap, uv_artist, F, allow_reflection=allow_reflection)
    return al.target, al.source, False, al.reflected


def ssim_score(V: np.ndarray, F: np.ndarray, uv_artist: np.ndarray, uv_unwrap: np.ndarray, *,
               resolution: int = 256, style: str = "silhouette", allow_reflection: bool = True,
               margin_px: int = 4, alignment: str = "rotate", horn=None,
               colours: np.ndarray | None = None) -> dict:
    """Place both layouts (:func:`placed`), render both, SSIM.

    Returns ``ssim`` and, whatever the alignment, the similarity fit of the unwrap onto the
    artist UV: ``l1_aligned`` (mean per-vertex L1 after it, RMS-radius units),
    ``rotation_deg`` (its rotation), ``reflected``.  ``style = "both"`` is the mean of the
    silhouette and the normals SSIM.  ``horn``: the :func:`~artuv_bench.geometry.align.align` of the same two
    layouts with the same ``allow_reflection``, when the caller scores them under several alignments;
    ``colours``: the normals style's face colours, ``face_normals(V, F) * 0.5 + 0.5``, when the caller has them.

    Both layouts are rasterised once (:func:`~artuv_bench.geometry.render.layout_spans`); every style is
    drawn only inside :func:`structural_similarities`' box around the covered pixels
    (:func:`~artuv_bench.geometry.render.draw_spans`) and every SSIM map computed there
    (:func:`ssim_maps`); the values are those of rendering each layout and style with ``render_uv``
    and scoring each with :func:`structural_similarity`, bit for bit.
    """
    if style not in SCORE_STYLES:
        raise ValueError(f"unknown score style {style!r}; choose from {SCORE_STYLES}")
    al = horn if horn is not None else align(uv_unwrap, uv_artist, F, allow_reflection=allow_reflection)
    target, source, unit, _ = placed(uv_unwrap, uv_artist, F, alignment, allow_reflection, horn=al)
    if unit:
        scale = float(resolution - 2 * margin_px)
        origin = np.full(2, -margin_px / scale)
    else:
        origin, scale = frame(source, target, resolution=resolution, margin_px=margin_px)
    styles = ("silhouette", "normals") if style == "both" else (style,)
    UV = np.stack([target, source])
    sp = layout_spans(UV, F, resolution, origin=origin, scale=scale)
    window = _span_window(sp, resolution, _WIN)
    if window is None:  # nothing drawn, or no room for the box: the full images, scored one by one
        images = draw_spans(sp, 2, F, styles, window=(0, resolution, 0, resolution), V=V, colours=colours)
        pairs = []
        for st in styles:
            a, b = images[st]
            pairs += [(a, b)] if a.ndim == 2 else [(a[..., ch], b[..., ch]) for ch in range(a.shape[-1])]
        means = iter(structural_similarities(pairs, data_range=1.0, win_size=_WIN))
    else:  # only the box around the drawn pixels is drawn and filtered (structural_similarities' box)
        images = draw_spans(sp, 2, F, styles, window=window, V=V, colours=colours)
        boxes = []
        for st in styles:  # (layouts, h, w) or (layouts, h, w, 3), the channels apart in memory: no copies
            planes = images[st][None] if images[st].ndim == 3 else np.moveaxis(images[st], -1, 0)  # (ch, 2, h, w)
            boxes += list(ssim_maps(planes[:, 0], planes[:, 1], _WIN, 1.0))
        means = iter(_box_means(boxes, (resolution, resolution), window, (_WIN - 1) // 2))
    values = []
    for st in styles:
        if images[st].ndim == 3:
            values.append(next(means))
        else:  # as structural_similarity(..., channel_axis=-1): the channels' mean
            mssim = np.empty(images[st].shape[-1], dtype=np.float64)
            for ch in range(len(mssim)):
                mssim[ch] = next(means)
            values.append(mssim.mean())
    return {"ssim": float(np.mean(values)), "l1_aligned": al.l1, "rotation_deg": al.angle_deg,
            "reflected": al.reflected}
