"""The SSIM map of a stack of image pairs, compiled (numba): scikit-image's value, bit for bit.

:func:`ssim_maps` computes, for each pair ``(X[k], Y[k])``, what
:func:`artuv_bench.metrics.similarity._ssim_map` computes with scipy and numpy (and that is
scikit-image's ``structural_similarity(..., full=True)`` map, operation for operation):

- the five uniform filters (``x``, ``y``, ``x * x``, ``y * y``, ``x * y``) as scipy's
  ``uniform_filter`` does them: a 1-D filter along axis 0, then along axis 1; each 1-D filter a
  running sum over the line extended by ``mode = "reflect"`` (``d c b | a b c d | d c b``), the
  first window summed left to right, then ``tmp += in[i + size - 1] - in[i - 1]``, each output
  ``tmp / size`` (scipy's ``NI_UniformFilter1D``);
- the map, with scikit-image's operations in scikit-image's order.

Same operations on the same doubles give the same doubles: numba is not asked for fast-math, so
nothing is reassociated or fused (no FMA).  ``tests/test_align_score.py`` checks the kernel against
scipy and numpy on random, binary and real images.  It is only a faster path: without numba
(or where it cannot compile), :mod:`.similarity` computes the same values with scipy.

The kernel allocates its five filtered images once per call and fills them pair by pair, and the
axis-0 pass runs across all columns at once (vectorisable): that, not the arithmetic, is what
scipy and numpy spend their time on for images of this size (a few hundred pixels a side).
"""
from __future__ import annotations

import numpy as np

from ..geometry.jit import jit as _jit


def _reflect(r: int, n: int) -> int:
    """scipy's ``reflect`` extension: index ``r`` of a line of ``n`` extended by mirroring (edge repeated)."""
    if r < 0:
        return -r - 1
    if r >= n:
        return 2 * n - 1 - r
    return r


_reflect = _jit(_reflect)


def _filter_axis0(img, out, size, tmp):
    """``uniform_filter1d(img, size, axis=0, mode="reflect")`` into ``out``; ``tmp``: a (w,) buffer."""
    h, w = img.shape
    s1 = size // 2
    for j in range(w):
        tmp[j] = 0.0
    for ll in range(size):
        r = _reflect(ll - s1, h)
        for j in range(w):
            tmp[j] += img[r, j]
    for j in range(w):
        out[0, j] = tmp[j] / size
    for i in range(1, h):
        a = _reflect(i + size - 1 - s1, h)
        b = _reflect(i - 1 - s1, h)
        for j in range(w):
            tmp[j] += img[a, j] - img[b, j]
            out[i, j] = tmp[j] / size


_filter_axis0 = _jit(_filter_axis0)


def _filter_axis1(img, out, size):
    """``uniform_filter1d(img, size, axis=1, mode="reflect")`` into ``out``."""
    h, w = img.shape
    s1 = size // 2
    lo = min(s1 + 1, w)                  # from here on j - 1 - s1 >= 0
    hi = max(w - (size - 1 - s1), lo)     # up to here j + size - 1 - s1 < w
    for i in range(h):
        row = img[i]
        o = out[i]
        tmp = 0.0
        for ll in range(size):
            tmp += row[_reflect(ll - s1, w)]
        o[0] = tmp / size
        for j in range(1, lo):            # the left edge: reflected on the left
            tmp += row[_reflect(j + size - 1 - s1, w)] - row[_reflect(j - 1 - s1, w)]
            o[j] = tmp / size
        for j in range(lo, hi):           # inside: no reflection (the same additions, in the same order)
            tmp += row[j + size - 1 - s1] - row[j - 1 - s1]
            o[j] = tmp / size
        for j in range(max(hi, 1), w):    # the right edge
            tmp += row[_reflect(j + size - 1 - s1, w)] - row[_reflect(j - 1 - s1, w)]
            o[j] = tmp / size


_filter_axis1 = _jit(_filter_axis1)


def _uniform(img, out, size, half, tmp):
    """``scipy.ndimage.uniform_filter(img, size)`` (axis 0, then axis 1) into ``out``; ``half``: an image buffer."""
    _filter_axis0(img, half, size, tmp)
    _filter_axis1(half, out, size)


_uniform = _jit(_uniform)


def _squares(x, prod):
    """``prod = x * x``; whether it differs from ``x`` anywhere."""
    h, w = x.shape
    differs = False
    for i in range(h):
        for j in range(w):
            v = x[i, j] * x[i, j]
            prod[i, j] = v
            if v != x[i, j]:
                differs = True
    return differs


_squares = _jit(_squares)


def ssim_maps(X, Y, size, C1, C2, S):
    """``S[k] = _ssim_map(X[k], Y[k], size, data_range)`` for every ``k``; ``X, Y, S (p, h, w)`` float64,
    ``C1 = (0.01 * data_range) ** 2``, ``C2 = (0.03 * data_range) ** 2`` (computed by the caller, as
    scikit-image does)."""
    p, h, w = X.shape
    NP = size * size
    cov_norm = NP / (NP - 1)
    half = np.empty((h, w))
    prod = np.empty((h, w))
    ux = np.empty((h, w))
    uy = np.empty((h, w))
    uxx = np.empty((h, w))
    uyy = np.empty((h, w))
    uxy = np.empty((h, w))
    tmp = np.empty(w)
    for k in range(p):
        x = X[k]
        y = Y[k]
        _uniform(x, ux, size, half, tmp)
        _uniform(y, uy, size, half, tmp)
        # filter(x * x) is filter(x) where x * x == x (a 0/1 silhouette): the same input, the same output
        if _squares(x, prod):
            _uniform(prod, uxx, size, half, tmp)
        else:
            uxx[:, :] = ux
        if _squares(y, prod):
            _uniform(prod, uyy, size, half, tmp)
        else:
            uyy[:, :] = uy
        for i in range(h):
            for j in range(w):
                prod[i, j] = x[i, j] * y[i, j]
        _uniform(prod, uxy, size, half, tmp)
        for i in range(h):
            for j in range(w):
                a = ux[i, j]
                b = uy[i, j]
                ux2 = a * a
                uy2 = b * b
                vx = (uxx[i, j] - ux2) * cov_norm
                vy = (uyy[i, j] - uy2) * cov_norm
                vxy = (uxy[i, j] - a * b) * cov_norm
                A1 = a * 2.0 * b + C1      # 2 * ux * uy + C1, as (2 * ux) * uy
                A2 = vxy * 2.0 + C2
                B1 = ux2 + uy2 + C1
                B2 = vx + vy + C2
                S[k, i, j] = (A1 * A2) / (B1 * B2)


ssim_maps = _jit(ssim_maps)
