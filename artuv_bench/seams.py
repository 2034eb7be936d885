"""Seam providers: where a seam-needing method gets its charts on a benchmark without seams.

A provider maps a mesh to seam edges ``(s, 2) int64`` (welded vertex pairs, see
:mod:`artuv_bench.methods.charts`).  Built-in:
``artist`` (the mesh's own UV islands), ``xatlas`` (xatlas's charts) and
``blender-smart`` (Smart UV Project's islands).  Results record which one was used.
"""
from __future__ import annotations

import numpy as np

from .mesh import Mesh


def artist(mesh: Mesh) -> np.ndarray:
    from .methods import MethodError
    from .methods.charts import uv_seams

    if not mesh.has_uv:
        raise MethodError("no_artist_uv", "the artist seam provider needs a mesh with UVs")
    return uv_seams(mesh)


def _from_method(name: str):
    def provider(mesh: Mesh) -> np.ndarray:
        from .methods import get_method
        from .methods.charts import uv_seams

        return uv_seams(get_method(name).unwrap(Mesh(mesh.V, mesh.F, name=mesh.name)))
    provider.__doc__ = f"Charts of the {name} method's own UV islands."
    return provider


PROVIDERS = {"artist": artist, "xatlas": _from_method("xatlas"), "blender-smart": _from_method("blender-smart")}
DEFAULT_FULL = "xatlas"


def provide(name: str, mesh: Mesh) -> np.ndarray:
    if name not in PROVIDERS:
        raise ValueError(f"unknown seam provider {name!r}; choose from {sorted(PROVIDERS)}")
    return np.asarray(PROVIDERS[name](mesh), dtype=np.int64).reshape(-1, 2)
