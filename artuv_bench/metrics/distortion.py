"""Distortion energies from per-face singular values (vectorised over faces).

Common arguments: ``sigma1, sigma2 : (m,) float64`` singular values of the 3D->UV
Jacobian (:func:`.jacobian.singular_values`, ``sigma1 >= sigma2 >= 0``),
``area : (m,) float64`` 3D face areas (the weights), ``valid : (m,) bool``
(:func:`.jacobian.face_jacobians`).  Every mean is over valid faces and weighted
by 3D area; energies that diverge on UV-degenerate faces skip them (see the
package docstring).  Each function returns a float, NaN when no face counts.

Global scale.  ``r = sum A_uv / sum A_3d`` over the faces a metric counts, with
the unsigned UV area ``A_uv = sigma1 sigma2 A_3d``.  Scaling the UV by ``1/sqrt(r)`` makes total
UV area equal total 3D area; it is the same as scaling the mesh to unit 3D area
and the UV to unit UV area.  Scale-free metrics use it.
"""
from __future__ import annotations

import numpy as np

from .definitions import PARTUV_AREA_CLIP, SIGMA_EPS


def _wmean(x: np.ndarray, w: np.ndarray, mask: np.ndarray) -> float:
    """``sum(w x) / sum(w)`` over ``mask``, both sums numpy's pairwise ones: not a BLAS dot, whose bits
    depend on how many threads it splits the sum over (1-2 ulp on meshes of 100k faces)."""
    w = np.where(mask, w, 0.0)
    total = w.sum()
    if not total > 0:
        return float("nan")
    return float((np.where(mask, x, 0.0) * w).sum() / total)


def uv_degenerate(sigma1: np.ndarray, sigma2: np.ndarray) -> np.ndarray:
    """``(m,) bool``: the UV triangle is collapsed (``sigma2 <= SIGMA_EPS * sigma1``, so also ``sigma1 == 0``)."""
    return ~(sigma2 > SIGMA_EPS * sigma1) | ~(sigma1 > 0)


def _live(sigma1, sigma2, valid) -> np.ndarray:
    return valid & ~uv_degenerate(sigma1, sigma2)


def area_ratio(sigma1: np.ndarray, sigma2: np.ndarray, area: np.ndarray, valid: np.ndarray) -> float:
    """``r = sum A_uv / sum A_3d`` over valid faces (NaN without valid area)."""
    a = np.where(valid, area, 0.0)
    if not a.sum() > 0:
        return float("nan")
    return float((np.where(valid, sigma1 * sigma2, 0.0) * a).sum() / a.sum())  # not a BLAS dot (_wmean)


def degenerate_uv_pct(sigma1: np.ndarray, sigma2: np.ndarray, valid: np.ndarray) -> float:
    """% of valid faces that are UV-degenerate."""
    n = int(valid.sum())
    return float(100.0 * (valid & uv_degenerate(sigma1, sigma2)).sum() / n) if n else float("nan")


def distortion(sigma1, sigma2, area, valid, texels: float = 1.0) -> float:
    """ArtUV distortion ``sum A |sigma1 - sigma2| / sum A`` with the UV multiplied by ``texels``.

    On the mesh's raw coordinates: it goes as 1/length of the mesh and linearly in
    the UV unit (``texels``).  The paper's numbers depend on mesh scale and the UV
    unit; with UVs in texel units of a ~1k atlas (``texels=1024``) this is meant to
    reproduce the paper's XAtlas column.  Checked on the FAM meshes of the shared
    data (xatlas 0.0.11 defaults, raw file coordinates) it does so only in order of
    magnitude on some meshes (ogre 0.54 vs 0.66 reported, beast 0.067 vs 0.062,
    cow 2.5 vs 1.9, bimba 19.9 vs 15.4) and not on others (planck 5.2 vs 0.14,
    dragon 3.2 vs 0.22): the paper's mesh versions, scale and xatlas settings are
    unknown, and no single factor fits all rows.  UV-degenerate faces count (finite).
    """
    return texels * _wmean(np.abs(sigma1 - sigma2), area, valid)


def distortion_scale_free(sigma1, sigma2, area, valid) -> float:
    """ArtUV distortion after the global scale (unit 3D area, unit UV area): ``distortion / sqrt(r)``."""
    r = area_ratio(sigma1, sigma2, area, valid)
    return distortion(sigma1, sigma2, area, valid) / np.sqrt(r) if r > 0 else float("nan")


def layout_distortion_scale_free(V: np.ndarray, F: np.ndarray, uv: np.ndarray) -> float:
    """:func:`distortion_scale_free` of one layout ``uv (n, 2)`` of ``V (n, 3)``, ``F (m, 3)``."""
    from ..geometry import triangle_areas_3d
    from .jacobian import face_jacobians, singular_values

    J, valid = face_jacobians(V[F], uv[F])
    s1, s2, _ = singular_values(J)
    return float(distortion_scale_free(s1, s2, triangle_areas_3d(V, F), valid))


def conformal(sigma1, sigma2, area, valid) -> float:
    """Area-weighted mean ``sigma1 / sigma2`` (BFF's quasi-conformal error; 1 = conformal)."""
    live = _live(sigma1, sigma2, valid)
    with np.errstate(divide="ignore", invalid="ignore"):
        return _wmean(sigma1 / sigma2, area, live)


