"""Fragments and seam length.

Half-edge ``e`` of face ``f`` runs from corner ``e`` to corner ``(e + 1) % 3``.  Its
*3D key* is its two welded vertex ids (unordered); its *UV key* adds the corner
UVs at both ends, the key :func:`artuv_bench.islands.face_island_labels` joins
faces with.  Hence:

* a UV boundary edge (of its island) is a half-edge whose UV key no other
  half-edge has;
* a seam is a 3D edge used by two or more faces whose half-edges carry more than
  one UV key.  Mesh (3D) boundary edges are never seams.  Each seam counts once,
  whatever the number of faces around it.
"""
from __future__ import annotations

import numpy as np


def corner_uv_ids(corner_uv: np.ndarray) -> np.ndarray:
    """``corner_uv : (m, 3, 2)`` -> ``(m, 3) int64``: equal UVs (``-0.0 == 0.0``) get equal dense ids."""
    c = np.ascontiguousarray(corner_uv.reshape(-1, 2), dtype=np.float64) + 0.0
    # one complex number per UV: numpy sorts complex lexicographically, 8x faster than unique(axis=0)
    _, uvid = np.unique(c.view(np.complex128).reshape(-1), return_inverse=True)
    return uvid.reshape(-1, 3).astype(np.int64)


def first_index(ids: np.ndarray, n: int) -> np.ndarray:
    """``(n,) int64``: the first position in ``ids`` of each of the dense ids ``0..n-1`` (each occurs):
    ``np.unique(ids, return_index=True)[1]`` without the sort."""
    first = np.full(n, len(ids), dtype=np.int64)
    np.minimum.at(first, ids, np.arange(len(ids), dtype=np.int64))
    return first


def indexed_uv_ids(UV: np.ndarray, FUV: np.ndarray) -> np.ndarray:
    """:func:`corner_uv_ids` of ``UV[FUV]`` (the same ids), from the UV rows the faces use:
    ``UV : (k, 2)`` finite, ``FUV : (m, 3) int`` -> ``(m, 3) int64``.  Corners sharing a row
    share a UV, so only the used rows are sorted (fewer than the ``3 m`` corners)."""
    used = np.zeros(len(UV), dtype=bool)
    used[FUV.reshape(-1)] = True
    rows = np.flatnonzero(used)
    c = np.ascontiguousarray(UV[rows], dtype=np.float64) + 0.0
    _, ids = np.unique(c.view(np.complex128).reshape(-1), return_inverse=True)
    of_row = np.zeros(len(UV), dtype=np.int64)
    of_row[rows] = ids.reshape(-1)
    return of_row[FUV]


def halfedge_keys(pos_id: np.ndarray, corner_uv: np.ndarray,
                  uvid: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """``pos_id : (m, 3) int`` welded vertex ids, ``corner_uv : (m, 3, 2)`` ->
    ``(edge3d (3m,) int64, edgeuv (3m,) int64)``: dense ids of every half-edge's 3D key
    and UV key, half-edge ``3 f + e`` being edge ``e`` of face ``f``.  ``uvid``:
    :func:`corner_uv_ids` of ``corner_uv`` when the caller has it.
    """
    m = len(pos_id)
    a = pos_id[:, [0, 1, 2]].reshape(-1).astype(np.int64)
    b = pos_id[:, [1, 2, 0]].reshape(-1).astype(np.int64)
    uvid = corner_uv_ids(corner_uv) if uvid is None else uvid
    ua, ub = uvid[:, [0, 1, 2]].reshape(-1), uvid[:, [1, 2, 0]].reshape(-1)
    swap = a > b
    lo, hi = np.where(swap, b, a), np.where(swap, a, b)
    ulo, uhi = np.where(swap, ub, ua), np.where(swap, ua, ub)
    n = int(max(a.max(initial=0), b.max(initial=0))) + 1
    _, edge3d = np.unique(lo * n + hi, return_inverse=True)
    k = int(uvid.max(initial=0)) + 1
    E = int(edge3d.max(initial=0)) + 1
    if E * k * k < 2 ** 62:  # one key (edge, low UV, high UV): the same dense ids as the two steps below
        _, edgeuv = np.unique((edge3d * k + ulo) * k + uhi, return_inverse=True)
    else:
        _, uvpair = np.unique(ulo * k + uhi, return_inverse=True)
        _, edgeuv = np.unique(edge3d * (3 * m) + uvpair, return_inverse=True)
    return edge3d.reshape(-1), edgeuv.reshape(-1)


def island_labels(edgeuv: np.ndarray) -> np.ndarray:
    """``(m,) int64`` island of each face from the UV keys of its half-edges (``edgeuv (3m,)``).

    The same partition and numbering (by each island's first face) as
    :func:`artuv_bench.islands.face_island_labels` with ``uv_tol=0``, from keys
    that are cheaper to build.
    """
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    m = len(edgeuv) // 3
    if m == 0:
        return np.zeros(0, dtype=np.int64)
    k = int(edgeuv.max()) + 1
    g = coo_matrix((np.ones(3 * m), (np.repeat(np.arange(m), 3), m + edgeuv)), shape=(m + k, m + k))
    n, labels = connected_components(g, directed=False)
    labels = labels[:m]
    first = first_index(labels, n)  # every component holds a face (each key is a face's half-edge)
    remap = np.empty(len(first), dtype=np.int64)
    remap[np.argsort(first)] = np.arange(len(first))
    return remap[labels]


def uv_boundary(edgeuv: np.ndarray) -> np.ndarray:
    """``(3m,) bool``: half-edges whose UV key is used once (the UV boundary of their island)."""
    return np.bincount(edgeuv)[edgeuv] == 1


def seam_edges(edge3d: np.ndarray, edgeuv: np.ndarray) -> np.ndarray:
    """``(s,) int``: one representative half-edge per seam: a 3D edge with >= 2 distinct UV keys.

    (A mesh boundary edge has one face, hence one UV key: never a seam.)
    """
    rep = first_index(edge3d, int(edge3d.max(initial=-1)) + 1)  # edge3d ids are dense: e's first half-edge
    # number of distinct UV keys per 3D edge: count each UV key once, at its first half-edge
    first = first_index(edgeuv, int(edgeuv.max(initial=-1)) + 1)
    keys_per_edge = np.bincount(edge3d[first], minlength=len(rep))
    return rep[keys_per_edge >= 2]


def fragments(labels: np.ndarray) -> int:
    """Number of islands (distinct labels)."""
    return int(len(np.unique(labels)))


def seam_length(X: np.ndarray, edge3d: np.ndarray, edgeuv: np.ndarray,
                area_total: float | None = None) -> float:
    """Total 3D length of seams / ``sqrt(area_total / pi)`` (OptCuts' normalisation).

    ``X : (m, 3, 3)`` corner positions, ``edge3d, edgeuv`` from :func:`halfedge_keys`;
    ``area_total`` the mesh's total 3D area (from ``X`` when not given).  0 for a
    mesh without seams, NaN for no faces or zero area.
    """
    if len(X) == 0:
        return float("nan")
    h = seam_edges(edge3d, edgeuv)
    f, e = h // 3, h % 3
    length = float(np.linalg.norm(X[f, (e + 1) % 3] - X[f, e], axis=1).sum())
    if area_total is None:
        area_total = float(0.5 * np.linalg.norm(np.cross(X[:, 1] - X[:, 0], X[:, 2] - X[:, 0]), axis=1).sum())
    return length / float(np.sqrt(area_total / np.pi)) if area_total > 0 else float("nan")
