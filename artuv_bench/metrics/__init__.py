"""Evaluation metrics for UV layouts: one module per family, one registry here.

Every metric takes a :class:`~artuv_bench.geometry.mesh.Mesh` with corner UVs
(``V (n,3)``, ``F (m,3)``, ``UV (k,2)``, ``FUV (m,3)``; corner ``c`` of face ``f``
has UV ``UV[FUV[f, c]]``).  Islands (charts) are the connected components of
faces joined through edges whose two faces agree in UV at both ends
(:func:`artuv_bench.geometry.islands.face_island_labels` on the exactly welded mesh).

Families (modules, imported only when used):

``jacobian``         per-face Jacobian of the 3D->UV map, singular values, validity
``distortion``       distortion (ArtUV), conformal, MIPS, symmetric Dirichlet, area, stretch, angle
``overlap_metrics``  flipped faces, overlapped UV area
``packing``          utilization of the unit square
``seams``            fragments (island count), seam length
``neatness``         proxies for "artist-level": boundary axis alignment, rectangularity
``seam_quality``     predicted seams against reference seams (precision, recall, F1, charts); it
                     compares seam sets, not layouts, so it is not in :data:`METRICS`

Which faces count (the same rule everywhere):

* a face is *valid* when its 3D triangle is not degenerate and all its corners
  are finite (:func:`jacobian.face_jacobians`);
* a valid face is *UV-degenerate* when ``sigma2 <= SIGMA_EPS * sigma1``.  Energies
  that diverge there (conformal, MIPS, symmetric Dirichlet, log area, Sander
  stretch) skip such faces and ``degenerate_uv_pct`` reports how many there are;
  bounded ones (``distortion``, ``area_distortion_partuv``, ``angular_partuv``)
  give them their limiting value.

Importing this package imports numpy only; nothing is computed or written.
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from typing import Iterable

import numpy as np

from .definitions import (AXIS_TOL_DEG, DEFAULT_TEXELS, OVERLAP_REL_TOL, PARTUV_AREA_CLIP,  # noqa: F401
                          SIGMA_EPS, MetricInfo)


def _m(name: str, higher: bool, unit: str, family: str, description: str) -> tuple[str, MetricInfo]:
    return name, MetricInfo(name, higher, unit, description, family)


METRICS: dict[str, MetricInfo] = dict([
    _m("distortion", False, "texel/mesh unit", "distortion",
       "ArtUV: sum A|s1-s2| / sum A over faces (A = 3D area), raw mesh coordinates, UV times `texels`. "
       "The paper's numbers depend on mesh scale and the UV unit; UVs in texel units of a ~1k atlas "
       "is the unit meant to reproduce the paper's XAtlas column (see distortion.distortion)."),
    _m("distortion_scale_free", False, "", "distortion",
       "ArtUV distortion after scaling the mesh to unit 3D area and the UV to unit UV area."),
    _m("conformal", False, "", "distortion", "area-weighted mean of s1/s2 (>= 1; 1 = conformal)"),
    _m("mips", False, "", "distortion", "area-weighted mean of s1/s2 + s2/s1 (>= 2)"),
    _m("symmetric_dirichlet", False, "", "distortion",
       "area-weighted mean of s1^2 + s1^-2 + s2^2 + s2^-2 (>= 4) after one global UV scale that makes "
       "total UV area equal total 3D area"),
    _m("area_distortion_log", False, "", "distortion",
       "area-weighted mean |log(s1 s2 / r)|, r = total UV area / total 3D area (0 = equiareal)"),
    _m("area_distortion_partuv", False, "", "distortion",
       "PartUV: per face r = s1 s2 / (its chart's UV/3D area ratio), max(r, 1/r) clipped at 10, "
       "area-weighted mean (>= 1)"),
    _m("stretch_l2", False, "", "distortion",
       "Sander L2 stretch of the texture->surface map, times sqrt(total UV area / total 3D area) (>= 1)"),
    _m("stretch_linf", False, "", "distortion",
       "Sander Linf stretch (max over faces of 1/s2), times sqrt(total UV area / total 3D area) (>= 1)"),
    _m("angular_partuv", True, "", "distortion",
       "PartUV: 1 - area-weighted mean |cos| of the angle between dP/du and dP/dv (1 = orthogonal)"),
    _m("degenerate_uv_pct", False, "%", "distortion",
       "% of valid faces whose UV triangle is degenerate (s2 <= SIGMA_EPS s1)"),
    _m("flipped_pct", False, "%", "overlap",
       "% of valid faces whose UV winding is opposite to their chart's dominant winding"),
    _m("flipped_pct_raw", False, "%", "overlap",
       "% of valid faces with det J < 0 (clockwise in UV), mirrored charts included"),
    _m("overlap_pct", False, "%", "overlap",
       "% of the used UV area (the union of the UV triangles) covered by two or more triangles; at most 100"),
    _m("overlap_stacked_pct", False, "%", "overlap",
       "stacking ratio: sum of pairwise UV intersection areas (all pairs) / total UV area x 100; a region "
       "covered k times counts k(k-1)/2 times, so reused islands exceed 100"),
    _m("overlap_pct_within", False, "%", "overlap",
       "as overlap_pct, only pairs of faces in the same island"),
    _m("utilization", True, "%", "packing",
       "area of the union of the UV triangles inside [0,1]^2 x 100 (multiply covered area counted once)"),
    _m("fragments", False, "islands", "seams", "number of UV islands"),
    _m("seam_length", False, "", "seams",
       "total 3D length of seam edges (interior mesh edges whose faces disagree in UV) / sqrt(area/pi)"),
    _m("boundary_axis_alignment", True, "", "neatness",
       "proxy: per chart, UV-length share of boundary edges within 5 deg of u or v after rotating the "
       "chart to its minimum-area bounding rectangle; mean over charts weighted by chart UV area"),
    _m("boundary_axis_alignment_uv", True, "", "neatness",
       "orientation-aware proxy: as boundary_axis_alignment, but against the u and v axes of the layout as "
       "returned (before packing): a chart tidy but turned by 30 deg scores low"),
    _m("rectangularity", True, "", "neatness",
       "proxy: per chart, UV area / area of its minimum-area bounding rectangle (<= 1); mean over "
       "charts weighted by chart UV area"),
])


class Surface:
    """The 3D terms of a mesh that every layout of it shares, each computed once, on first use:
    ``X (m, 3, 3)`` corner positions, ``area (m,)`` 3D face areas and ``pos_id (m, 3) int64``
    exactly welded vertex ids.  Pass one to :func:`compute_metrics` for several layouts of the
    same ``V``, ``F`` (the layout as returned and the packed one) to weld and measure once.
    """

    def __init__(self, V: np.ndarray, F: np.ndarray):
        self.V, self.F = V, F

    def matches(self, V: np.ndarray, F: np.ndarray) -> bool:
        """Whether ``V``, ``F`` are this surface's arrays or bit-for-bit equal to them."""
        def same(a, b):
            return a is b or (a.shape == b.shape and a.dtype == b.dtype and a.tobytes() == b.tobytes())
        return same(self.V, V) and same(self.F, F)

    @cached_property
    def X(self) -> np.ndarray:
        return self.V[self.F]

    @cached_property
    def frames(self) -> tuple:
        """:func:`.jacobian.triangle_frames` of ``X``."""
        from .jacobian import triangle_frames
        return triangle_frames(self.X)

    @cached_property
    def area(self) -> np.ndarray:
        return 0.5 * self.frames[3]

    @cached_property
    def pos_id(self) -> np.ndarray:
        from ..geometry import weld
        return weld(self.V)[0][self.F]


