"""Evaluation metrics for UV layouts: one module per family, one registry here.

Every metric takes a :class:`~artuv_bench.mesh.Mesh` with corner UVs
(``V (n,3)``, ``F (m,3)``, ``UV (k,2)``, ``FUV (m,3)``; corner ``c`` of face ``f``
has UV ``UV[FUV[f, c]]``).  Islands (charts) are the connected components of
faces joined through edges whose two faces agree in UV at both ends
(:func:`artuv_bench.islands.face_island_labels` on the exactly welded mesh).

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


def compute_metrics(mesh, *, islands: np.ndarray | None = None, texels: float = DEFAULT_TEXELS,
                    names: Iterable[str] | None = None) -> dict[str, float]:
    """Every metric of :data:`METRICS` (or only ``names``) for one mesh with corner UVs.

    ``islands : (m,) int`` face island labels; computed when not given.  Values are
    NaN where undefined (no UVs, no valid faces, zero UV area).  ``texels`` is the
    UV unit of ``distortion`` only.  The overlap and utilization metrics share
    one exact pairwise triangle intersection (shapely STRtree), by far the
    slowest part; ``names`` without them skips it.
    """
    from ..geometry import corner_areas_3d, weld
    from . import distortion as D
    from . import neatness as N
    from . import overlap_metrics as O
    from . import packing as P
    from . import seams as S
    from .jacobian import face_jacobians, singular_values

    wanted = list(METRICS) if names is None else list(names)
    unknown = [n for n in wanted if n not in METRICS]
    if unknown:
        raise KeyError(f"unknown metrics: {unknown}")
    out = {n: float("nan") for n in wanted}
    if mesh.UV is None or len(mesh.UV) == 0 or len(mesh.F) == 0:
        return out
    fam = {METRICS[n].family for n in wanted}
    V, F, UV, FUV = mesh.V, mesh.F, mesh.UV, mesh.FUV
    X, U = V[F], UV[FUV]
    J, valid = face_jacobians(X, U)
    s1, s2, det = singular_values(J)
    area = corner_areas_3d(X)
    need_pos = bool(fam & {"seams", "neatness"}) or islands is None
    pos_id = weld(V)[0][F] if need_pos else None
    keys = None
    if pos_id is not None:
        Uf = np.where(np.isfinite(U), U, 0.0)  # the half-edge keys need finite UVs
        keys = S.halfedge_keys(pos_id, Uf)
    if islands is None:
        islands = S.island_labels(keys[1])  # == islands.face_island_labels(pos_id, Uf), cheaper
    islands = np.unique(np.asarray(islands), return_inverse=True)[1].reshape(-1)  # dense 0..C-1
    vals: dict[str, float] = {}

    if "distortion" in fam:
        vals.update(
            distortion=D.distortion(s1, s2, area, valid, texels),
            distortion_scale_free=D.distortion_scale_free(s1, s2, area, valid),
            conformal=D.conformal(s1, s2, area, valid),
            mips=D.mips(s1, s2, area, valid),
            symmetric_dirichlet=D.symmetric_dirichlet(s1, s2, area, valid),
            area_distortion_log=D.area_distortion_log(s1, s2, area, valid),
            area_distortion_partuv=D.area_distortion_partuv(s1, s2, area, valid, islands),
            stretch_l2=D.stretch_l2(s1, s2, area, valid),
            stretch_linf=D.stretch_linf(s1, s2, area, valid),
            angular_partuv=D.angular_partuv(J, area, valid),
            degenerate_uv_pct=D.degenerate_uv_pct(s1, s2, valid),
        )
    if "overlap" in fam or "packing" in fam:
        pairs = O.uv_overlap_pairs(UV, FUV)
        if "overlap" in fam:
            degenerate = D.uv_degenerate(s1, s2)
            vals.update(
                flipped_pct=O.flipped_pct(det, area, valid, degenerate, islands),
                flipped_pct_raw=O.flipped_pct_raw(det, valid, degenerate),
                overlap_pct=O.overlap_pct(UV, FUV, pairs=pairs),
                overlap_stacked_pct=O.overlap_stacked_pct(UV, FUV, pairs=pairs),
                overlap_pct_within=O.overlap_pct_within(UV, FUV, islands, pairs=pairs),
            )
        if "packing" in fam:
            vals["utilization"] = P.utilization(UV, FUV, pairs=pairs)
    if "seams" in fam:
        vals.update(fragments=S.fragments(islands),
                    seam_length=S.seam_length(X, *keys, area_total=float(area.sum())))
    if "neatness" in fam:
        rects = N.chart_rectangles(U, islands)
        vals.update(boundary_axis_alignment=N.boundary_axis_alignment(pos_id, U, islands, keys=keys, rects=rects),
                    boundary_axis_alignment_uv=N.boundary_axis_alignment(
                        pos_id, U, islands, keys=keys, rects=(np.zeros_like(rects[0]),) + tuple(rects[1:])),
                    rectangularity=N.rectangularity(U, islands, rects=rects))
    for n in wanted:
        out[n] = float(vals[n])
    return out


__all__ = ["METRICS", "MetricInfo", "compute_metrics", "SIGMA_EPS", "PARTUV_AREA_CLIP", "AXIS_TOL_DEG",
           "OVERLAP_REL_TOL", "DEFAULT_TEXELS"]


def _union(*registries: dict) -> dict:
    """One registry of every metric: a name defined twice is an error."""
    from ..registry import unique

    return unique([info for reg in registries for info in reg.values()], "metric")


from .run_metrics import RUN_METRICS  # noqa: E402  (it uses MetricInfo from above)

#: every metric name a result row may carry, with its direction and description
ALL_METRICS = _union(METRICS, RUN_METRICS)
