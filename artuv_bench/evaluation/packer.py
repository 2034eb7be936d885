"""The common packer: every method's charts are repacked the same way before
utilization and texel-unit distortion are measured.

Two packers: xatlas's pack-only mode (``add_uv_mesh`` + ``generate``) and
Blender's ``pack_islands`` (CONCAVE shape method).  Charts are moved, rotated and
uniformly scaled only: their shapes (and so every scale-free metric) are kept.
The packed UV lies in the unit square.
"""
from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from ..geometry.mesh import Mesh

PACKERS = ("xatlas", "blender-concave")


@dataclass(frozen=True)
class PackSettings:
    packer: str = "xatlas"
    resolution: int = 1024      # xatlas atlas size in texels
    padding: int = 2            # texels between charts (xatlas)
    margin: float = 0.002       # Blender margin (fraction, SCALED method)
    rotate: bool = True

    def as_dict(self) -> dict:
        return dict(self.__dict__)


def pack_xatlas(mesh: Mesh, s: PackSettings) -> Mesh:
    import xatlas

    from ..geometry import signed_areas_2d

    # xatlas's chart building has absolute tolerances: in unit-square UVs, tiny charts get merged or
    # split and then packed on top of each other.  Work in texel-like units (total area = resolution^2).
    area = float(np.abs(signed_areas_2d(mesh.UV, mesh.FUV)).sum())
    scale = s.resolution / np.sqrt(area) if area > 0 else 1.0
    atlas = xatlas.Atlas()
    atlas.add_uv_mesh(np.ascontiguousarray(mesh.UV * scale, dtype=np.float32),
                      np.ascontiguousarray(mesh.FUV, dtype=np.uint32))
    po = xatlas.PackOptions()
    po.resolution = s.resolution
    po.padding = s.padding
    po.rotate_charts = s.rotate
    po.bilinear = True
    atlas.generate(pack_options=po)
    if atlas.atlas_count != 1:
        raise RuntimeError(f"xatlas packed into {atlas.atlas_count} atlases, expected 1")
    _vmap, indices, uvs = atlas[0]
    w, h = atlas.width, atlas.height
    uv = uvs * [w, h] / float(max(w, h))
    return Mesh(mesh.V, mesh.F, uv, indices.astype(np.int64), name=mesh.name)


def pack_blender(mesh: Mesh, s: PackSettings) -> Mesh:
    from ..geometry import weld
    from ..solvers.blender import operator, uv_operator

    index, welded = weld(mesh.V)

    def operate(bpy):
        operator("uv.select_all", action="SELECT")
        operator("uv.pack_islands", shape_method="CONCAVE", margin=s.margin, rotate=s.rotate, scale=True,
                 udim_source="CLOSEST_UDIM")

    loop_uv = uv_operator(welded, index[mesh.F], operate, loop_uv=mesh.corner_uv.reshape(-1, 2))
    # keep the input's UV sharing: a UV vertex takes the packed position of its corner
    uv = np.zeros_like(mesh.UV)
    uv[mesh.FUV.reshape(-1)] = loop_uv
    return Mesh(mesh.V, mesh.F, uv, mesh.FUV.copy(), name=mesh.name)


def counter_clockwise(mesh: Mesh) -> tuple[Mesh, int]:
    """Mirror (negate u of) every chart whose total signed UV area is negative.

    Charts here are the components of faces sharing UV vertices
    (:func:`artuv_bench.geometry.islands.uv_index_charts`: what the packer is handed).  Packers raster
    charts assuming counter-clockwise winding; a clockwise chart is invisible to
    xatlas's packer and gets packed on top of others.  Mirroring changes no metric
    read on the packed layout (distortion and utilization are mirror-invariant).
    Returns the mesh and the number of charts mirrored.
    """
    from ..geometry import signed_areas_2d
    from ..geometry.islands import uv_index_charts

    chart_of_face, chart_of_uv = uv_index_charts(mesh.FUV, len(mesh.UV))
    n_charts = max(chart_of_face.max(initial=-1), chart_of_uv.max(initial=-1)) + 1
    area = np.bincount(chart_of_face, weights=signed_areas_2d(mesh.UV, mesh.FUV), minlength=n_charts)
    mirror = area < 0
    if not mirror.any():
        return mesh, 0
    uv = mesh.UV.copy()
    flip = mirror[chart_of_uv]
    uv[flip, 0] *= -1.0
    return Mesh(mesh.V, mesh.F, uv, mesh.FUV, name=mesh.name), int(mirror.sum())


def pack(mesh: Mesh, settings: PackSettings | None = None) -> tuple[Mesh, float]:
    """Repack ``mesh``'s charts into the unit square; returns ``(packed, seconds)``.

    Clockwise charts are mirrored first (:func:`counter_clockwise`).
    """
    s = settings or PackSettings()
    t0 = time.perf_counter()
    mesh, _ = counter_clockwise(mesh)
    if s.packer == "xatlas":
        out = pack_xatlas(mesh, s)
    elif s.packer == "blender-concave":
        out = pack_blender(mesh, s)
    else:
        raise ValueError(f"unknown packer {s.packer!r}; choose from {PACKERS}")
    return out, time.perf_counter() - t0
