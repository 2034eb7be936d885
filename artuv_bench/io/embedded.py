"""The embedded default corpus: artist-UV meshes this project makes itself.

Blender's own primitives with their built-in UVs (Suzanne, cube, UV sphere,
cylinder, cone, torus, grid) plus the seamed shapes of :mod:`.shapes`, written as
GLB files into a folder, so ``artuv-bench curate`` runs on a fresh machine with no
data.  Deterministic: same files, same hashes, every time.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from ..geometry.mesh import Mesh
from ..geometry.shapes import all_shapes
from .writers import save

PRIMITIVES = {
    "suzanne": ("primitive_monkey_add", {}),
    "cube": ("primitive_cube_add", {}),
    "uv_sphere": ("primitive_uv_sphere_add", {"segments": 16, "ring_count": 8}),
    "cylinder": ("primitive_cylinder_add", {"vertices": 16}),
    "cone": ("primitive_cone_add", {"vertices": 16}),
    "torus": ("primitive_torus_add", {"major_segments": 24, "minor_segments": 8, "generate_uvs": True}),
    "grid": ("primitive_grid_add", {"x_subdivisions": 6, "y_subdivisions": 6}),
}


def blender_primitive(name: str) -> Mesh:
    """A Blender primitive with its built-in UVs, fan-triangulated, as a :class:`Mesh`."""
    from ..solvers.blender import _bpy

    bpy = _bpy()
    op, kw = PRIMITIVES[name]
    if "generate_uvs" not in kw and op != "primitive_monkey_add":
        kw = {**kw, "calc_uvs": True}
    getattr(bpy.ops.mesh, op)(**kw)
    ob = bpy.context.active_object
    me = ob.data
    V = np.zeros(3 * len(me.vertices), np.float32)
    me.vertices.foreach_get("co", V)
    lv = np.zeros(len(me.loops), np.int32)
    me.loops.foreach_get("vertex_index", lv)
    luv = np.zeros(2 * len(me.loops), np.float32)
    me.uv_layers.active.data.foreach_get("uv", luv)
    start = np.zeros(len(me.polygons), np.int32)
    total = np.zeros(len(me.polygons), np.int32)
    me.polygons.foreach_get("loop_start", start)
    me.polygons.foreach_get("loop_total", total)
    tris = [[s, s + k, s + k + 1] for s, t in zip(start, total) for k in range(1, t - 1)]
    corners = np.array(tris, dtype=np.int64)
    mesh = Mesh(V.reshape(-1, 3), lv[corners], luv.reshape(-1, 2).astype(np.float64), corners, name=name)
    bpy.data.objects.remove(ob)
    bpy.data.meshes.remove(me)
    return mesh


def write_embedded(folder: str | Path) -> Path:
    """Write the embedded corpus as GLB files into ``folder`` and return it."""
    folder = Path(folder)
    for name in PRIMITIVES:
        path = folder / f"blender_{name}.glb"
        if not path.exists():
            save(blender_primitive(name), path)
    for mesh in all_shapes():
        path = folder / f"shape_{mesh.name}_{len(mesh.F)}.glb"
        if not path.exists():
            save(mesh, path)
    return folder
