"""xatlas: charting, parameterization and packing in one call."""
from __future__ import annotations

import numpy as np

from ..geometry.mesh import Mesh
from . import BUILTIN, MethodError


def xatlas_atlas(V: np.ndarray, F: np.ndarray, resolution: int = 1024):
    """Run xatlas; returns ``(vmapping, indices, uv_pixels, (width, height))``.

    xatlas normalises u by the atlas width and v by its height separately; we
    return UVs in atlas pixels (multiplied back by width and height).
    """
    import xatlas

    atlas = xatlas.Atlas()
    atlas.add_mesh(np.ascontiguousarray(V, dtype=np.float32), np.ascontiguousarray(F, dtype=np.uint32))
    pack = xatlas.PackOptions()
    pack.resolution = resolution
    atlas.generate(pack_options=pack)
    vmapping, indices, uvs = atlas[0]
    w, h = atlas.width, atlas.height
    return vmapping, indices, uvs * [w, h], (w, h)


class XAtlas:
    info = BUILTIN["xatlas"]

    def __init__(self, resolution: int = 1024):
        self.resolution = resolution

    def unwrap(self, mesh: Mesh, seams=None) -> Mesh:
        vmapping, indices, uv_px, (w, h) = xatlas_atlas(mesh.V, mesh.F, self.resolution)
        if len(indices) != len(mesh.F) or not np.array_equal(vmapping[indices], mesh.F):
            raise MethodError("xatlas_changed_mesh", "xatlas returned different faces")
        side = float(max(w, h)) or 1.0
        return Mesh(mesh.V, mesh.F, uv_px / side, indices.astype(np.int64), name=mesh.name)