class _Layout:
    """The intermediate arrays of one layout, each computed once, on first use (so a metric
    subset computes only what it reads)."""

    def __init__(self, mesh, surface: Surface, islands):
        self.surface, self.UV, self.FUV = surface, mesh.UV, mesh.FUV
        self._given = islands

    @cached_property
    def U(self) -> np.ndarray:
        return self.UV[self.FUV]

    @cached_property
    def jacobians(self):
        from .jacobian import face_jacobians
        return face_jacobians(self.surface.X, self.U, frames=self.surface.frames)

    @cached_property
    def sv(self):
        from .jacobian import singular_values
        return singular_values(self.jacobians[0])

    @cached_property
    def keys(self):
        from . import seams as S
        U = self.U  # the half-edge keys need finite UVs
        Uf = U if U.dtype == np.float64 and self.finite.all() else np.where(np.isfinite(U), U, 0.0)
        return S.halfedge_keys(self.surface.pos_id, Uf, uvid=self.uvid if self.finite.all() else None)

    @cached_property
    def finite(self) -> np.ndarray:
        from ..geometry import rows_all
        return rows_all(np.isfinite(self.U))

    @cached_property
    def uvid(self) -> np.ndarray:
        """:func:`.seams.corner_uv_ids` of the corner UVs (used when they are all finite)."""
        from . import seams as S
        return S.indexed_uv_ids(self.UV, self.FUV)

    @cached_property
    def islands(self) -> np.ndarray:
        from . import seams as S
        if self._given is None:  # == islands.face_island_labels, dense 0..C-1 already
            return S.island_labels(self.keys[1])
        return np.unique(np.asarray(self._given), return_inverse=True)[1].reshape(-1)  # dense 0..C-1

    @cached_property
    def signed_uv_areas(self) -> np.ndarray:
        from ..geometry import signed_areas_2d
        return signed_areas_2d(self.UV, self.FUV)

    @cached_property
    def uv_areas(self) -> np.ndarray:  # == overlap_metrics.uv_areas
        return np.abs(self.signed_uv_areas)

    @cached_property
    def pairs(self):
        from . import overlap_metrics as O
        return O.uv_overlap_pairs(self.UV, self.FUV, signed=self.signed_uv_areas)


