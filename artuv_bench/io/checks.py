"""What every loader checks on a mesh it parsed, whatever the format (trimesh's or Blender's importers):
the file's size before reading, indices and finite values after, and duplicate and degenerate faces
dropped on the position-welded mesh.  Format-specific checks of a file before it is parsed stay in
:mod:`artuv_bench.io.loaders`.
"""
from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from ..geometry import FACE_HEIGHT_EPS, weld
from ..geometry.mesh import Mesh, MeshError


def checked_size(path: Path, max_file_bytes: int) -> int:
    """The file's size, or :class:`MeshError` ``missing_file``, ``empty_file``, ``file_too_large``."""
    if not path.is_file():
        raise MeshError("missing_file", str(path))
    size = os.path.getsize(path)
    if size == 0:
        raise MeshError("empty_file", "0 bytes")
    if size > max_file_bytes:
        raise MeshError("file_too_large", f"{size} bytes > {max_file_bytes}")
    return size


def clean_mesh(mesh: Mesh, weld_tol: float) -> Mesh:
    """Drop duplicate and degenerate faces, judged on the position-welded mesh."""
    import trimesh

    index, welded = weld(mesh.V, weld_tol)
    Fw = index[mesh.F]
    tm = trimesh.Trimesh(welded, Fw, process=False, validate=False)
    nondegenerate = tm.nondegenerate_faces(height=FACE_HEIGHT_EPS)
    unique = np.zeros(len(Fw), dtype=bool)
    unique[tm.unique_faces()] = True
    keep = nondegenerate & unique
    mesh.info["removed_degenerate_faces"] = int((~nondegenerate).sum())
    mesh.info["removed_duplicate_faces"] = int((nondegenerate & ~unique).sum())
    if not keep.all():
        mesh.F = mesh.F[keep]
        if mesh.FUV is not None:
            mesh.FUV = mesh.FUV[keep]
    return mesh


def validate_arrays(V: np.ndarray, F: np.ndarray, UV: np.ndarray | None, name: str) -> None:
    """Indices in range, finite positions and UVs, or :class:`MeshError` with the reason."""
    if len(F) and (F.min() < 0 or F.max() >= len(V)):
        raise MeshError("index_out_of_range", f"{name}: face index outside 0..{len(V) - 1}")
    if not np.isfinite(V).all():
        raise MeshError("non_finite_vertices", f"{name}: {int((~np.isfinite(V)).any(axis=1).sum())} vertices are NaN or Inf")
    if UV is not None and not np.isfinite(UV).all():
        raise MeshError("non_finite_uv", f"{name}: UVs contain NaN or Inf")
