"""MeshLab's Voronoi Atlas parametrization through pymeshlab (a full method)."""
from __future__ import annotations

import numpy as np

from ..mesh import Mesh
from . import BUILTIN, MethodError


class VoronoiAtlas:
    info = BUILTIN["meshlab-voronoi"]

    def __init__(self, regions: int = 10, overlap: bool = False):
        self.regions, self.overlap = regions, overlap

    def unwrap(self, mesh: Mesh, seams=None) -> Mesh:
        import sys
        if "bpy" not in sys.modules:  # bpy must come before pymeshlab (both ship Embree)
            import bpy  # noqa: F401
        import pymeshlab

        ms = pymeshlab.MeshSet()
        ms.add_mesh(pymeshlab.Mesh(np.ascontiguousarray(mesh.V), np.ascontiguousarray(mesh.F, dtype=np.int32)))
        try:
            ms.generate_voronoi_atlas_parametrization(regionnum=self.regions, overlapflag=self.overlap)
        except pymeshlab.PyMeshLabException as exc:
            raise MethodError("meshlab_failed", str(exc).replace("\n", " ")[:300]) from None
        out = ms.mesh(ms.mesh_number() - 1)
        if not out.has_wedge_tex_coord():
            raise MethodError("meshlab_failed", "no texture coordinates were produced")
        Vn, Fn = out.vertex_matrix(), out.face_matrix().astype(np.int64)
        corner = out.wedge_tex_coord_matrix().reshape(-1, 3, 2)
        if len(Fn) != len(mesh.F):
            raise MethodError("meshlab_changed_mesh", f"{len(Fn)} faces returned for {len(mesh.F)}")
        if not (len(Vn) == len(mesh.V) and np.allclose(Vn, mesh.V, atol=1e-6) and np.array_equal(Fn, mesh.F)):
            # faces came back in another order: match them by their vertex positions
            order = _match_faces(mesh.V[mesh.F], Vn[Fn])
            corner = corner[order]
        from .blender_methods import compact
        from ..loaders import weld
        return compact(mesh, weld(mesh.V)[0][mesh.F], corner)


def _match_faces(A: np.ndarray, B: np.ndarray) -> np.ndarray:
    """Index into B for each face of A (faces given as (m, 3, 3) corner positions, same winding)."""
    def key(T):
        r = np.round(T, 6).reshape(len(T), -1)
        return r
    ka, kb = key(A), key(B)
    _, ia = np.unique(ka, axis=0, return_inverse=True)
    ub, ib = np.unique(kb, axis=0, return_inverse=True)
    ua = np.unique(ka, axis=0)
    if len(ua) != len(ub) or not np.array_equal(ua, ub):
        raise MethodError("meshlab_changed_mesh", "returned faces do not match the input")
    first_b = np.empty(len(ub), dtype=np.int64)
    first_b[ib] = np.arange(len(B))
    return first_b[ia.reshape(-1)]
