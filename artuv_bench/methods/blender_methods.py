"""Blender's unwrappers through ``bpy``: Smart UV Project (full) and Unwrap with the
Angle Based, Conformal and Minimum Stretch solvers (given seams).

The whole mesh becomes one Blender mesh on welded positions; chart boundaries
(the given seam edges) are marked as seams; Blender unwraps and packs
its charts into the unit square; corner UVs are read back per loop.
"""
from __future__ import annotations

import math

import numpy as np

from ..geometry.charts import cut
from ..geometry import UV_COLLAPSED_EXTENT, weld
from ..geometry.mesh import Mesh
from ..solvers import UnwrapError
from ..solvers.blender import operator, uv_operator
from . import BUILTIN, MethodError
from .chart_check import chart_failures


def _run(method, mesh: Mesh, seams: np.ndarray | None, op: str, **kw) -> Mesh:
    """Unwrap, check every chart (:mod:`.chart_check`), retry the broken ones once, record the rest.

    Given seams, a broken chart is unwrapped again alone (a mesh of its own, same solver and
    options) and kept if it passes; Smart Project cuts its own charts, so it is run again
    whole, once.  What is still broken stays in the output as Blender left it and is
    recorded: ``method.stats`` (``blender_charts``, ``blender_charts_retried``,
    ``blender_charts_failed``, run metrics) and ``method.per_chart`` (``check``: the first
    result's reason per chart, ``failed``: the reason left after the retry; saved with the UVs).
    """
    index, welded = weld(mesh.V)
    Fw = index[mesh.F]

    def operate(bpy):
        if op == "smart":
            operator("uv.smart_project", **kw)
        else:
            operator("uv.unwrap", method=op, **kw)

    def unwrap(V, F, s):
        try:
            return uv_operator(V, F, operate, seams=s).reshape(-1, 3, 2)
        except UnwrapError as exc:
            raise MethodError(exc.reason, exc.detail) from None

    corner = unwrap(welded, Fw, seams)
    flat = corner.reshape(-1, 2)
    finite = np.isfinite(flat).all(axis=1)
    if not finite.any() or np.ptp(flat[finite], axis=0).min() <= UV_COLLAPSED_EXTENT:
        raise MethodError("blender_failed", "Blender left the whole layout collapsed or NaN (its unwrap failed)")
    chart_seams = seams if seams is not None else _own_seams(mesh, Fw, corner)
    Fc, vert_of, labels = cut(Fw, len(welded), chart_seams)
    first = chart_failures(welded[vert_of], Fc, labels, corner)
    after = first.copy()
    retried = int((first != "").sum())
    if retried and op == "smart":
        again = unwrap(welded, Fw, None)
        c2 = _own_seams(mesh, Fw, again)
        Fc2, vo2, labels2 = cut(Fw, len(welded), c2)
        second = chart_failures(welded[vo2], Fc2, labels2, again)
        if (second != "").sum() < retried:
            corner, Fc, labels, after = again, Fc2, labels2, second
    elif retried:
        corner = corner.copy()
        for k in np.flatnonzero(first != ""):
            faces = np.flatnonzero(labels == k)
            used, local = np.unique(Fc[faces], return_inverse=True)
            Vk, Fk = welded[vert_of[used]], local.reshape(-1, 3)
            try:
                ck = unwrap(Vk, Fk, None)
            except MethodError:
                continue
            if chart_failures(Vk, Fk, np.zeros(len(Fk), np.int64), ck)[0] == "":
                corner[faces] = _placed_like(ck, corner, labels, Fc, welded[vert_of], k, after)
                after[k] = ""
    if not np.isfinite(corner).all():
        raise MethodError("blender_failed", "Blender left NaN UVs in a chart, also after a retry")
    method.stats = {"blender_charts": float(len(first)), "blender_charts_retried": float(retried),
                    "blender_charts_failed": float((after != "").sum())}
    method.per_chart = {"check": first, "failed": after} if seams is not None else {}
    return compact(mesh, Fw, corner)


