"""Seams, cutting a mesh along them, and reassembling per-chart UVs into corner UVs.

Seams are mesh edges given as ``(s, 2) int64`` pairs of *welded* vertex ids
(positions welded exactly, :func:`artuv_bench.io.loaders.weld`).  Cutting splits
every vertex into one copy per fan of faces that stay connected across non-seam
edges, so a seam path that runs inside a chart (a cylinder's cut line) becomes
boundary, as in the artist's UV layout.  Charts are the connected components of
the cut mesh.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from . import UV_TOL, weld
from .islands import seam_pairs, topology
from .mesh import Mesh


@dataclass
class Chart:
    faces: np.ndarray    # (k,) face ids in the mesh
    verts: np.ndarray    # (n,) welded vertex ids of the chart's (cut) vertices
    V: np.ndarray        # (n, 3)
    F: np.ndarray        # (k, 3) local indices

    @property
    def is_disk(self) -> bool:
        t = topology(self.F, len(self.V))
        return t["boundary_loops"] == 1 and t["euler"] == 1 and t["nonmanifold_edges"] == 0


def _half_edges(Fw: np.ndarray):
    a = Fw[:, [0, 1, 2]].reshape(-1)
    b = Fw[:, [1, 2, 0]].reshape(-1)
    return a, b


def edge_keys(pairs: np.ndarray, n: int) -> np.ndarray:
    p = np.sort(np.asarray(pairs, dtype=np.int64).reshape(-1, 2), axis=1)
    return p[:, 0] * n + p[:, 1]


def uv_seams(mesh: Mesh, uv_tol: float = UV_TOL) -> np.ndarray:
    """Welded edges where the faces on them disagree in UV (at either end): :func:`artuv_bench.geometry.islands.seam_pairs`
    on the exactly welded mesh.  The default ``uv_tol`` (:data:`artuv_bench.geometry.UV_TOL`) is for an
    artist's UVs (the artist's seams); a method's own output is compared with ``uv_tol=0``."""
    index, _ = weld(mesh.V)
    return seam_pairs(index[mesh.F], mesh.corner_uv, uv_tol)


def cut(Fw: np.ndarray, n_vertices: int, seams: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Cut ``Fw (m,3)`` (welded ids) along ``seams``.

    Returns ``(Fc (m,3), vert_of (k,), labels (m,))``: cut faces indexing new
    vertices, the welded vertex of each new vertex, and each face's chart.
    """
    m = len(Fw)
    a, b = _half_edges(Fw)
    face = np.repeat(np.arange(m), 3)
    corner_a = np.arange(3 * m)                      # corner of a in its face
    corner_b = face * 3 + (np.arange(3 * m) % 3 + 1) % 3
    key = np.minimum(a, b) * n_vertices + np.maximum(a, b)
    is_seam = np.isin(key, edge_keys(seams, n_vertices)) if len(seams) else np.zeros(3 * m, bool)
    order = np.argsort(key, kind="stable")
    k = key[order]
    # consecutive half-edges on the same undirected edge, not a seam: join their faces and corners
    nxt = np.flatnonzero((k[1:] == k[:-1]) & ~is_seam[order][1:])
    i, j = order[nxt], order[nxt + 1]
    # match endpoints: corner of vertex a[i] in face j is corner_a[j] if a[j] == a[i] else corner_b[j]
    ci_a, ci_b = corner_a[i], corner_b[i]
    cj_a = np.where(a[j] == a[i], corner_a[j], corner_b[j])
    cj_b = np.where(a[j] == a[i], corner_b[j], corner_a[j])
    rows = np.concatenate([ci_a, ci_b])
    cols = np.concatenate([cj_a, cj_b])
    g = coo_matrix((np.ones(len(rows)), (rows, cols)), shape=(3 * m, 3 * m))
    _, comp = connected_components(g, directed=False)
    # same welded vertex is required too (corners of different vertices are never joined above)
    _, first, new_id = np.unique(comp, return_index=True, return_inverse=True)
    vert_of = Fw.reshape(-1)[first]
    fg = coo_matrix((np.ones(len(i)), (face[i], face[j])), shape=(m, m))
    _, labels = connected_components(fg, directed=False)
    return new_id.reshape(m, 3).astype(np.int64), vert_of.astype(np.int64), labels.astype(np.int64)


def manifold_cut(Fw: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    """``(Fs, vert_of)``: faces on new vertices (``vert_of``: the welded vertex of each) with every
    edge of three or more faces cut and every repeated vertex of a face given its own copy; faces keep
    their order.  What solvers that crash on non-manifold input (UVAtlas, PartUV) are given."""
    e = np.sort(Fw[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2), axis=1)
    pairs, counts = np.unique(e, axis=0, return_counts=True)
    Fs, vert_of, _ = cut(Fw, n, pairs[counts > 2])
    Fs = Fs.copy()
    nxt = len(vert_of)
    extra = []
    for f in np.flatnonzero((Fs[:, 0] == Fs[:, 1]) | (Fs[:, 1] == Fs[:, 2]) | (Fs[:, 0] == Fs[:, 2])):
        seen = set()
        for j in range(3):
            if Fs[f, j] in seen:
                extra.append(vert_of[Fs[f, j]])
                Fs[f, j] = nxt
                nxt += 1
            seen.add(int(Fs[f, j]))
    return Fs, np.concatenate([vert_of, np.asarray(extra, dtype=np.int64)])


def split_charts(mesh: Mesh, seams: np.ndarray) -> list[Chart]:
    """The charts of ``mesh`` cut along ``seams``, each with its own compact vertices."""
    index, welded = weld(mesh.V)
    Fc, vert_of, labels = cut(index[mesh.F], len(welded), seams)
    order = np.argsort(labels, kind="stable")
    bounds = np.flatnonzero(np.diff(labels[order])) + 1
    out = []
    for faces in np.split(order, bounds):
        used, local = np.unique(Fc[faces], return_inverse=True)
        out.append(Chart(faces, vert_of[used], welded[vert_of[used]], local.reshape(-1, 3)))
    return out


def chart_labels(mesh: Mesh, seams: np.ndarray) -> np.ndarray:
    index, welded = weld(mesh.V)
    return cut(index[mesh.F], len(welded), seams)[2]


def assemble(mesh: Mesh, charts: list[Chart], uvs: list[np.ndarray]) -> Mesh:
    """Corner-UV mesh from per-chart vertex UVs ``uvs[i] : (n_i, 2)`` (chart order)."""
    FUV = np.zeros_like(mesh.F)
    offset = 0
    for ch, uv in zip(charts, uvs):
        FUV[ch.faces] = ch.F + offset
        offset += len(uv)
    UV = np.concatenate(uvs) if uvs else np.zeros((0, 2))
    return Mesh(mesh.V, mesh.F, UV, FUV, name=mesh.name)


def layout_rows(uvs: list[np.ndarray], gap: float = 0.02) -> list[np.ndarray]:
    """Place charts side by side so they do not overlap; the common packer repacks them later."""
    out, x = [], 0.0
    for uv in uvs:
        lo = uv.min(axis=0)
        out.append(uv - lo + [x, 0.0])
        x += float(np.ptp(uv[:, 0])) + gap
    return out
