"""UV islands from corner UVs.

Definition (the one ``MANIFEST.csv`` counts with): on the position-welded mesh,
two faces are in the same island when they share an edge whose corner UVs agree
at both ends.  An island vertex is a (welded position, UV) pair, so each island
is a mesh of its own whose boundary is the island's UV boundary.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from .geometry import signed_areas_2d, triangle_areas_3d
from .geometry import weld
from .mesh import Mesh


@dataclass
class Island:
    """A compact island mesh: ``V (n,3)``, ``F (m,3)``, ``UV (n,2)``, ``faces`` = source face ids."""
    V: np.ndarray
    F: np.ndarray
    UV: np.ndarray
    faces: np.ndarray

    @property
    def area_3d(self) -> float:
        return float(triangle_areas_3d(self.V, self.F).sum())

    @property
    def signed_area_uv(self) -> float:
        return float(signed_areas_2d(self.UV, self.F).sum())


def _quantise(uv: np.ndarray, tol: float) -> np.ndarray:
    return np.round(uv / tol) if tol > 0 else uv + 0.0


def face_island_labels(pos_id: np.ndarray, corner_uv: np.ndarray, uv_tol: float = 0.0) -> np.ndarray:
    """``pos_id : (m, 3)`` welded vertex ids, ``corner_uv : (m, 3, 2)`` -> ``(m,)`` island label.

    Labels are numbered in order of each island's first face.
    """
    m = len(pos_id)
    if m == 0:
        return np.zeros(0, dtype=np.int64)
    q = _quantise(corner_uv, uv_tol)
    a = pos_id[:, [0, 1, 2]].reshape(-1)
    b = pos_id[:, [1, 2, 0]].reshape(-1)
    ua = q[:, [0, 1, 2]].reshape(-1, 2)
    ub = q[:, [1, 2, 0]].reshape(-1, 2)
    swap = a > b
    lo, hi = np.where(swap, b, a), np.where(swap, a, b)
    ulo = np.where(swap[:, None], ub, ua)
    uhi = np.where(swap[:, None], ua, ub)
    # a half-edge's key: both endpoints with their UVs; equal keys join their faces
    keys = np.column_stack([lo.astype(np.float64), hi.astype(np.float64), ulo, uhi])
    _, key_id = np.unique(keys, axis=0, return_inverse=True)
    key_id = key_id.reshape(-1)
    face = np.repeat(np.arange(m), 3)
    g = coo_matrix((np.ones(3 * m), (face, m + key_id)), shape=(m + key_id.max() + 1,) * 2)
    _, labels = connected_components(g, directed=False)
    labels = labels[:m]
    # renumber by first face so the order is a property of the mesh, not of scipy
    _, first = np.unique(labels, return_index=True)
    order = np.argsort(first)
    remap = np.empty_like(order)
    remap[order] = np.arange(len(order))
    return remap[labels]


def split_islands(mesh: Mesh, weld_tol: float = 0.0, uv_tol: float = 0.0) -> list[Island]:
    """Split a primitive with UVs into its islands (see module docstring)."""
    index, welded = weld(mesh.V, weld_tol)
    pos_id = index[mesh.F]
    cuv = mesh.corner_uv
    labels = face_island_labels(pos_id, cuv, uv_tol)
    # a corner's island vertex: (welded position, UV) -> global id, then per-island compaction
    q = _quantise(cuv, uv_tol).reshape(-1, 2)
    ckey = np.column_stack([pos_id.reshape(-1).astype(np.float64), q])
    _, first, cid = np.unique(ckey, axis=0, return_index=True, return_inverse=True)
    cid = cid.reshape(-1, 3)
    cpos = pos_id.reshape(-1)[first]
    cuvs = cuv.reshape(-1, 2)[first]
    order = np.argsort(labels, kind="stable")
    bounds = np.searchsorted(labels[order], np.arange(labels.max() + 2)) if len(labels) else [0]
    out = []
    for k in range(len(bounds) - 1):
        faces = order[bounds[k]:bounds[k + 1]]
        used, local = np.unique(cid[faces], return_inverse=True)
        out.append(Island(V=welded[cpos[used]], F=local.reshape(-1, 3).astype(np.int64),
                          UV=cuvs[used], faces=faces))
    return out


def edge_counts(F: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Undirected edges ``(e, 2)`` of a triangle list and how many faces use each."""
    e = np.sort(F[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2), axis=1)
    return np.unique(e, axis=0, return_counts=True)


def topology(F: np.ndarray, n_vertices: int) -> dict:
    """Boundary loops, Euler characteristic and non-manifold edges of a triangle mesh.

    Boundary loops are the connected components of the boundary-edge graph.  A
    topological disk has exactly one boundary loop and Euler characteristic 1.
    """
    if len(F) == 0:
        return {"boundary_loops": 0, "euler": n_vertices, "nonmanifold_edges": 0}
    edges, counts = edge_counts(F)
    used = np.unique(F)
    b = edges[counts == 1]
    loops = 0
    if len(b):
        verts, local = np.unique(b, return_inverse=True)
        local = local.reshape(-1, 2)
        g = coo_matrix((np.ones(len(b)), (local[:, 0], local[:, 1])), shape=(len(verts),) * 2)
        loops = connected_components(g, directed=False)[0]
    return {"boundary_loops": int(loops), "euler": int(len(used) - len(edges) + len(F)),
            "nonmanifold_edges": int((counts > 2).sum())}


def topology_many(faces: list[np.ndarray], n_vertices: list[int]) -> list[dict]:
    """:func:`topology` of many meshes at once (the islands of a primitive): equal, key for key.

    The meshes are stacked with their vertex ids offset, so their edges stay apart; one edge
    count, one boundary graph and one connected-components call replace one per mesh.
    """
    n = len(faces)
    if n == 0:
        return []
    nf = np.array([len(F) for F in faces], dtype=np.int64)
    nv = np.asarray(n_vertices, dtype=np.int64)
    offset = np.concatenate([[0], np.cumsum(nv)[:-1]])
    owner_f = np.repeat(np.arange(n), nf)
    if nf.sum() == 0:
        return [{"boundary_loops": 0, "euler": int(v), "nonmanifold_edges": 0} for v in nv]
    F = np.concatenate([np.asarray(f, dtype=np.int64).reshape(-1, 3) for f in faces]) + offset[owner_f, None]
    vert_owner = np.repeat(np.arange(n), nv)
    edges, counts = edge_counts(F)
    edge_owner = vert_owner[edges[:, 0]]
    used = np.bincount(vert_owner[np.unique(F)], minlength=n)
    n_edges = np.bincount(edge_owner, minlength=n)
    nonmanifold = np.bincount(edge_owner[counts > 2], minlength=n)
    loops = np.zeros(n, dtype=np.int64)
    b = edges[counts == 1]
    if len(b):
        verts, local = np.unique(b, return_inverse=True)
        local = local.reshape(-1, 2)
        g = coo_matrix((np.ones(len(b)), (local[:, 0], local[:, 1])), shape=(len(verts),) * 2)
        _, comp = connected_components(g, directed=False)
        first = np.unique(comp, return_index=True)[1]   # one vertex per boundary loop
        loops = np.bincount(vert_owner[verts[first]], minlength=n)
    out = []
    for i in range(n):
        if nf[i] == 0:
            out.append({"boundary_loops": 0, "euler": int(nv[i]), "nonmanifold_edges": 0})
        else:
            out.append({"boundary_loops": int(loops[i]), "euler": int(used[i] - n_edges[i] + nf[i]),
                        "nonmanifold_edges": int(nonmanifold[i])})
    return out