def _own_seams(mesh: Mesh, Fw: np.ndarray, corner: np.ndarray) -> np.ndarray:
    """The cut a seamless method made: welded edges whose two sides disagree in UV."""
    from ..geometry.charts import uv_seams

    out = compact(mesh, Fw, np.nan_to_num(corner))
    return uv_seams(out, uv_tol=0)


def _placed_like(ck, corner, labels, Fc, Vc, k, reasons) -> np.ndarray:
    """A retried chart's UVs ``ck`` at the scale of the layout's good charts (median UV/3D area
    ratio) and at the broken chart's place (its bounding box's lower corner)."""
    from ..geometry import signed_areas_2d, triangle_areas_3d

    tri = np.arange(3 * len(Fc)).reshape(-1, 3)
    a_uv = np.bincount(labels, np.abs(signed_areas_2d(corner.reshape(-1, 2), tri)), len(reasons))
    a3 = np.bincount(labels, triangle_areas_3d(Vc, Fc), len(reasons))
    good = (reasons == "") & (a3 > 0) & (a_uv > 0)
    ratio = float(np.median(a_uv[good] / a3[good])) if good.any() else 1.0
    faces = labels == k
    own3 = float(a3[k])
    own_uv = float(np.abs(signed_areas_2d(ck.reshape(-1, 2), np.arange(ck.size // 2).reshape(-1, 3))).sum())
    scale = np.sqrt(ratio * own3 / own_uv) if own_uv > 0 and own3 > 0 else 1.0
    flat = (ck * scale).reshape(-1, 2)
    lo = corner[faces].reshape(-1, 2).min(axis=0)
    return (flat - flat.min(axis=0) + lo).reshape(-1, 3, 2)


def compact(mesh: Mesh, Fw: np.ndarray, corner: np.ndarray) -> Mesh:
    """Corner UVs ``(m, 3, 2)`` -> shared UV vertices where (welded vertex, UV) agree."""
    key = np.column_stack([Fw.reshape(-1).astype(np.float64), corner.reshape(-1, 2)])
    uniq, inv = np.unique(key, axis=0, return_inverse=True)
    return Mesh(mesh.V, mesh.F, uniq[:, 1:], inv.reshape(-1, 3), name=mesh.name)


class _SeamedBlender:
    solver = ""

    def __init__(self, iterations: int = 10, fill_holes: bool = True):
        self.iterations, self.fill_holes = iterations, fill_holes
        self.stats: dict[str, float] = {}
        self.per_chart: dict[str, np.ndarray] = {}

    def unwrap(self, mesh: Mesh, seams: np.ndarray | None = None) -> Mesh:
        if seams is None:
            raise MethodError("needs_seams", f"{self.info.name} parameterizes given charts; pass seams")
        kw = dict(margin=0.001, fill_holes=self.fill_holes, correct_aspect=False)
        if self.solver == "MINIMUM_STRETCH":
            kw["iterations"] = self.iterations
        return _run(self, mesh, np.asarray(seams, dtype=np.int64).reshape(-1, 2), self.solver, **kw)


class AngleBased(_SeamedBlender):
    info = BUILTIN["blender-angle"]
    solver = "ANGLE_BASED"


class Conformal(_SeamedBlender):
    info = BUILTIN["blender-conformal"]
    solver = "CONFORMAL"


class MinStretch(_SeamedBlender):
    info = BUILTIN["blender-minstretch"]
    solver = "MINIMUM_STRETCH"


class SmartProject:
    info = BUILTIN["blender-smart"]

    def __init__(self, angle_limit_deg: float = 66.0, island_margin: float = 0.0):
        self.angle_limit, self.margin = math.radians(angle_limit_deg), island_margin
        self.stats: dict[str, float] = {}
        self.per_chart: dict[str, np.ndarray] = {}

    def unwrap(self, mesh: Mesh, seams=None) -> Mesh:
        return _run(self, mesh, None, "smart", angle_limit=self.angle_limit, island_margin=self.margin,
                    correct_aspect=False, scale_to_bounds=False)