def compute_metrics(mesh, *, islands: np.ndarray | None = None, texels: float = DEFAULT_TEXELS,
                    names: Iterable[str] | None = None, surface: Surface | None = None) -> dict[str, float]:
    """Every metric of :data:`METRICS` (or only ``names``) for one mesh with corner UVs.

    ``islands : (m,) int`` face island labels; computed when not given.  Values are
    NaN where undefined (no UVs, no valid faces, zero UV area).  ``texels`` is the
    UV unit of ``distortion`` only.  The overlap and utilization metrics share
    one exact pairwise triangle intersection (:func:`.overlap_metrics.uv_overlap_pairs`),
    by far the slowest part; ``names`` without them skips it, and every other
    intermediate (welding, half-edge keys, islands, chart rectangles) is computed
    only when a requested metric reads it.  ``surface``: a :class:`Surface` of
    ``mesh.V``, ``mesh.F`` shared with other layouts of the same mesh.
    """
    from . import distortion as D
    from . import neatness as N
    from . import overlap_metrics as O
    from . import utilization as P
    from . import seams as S

    wanted = list(METRICS) if names is None else list(names)
    unknown = [n for n in wanted if n not in METRICS]
    if unknown:
        raise KeyError(f"unknown metrics: {unknown}")
    out = {n: float("nan") for n in wanted}
    if mesh.UV is None or len(mesh.UV) == 0 or len(mesh.F) == 0:
        return out
    if surface is None:
        surface = Surface(mesh.V, mesh.F)
    elif not surface.matches(mesh.V, mesh.F):
        raise ValueError("surface is not of this mesh's V and F")
    want = set(wanted)
    L = _Layout(mesh, surface, islands)
    UV, FUV, area = mesh.UV, mesh.FUV, surface.area
    vals: dict[str, float] = {}

    def put(name: str, fn) -> None:
        if name in want:
            vals[name] = fn()

    if want & {n for n, m in METRICS.items() if m.family == "distortion"}:
        J, valid = L.jacobians
        s1, s2, _ = L.sv
        put("distortion", lambda: D.distortion(s1, s2, area, valid, texels))
        put("distortion_scale_free", lambda: D.distortion_scale_free(s1, s2, area, valid))
        put("conformal", lambda: D.conformal(s1, s2, area, valid))
        put("mips", lambda: D.mips(s1, s2, area, valid))
        put("symmetric_dirichlet", lambda: D.symmetric_dirichlet(s1, s2, area, valid))
        put("area_distortion_log", lambda: D.area_distortion_log(s1, s2, area, valid))
        put("area_distortion_partuv", lambda: D.area_distortion_partuv(s1, s2, area, valid, L.islands))
        put("stretch_l2", lambda: D.stretch_l2(s1, s2, area, valid))
        put("stretch_linf", lambda: D.stretch_linf(s1, s2, area, valid))
        put("angular_partuv", lambda: D.angular_partuv(J, area, valid))
        put("degenerate_uv_pct", lambda: D.degenerate_uv_pct(s1, s2, valid))
    if want & {"flipped_pct", "flipped_pct_raw"}:
        valid = L.jacobians[1]
        s1, s2, det = L.sv
        degenerate = D.uv_degenerate(s1, s2)
        put("flipped_pct", lambda: O.flipped_pct(det, area, valid, degenerate, L.islands))
        put("flipped_pct_raw", lambda: O.flipped_pct_raw(det, valid, degenerate))
    put("overlap_pct", lambda: O.overlap_pct(UV, FUV, pairs=L.pairs, areas=L.uv_areas))
    put("overlap_stacked_pct", lambda: O.overlap_stacked_pct(UV, FUV, pairs=L.pairs, areas=L.uv_areas))
    put("overlap_pct_within", lambda: O.overlap_pct_within(UV, FUV, L.islands, pairs=L.pairs, areas=L.uv_areas))
    put("utilization", lambda: P.utilization(UV, FUV, pairs=L.pairs, areas=L.uv_areas, corner_uv=L.U))
    put("fragments", lambda: S.fragments(L.islands))
    put("seam_length", lambda: S.seam_length(surface.X, *L.keys, area_total=float(area.sum())))
    if want & {"boundary_axis_alignment", "boundary_axis_alignment_uv", "rectangularity"}:
        uvid = L.uvid if L.finite.all() else None
        rects = N.chart_rectangles(L.U, L.islands, uvid=uvid, areas=L.uv_areas)
        if want & {"boundary_axis_alignment", "boundary_axis_alignment_uv"}:
            edges = N.boundary_edges(surface.pos_id, L.U, L.islands, keys=L.keys)
            put("boundary_axis_alignment", lambda: N.boundary_axis_alignment(
                surface.pos_id, L.U, L.islands, keys=L.keys, rects=rects, edges=edges))
            put("boundary_axis_alignment_uv", lambda: N.boundary_axis_alignment(
                surface.pos_id, L.U, L.islands, keys=L.keys, rects=(np.zeros_like(rects[0]),) + tuple(rects[1:]),
                edges=edges))
        put("rectangularity", lambda: N.rectangularity(L.U, L.islands, rects=rects))
    for n in wanted:
        out[n] = float(vals[n])
    return out


__all__ = ["METRICS", "MetricInfo", "Surface", "compute_metrics", "SIGMA_EPS", "PARTUV_AREA_CLIP", "AXIS_TOL_DEG",
           "OVERLAP_REL_TOL", "DEFAULT_TEXELS"]


def _union(*registries: dict) -> dict:
    """One registry of every metric: a name defined twice is an error."""
    from ..registry import unique

    return unique([info for reg in registries for info in reg.values()], "metric")


from .run_metrics import RUN_METRICS  # noqa: E402  (it uses MetricInfo from above)

#: every metric name a result row may carry, with its direction and description
ALL_METRICS = _union(METRICS, RUN_METRICS)
