"""The mesh's own UVs, unchanged: the paper's "Artist-manual" row."""
from __future__ import annotations

from ..geometry.mesh import Mesh
from . import BUILTIN, MethodError


class Artist:
    info = BUILTIN["artist"]

    def unwrap(self, mesh: Mesh, seams=None) -> Mesh:
        if not mesh.has_uv:
            raise MethodError("no_artist_uv", "this mesh has no UVs of its own")
        return Mesh(mesh.V, mesh.F, mesh.UV.copy(), mesh.FUV.copy(), name=mesh.name)
