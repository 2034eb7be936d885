"""Write :class:`Mesh` objects to files (trimesh does the encoding)."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from ..geometry.mesh import Mesh


def to_trimesh(mesh: Mesh):
    """A trimesh with one vertex per (position, UV) corner pair, so corner UVs survive."""
    import trimesh

    if not mesh.has_uv:
        return trimesh.Trimesh(mesh.V, mesh.F, process=False)
    pairs = np.column_stack([mesh.F.reshape(-1), mesh.FUV.reshape(-1)])
    uniq, inv = np.unique(pairs, axis=0, return_inverse=True)
    visual = trimesh.visual.TextureVisuals(uv=mesh.UV[uniq[:, 1]])
    return trimesh.Trimesh(mesh.V[uniq[:, 0]], inv.reshape(-1, 3), visual=visual, process=False)


def save(meshes: list[Mesh] | Mesh, path: str | Path) -> Path:
    """Save one or several primitives; the format follows the suffix (glb, gltf, obj, ply, off)."""
    import trimesh

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    meshes = [meshes] if isinstance(meshes, Mesh) else meshes
    if len(meshes) == 1 and path.suffix.lower() in (".ply", ".off"):
        to_trimesh(meshes[0]).export(path)
        return path
    scene = trimesh.Scene()
    for k, m in enumerate(meshes):
        scene.add_geometry(to_trimesh(m), geom_name=m.name or f"mesh{k}", node_name=m.name or f"mesh{k}")
    scene.export(path)
    return path