def mips(sigma1, sigma2, area, valid) -> float:
    """Area-weighted mean ``sigma1/sigma2 + sigma2/sigma1`` (>= 2; libigl's CONFORMAL is half)."""
    live = _live(sigma1, sigma2, valid)
    with np.errstate(divide="ignore", invalid="ignore"):
        return _wmean(sigma1 / sigma2 + sigma2 / sigma1, area, live)


def symmetric_dirichlet(sigma1, sigma2, area, valid) -> float:
    """Area-weighted mean ``s1^2 + s1^-2 + s2^2 + s2^-2`` (>= 4) of ``s = sigma / sqrt(r)``.

    The global scale makes total UV area equal total 3D area over the counted
    (non-UV-degenerate) faces (module docstring), so a uniformly scaled isometry scores 4.
    """
    live = _live(sigma1, sigma2, valid)
    r = area_ratio(sigma1, sigma2, area, live)
    if not r > 0:
        return float("nan")
    with np.errstate(divide="ignore", invalid="ignore"):
        a2, b2 = sigma1 ** 2 / r, sigma2 ** 2 / r
        return _wmean(a2 + 1 / a2 + b2 + 1 / b2, area, live)


def area_distortion_log(sigma1, sigma2, area, valid) -> float:
    """Area-weighted mean ``|log(sigma1 sigma2 / r)|`` (0 = equiareal up to the global scale)."""
    live = _live(sigma1, sigma2, valid)
    r = area_ratio(sigma1, sigma2, area, live)
    if not r > 0:
        return float("nan")
    with np.errstate(divide="ignore", invalid="ignore"):
        return _wmean(np.abs(np.log(sigma1 * sigma2 / r)), area, live)


def area_distortion_partuv(sigma1, sigma2, area, valid, labels: np.ndarray) -> float:
    """PartUV area distortion: area-weighted mean of ``min(max(r, 1/r), 10)``.

    ``r = sigma1 sigma2 / r_chart`` with ``r_chart`` the face's chart's total UV
    area over its total 3D area (``labels : (m,) int`` chart of each face).  A
    UV-degenerate face has ``r = 0`` and scores the clip value; faces of a chart
    with zero UV area score the clip value too.
    """
    labels = np.asarray(labels, dtype=np.int64)
    if not valid.any():
        return float("nan")
    a = np.where(valid, area, 0.0)
    n = int(labels.max()) + 1
    uv = np.bincount(labels, np.where(valid, sigma1 * sigma2, 0.0) * a, minlength=n)
    a3 = np.bincount(labels, a, minlength=n)
    with np.errstate(divide="ignore", invalid="ignore"):
        r = sigma1 * sigma2 / (uv / a3)[labels]
        value = np.maximum(r, 1.0 / r)
    value = np.where(np.isfinite(value), np.minimum(value, PARTUV_AREA_CLIP), PARTUV_AREA_CLIP)
    return _wmean(value, area, valid)


def stretch_l2(sigma1, sigma2, area, valid) -> float:
    """Sander's L2 stretch, scale-free: ``sqrt(sum L2^2 A / sum A) * sqrt(r)``.

    The texture->surface map is ``J^-1``; its singular values are
    ``Gamma = 1/sigma2`` and ``gamma = 1/sigma1``, so per face
    ``L2^2 = (Gamma^2 + gamma^2) / 2``.  1 for an isometry (up to global scale).
    """
    live = _live(sigma1, sigma2, valid)
    r = area_ratio(sigma1, sigma2, area, live)
    with np.errstate(divide="ignore", invalid="ignore"):
        m = _wmean(0.5 * (sigma1 ** -2.0 + sigma2 ** -2.0), area, live)
    return float(np.sqrt(m * r))


def stretch_linf(sigma1, sigma2, area, valid) -> float:
    """Sander's Linf stretch, scale-free: ``max_f Gamma_f * sqrt(r)`` with ``Gamma = 1/sigma2``."""
    live = _live(sigma1, sigma2, valid)
    r = area_ratio(sigma1, sigma2, area, live)
    if not live.any():
        return float("nan")
    return float(np.max(1.0 / sigma2[live]) * np.sqrt(r))


def angular_partuv(J: np.ndarray, area: np.ndarray, valid: np.ndarray) -> float:
    """PartUV angular score ``1 - mean |cos(dP/du, dP/dv)|`` (area-weighted; 1 = orthogonal, higher is better).

    ``J : (m, 2, 2)``.  The columns of ``J^-1 = adj(J) / det J`` are ``(s, -r)`` and
    ``(-q, p)`` up to the common factor, so ``|cos| = |p r + q s| / (|(p, q)| |(r, s)|)``:
    the angle between the gradients ``(p, q)`` of u and ``(r, s)`` of v.  It is
    defined without inverting ``J``; a UV-degenerate face has ``|cos| = 1`` (a
    zero gradient counts as 1 too).
    """
    p, q, r, s = J[:, 0, 0], J[:, 0, 1], J[:, 1, 0], J[:, 1, 1]
    with np.errstate(divide="ignore", invalid="ignore"):
        cos = np.abs(p * r + q * s) / (np.hypot(p, q) * np.hypot(r, s))
    cos = np.where(np.isfinite(cos), np.minimum(cos, 1.0), 1.0)
    return 1.0 - _wmean(cos, area, valid)
