"""Blender's unwrappers through ``bpy``: Smart UV Project (full) and Unwrap with the
Angle Based, Conformal and Minimum Stretch solvers (given seams).

The whole mesh becomes one Blender mesh on welded positions; chart boundaries
(the given seam edges) are marked as seams; Blender unwraps and packs
its charts into the unit square; corner UVs are read back per loop.
"""
from __future__ import annotations

import math

import numpy as np

from ..loaders import weld
from ..mesh import Mesh
from ..unwrap import UnwrapError
from ..unwrap.blender import uv_operator
from . import BUILTIN, MethodError


def _run(mesh: Mesh, seams: np.ndarray | None, op: str, **kw) -> Mesh:
    index, welded = weld(mesh.V)
    Fw = index[mesh.F]

    def operate(bpy):
        if op == "smart":
            bpy.ops.uv.smart_project(**kw)
        else:
            bpy.ops.uv.unwrap(method=op, **kw)

    try:
        loop_uv = uv_operator(welded, Fw, operate, seams=seams)
    except UnwrapError as exc:
        raise MethodError(exc.reason, exc.detail) from None
    corner = loop_uv.reshape(-1, 3, 2)
    if not np.isfinite(corner).all() or np.ptp(loop_uv, axis=0).min() <= 1e-9:
        raise MethodError("blender_failed", "Blender left collapsed or NaN UVs (its unwrap failed)")
    return compact(mesh, Fw, corner)


def compact(mesh: Mesh, Fw: np.ndarray, corner: np.ndarray) -> Mesh:
    """Corner UVs ``(m, 3, 2)`` -> shared UV vertices where (welded vertex, UV) agree."""
    key = np.column_stack([Fw.reshape(-1).astype(np.float64), corner.reshape(-1, 2)])
    uniq, inv = np.unique(key, axis=0, return_inverse=True)
    return Mesh(mesh.V, mesh.F, uniq[:, 1:], inv.reshape(-1, 3), name=mesh.name)


class _SeamedBlender:
    solver = ""

    def __init__(self, iterations: int = 10, fill_holes: bool = True):
        self.iterations, self.fill_holes = iterations, fill_holes

    def unwrap(self, mesh: Mesh, seams: np.ndarray | None = None) -> Mesh:
        if seams is None:
            raise MethodError("needs_seams", f"{self.info.name} parameterizes given charts; pass seams")
        kw = dict(margin=0.001, fill_holes=self.fill_holes, correct_aspect=False)
        if self.solver == "MINIMUM_STRETCH":
            kw["iterations"] = self.iterations
        return _run(mesh, np.asarray(seams, dtype=np.int64).reshape(-1, 2), self.solver, **kw)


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

    def unwrap(self, mesh: Mesh, seams=None) -> Mesh:
        return _run(mesh, None, "smart", angle_limit=self.angle_limit, island_margin=self.margin,
                    correct_aspect=False, scale_to_bounds=False)
