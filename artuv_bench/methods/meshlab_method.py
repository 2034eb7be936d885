"""MeshLab's Voronoi Atlas parametrization through pymeshlab (a full method)."""
from __future__ import annotations

import numpy as np

from ..geometry.mesh import Mesh
from . import BUILTIN, MethodError


class VoronoiAtlas:
    info = BUILTIN["meshlab-voronoi"]

    def __init__(self, regions: int = 10, overlap: bool = False):
        self.regions, self.overlap = regions, overlap

    def unwrap(self, mesh: Mesh, seams=None) -> Mesh:
        import importlib.util
        import sys

        from ..errors import require
        if "bpy" not in sys.modules and importlib.util.find_spec("bpy"):  # bpy before pymeshlab (both ship Embree)
            import bpy  # noqa: F401
        pymeshlab = require("pymeshlab", "meshlab-voronoi (MeshLab's Voronoi atlas)")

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
            # faces came back reordered (and corners rotated): match them by position
            face, order = _match_faces(mesh.V[mesh.F], Vn[Fn])
            corner = np.take_along_axis(corner[face], order[:, :, None], axis=1)
        from .blender_methods import compact
        from ..geometry import weld
        return compact(mesh, weld(mesh.V)[0][mesh.F], corner)


def _match_faces(A: np.ndarray, B: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Match faces ``B (m,3,3)`` (corner positions) to ``A (m,3,3)``: returns ``(face, corner)``
    with ``B[face[f], corner[f, c]] ~ A[f, c]``; refuses a match that is not one-to-one."""
    from scipy.spatial import cKDTree

    scale = float(np.ptp(A.reshape(-1, 3), axis=0).max()) or 1.0
    _, face = cKDTree(B.mean(axis=1)).query(A.mean(axis=1))
    if len(np.unique(face)) != len(A):
        raise MethodError("meshlab_changed_mesh", "returned faces do not match the input one to one")
    d = np.linalg.norm(A[:, :, None, :] - B[face][:, None, :, :], axis=-1)  # (m, 3 input, 3 output)
    corner = d.argmin(axis=2)
    if d.min(axis=2).max() > 1e-5 * scale or (np.sort(corner, axis=1) != [0, 1, 2]).any():
        raise MethodError("meshlab_changed_mesh", "returned faces do not match the input")
    return face, corner
