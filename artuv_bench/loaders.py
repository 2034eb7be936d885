"""Read mesh files into flattened primitives (node transforms applied), with clean-up.

Parsing is trimesh's; this module validates, flattens scenes, keeps each
primitive's own UVs and removes duplicate and degenerate faces on the
position-welded mesh (with trimesh's own face tests).
"""
from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from .mesh import Mesh, MeshError

FORMATS = {".glb": "glb", ".gltf": "gltf", ".obj": "obj", ".ply": "ply", ".off": "off"}


def format_of(path: str | Path) -> str:
    return FORMATS.get(Path(path).suffix.lower(), "")


def weld(V: np.ndarray, tol: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """Weld equal positions.  Returns ``(index (n,) int64, unique (k, 3))``.

    ``tol == 0`` welds exactly equal coordinates (``-0.0 == 0.0``); otherwise
    coordinates are snapped to a grid of size ``tol`` first.
    """
    key = V + 0.0  # turns -0.0 into 0.0 so the byte-wise unique agrees with ==
    if tol > 0:
        key = np.round(V / tol)
    _, first, inverse = np.unique(key, axis=0, return_index=True, return_inverse=True)
    return inverse.reshape(-1).astype(np.int64), V[first]


def _clean(mesh: Mesh, weld_tol: float) -> Mesh:
    """Drop duplicate and degenerate faces, judged on the position-welded mesh."""
    import trimesh

    index, welded = weld(mesh.V, weld_tol)
    Fw = index[mesh.F]
    tm = trimesh.Trimesh(welded, Fw, process=False, validate=False)
    nondegenerate = tm.nondegenerate_faces(height=1e-12)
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


def _validate(V: np.ndarray, F: np.ndarray, UV: np.ndarray | None, name: str) -> None:
    if len(F) and (F.min() < 0 or F.max() >= len(V)):
        raise MeshError("index_out_of_range", f"{name}: face index outside 0..{len(V) - 1}")
    if not np.isfinite(V).all():
        raise MeshError("non_finite_vertices", f"{name}: {int((~np.isfinite(V)).any(axis=1).sum())} vertices are NaN or Inf")
    if UV is not None and not np.isfinite(UV).all():
        raise MeshError("non_finite_uv", f"{name}: UVs contain NaN or Inf")


def load_object(path: str | Path, fmt: str = "", *, max_faces: int = 2_000_000,
                max_file_bytes: int = 512 << 20, weld_tolerance: float = 0.0,
                clean: bool = True) -> list[Mesh]:
    """Load one object file as a list of primitives in world space.

    ``clean`` removes duplicate and degenerate faces (counted in ``Mesh.info``).
    Raises :class:`MeshError` with a stable ``reason`` for anything unusable.
    """
    import trimesh

    path = Path(path)
    fmt = fmt or format_of(path)
    if not fmt:
        raise MeshError("unsupported_format", path.suffix)
    if not path.is_file():
        raise MeshError("missing_file", str(path))
    size = os.path.getsize(path)
    if size == 0:
        raise MeshError("empty_file", "0 bytes")
    if size > max_file_bytes:
        raise MeshError("file_too_large", f"{size} bytes > {max_file_bytes}")
    try:
        scene = trimesh.load(str(path), file_type=fmt, force="scene", process=False)
    except MeshError:
        raise
    except IndexError as exc:  # trimesh indexes vertex arrays with the file's face indices
        raise MeshError("index_out_of_range", f"{exc}"[:400]) from None
    except FileNotFoundError as exc:  # an external buffer or image referenced by the file
        raise MeshError("missing_dependency", f"{exc}"[:400]) from None
    except Exception as exc:  # trimesh raises many types for malformed files
        raise MeshError("load_error", f"{type(exc).__name__}: {exc}"[:400]) from None

    total_faces = sum(len(getattr(g, "faces", ())) for g in scene.geometry.values())
    if total_faces > max_faces:
        raise MeshError("too_many_faces", f"{total_faces} faces > {max_faces}")

    # trimesh names the nodes of multi-primitive meshes with random suffixes: order and
    # name primitives by geometry name and transform instead, so every load agrees
    placed = []
    for node in scene.graph.nodes_geometry:
        transform, geom_name = scene.graph[node]
        placed.append((geom_name, np.asarray(transform, dtype=np.float64)))
    placed.sort(key=lambda item: (item[0], item[1].tobytes()))
    uses = {}
    for geom_name, _ in placed:
        uses[geom_name] = uses.get(geom_name, 0) + 1
    seen: dict[str, int] = {}
    prims: list[Mesh] = []
    for geom_name, T in placed:
        geom = scene.geometry[geom_name]
        k = seen[geom_name] = seen.get(geom_name, -1) + 1
        name = geom_name if uses[geom_name] == 1 else f"{geom_name}@{k}"
        if not isinstance(geom, trimesh.Trimesh) or len(geom.faces) == 0:
            continue
        V = np.asarray(geom.vertices, dtype=np.float64)
        F = np.asarray(geom.faces, dtype=np.int64)
        uv = getattr(geom.visual, "uv", None)
        UV = np.asarray(uv, dtype=np.float64) if uv is not None and len(uv) == len(V) else None
        _validate(V, F, UV, name)
        V = V @ T[:3, :3].T + T[:3, 3]
        if np.linalg.det(T[:3, :3]) < 0:  # mirrored node: keep faces front-facing
            F = F[:, ::-1].copy()
        if not np.isfinite(V).all():
            raise MeshError("non_finite_vertices", f"{name}: transform produced NaN or Inf")
        mesh = Mesh(V, F, UV, name=name)
        prims.append(_clean(mesh, weld_tolerance) if clean else mesh)
    if not prims or sum(len(p.F) for p in prims) == 0:
        raise MeshError("empty", "no triangles")
    return prims
