"""UV islands and seams from corner UVs: the package's one definition of both.

Definition (the one ``MANIFEST.csv`` counts with): on the position-welded mesh,
two faces are in the same island when they share an edge whose corner UVs agree
at both ends.  An island vertex is a (welded position, UV) pair, so each island
is a mesh of its own whose boundary is the island's UV boundary.

Half-edge ``e`` of face ``f`` (``3 f + e``) runs from corner ``e`` to corner ``(e + 1) % 3``.
Its *3D key* is its two welded vertex ids (unordered); its *UV key* adds the corner UVs
at both ends (:func:`halfedge_keys`).  Hence:

* islands are the faces joined through equal UV keys (:func:`island_labels`);
* a UV boundary edge (of its island) is a half-edge whose UV key no other half-edge has
  (:func:`uv_boundary`);
* a seam is a 3D edge used by two or more faces whose half-edges carry more than one UV
  key (:func:`seam_edges`).  Mesh (3D) boundary edges are never seams; each seam counts
  once, whatever the number of faces around it.

"Agree" has one parameter, ``uv_tol``: ``0`` compares UVs exactly (``-0.0 == 0.0``),
``uv_tol > 0`` compares them after snapping to a grid of that size (``round(uv / uv_tol)``).
A NaN UV agrees with nothing, not even with itself (a half-edge with a NaN end has a UV key
of its own).  Who uses which: a method's output shares UVs exactly, so the
metrics and a method's own seams use ``0``; an artist's file can store the two sides of an
uncut edge as separate UVs that differ by float noise, so the artist's seams
(:func:`artuv_bench.geometry.charts.uv_seams`) and the curation's split use
:data:`artuv_bench.geometry.UV_TOL`.

:func:`uv_index_charts` is a different grouping, on purpose: faces joined through shared UV
*indices* (``FUV``), what a packer is handed.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from . import rows_any, signed_areas_2d, triangle_areas_3d
from . import weld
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


def corner_uv_ids(corner_uv: np.ndarray, uv_tol: float = 0.0) -> np.ndarray:
    """``corner_uv : (m, 3, 2)`` -> ``(m, 3) int64``: UVs that agree (module docstring) get equal ids,
    dense ``0..k-1`` when all are finite; each corner with a NaN coordinate gets an id of its own."""
    c = np.ascontiguousarray(_quantise(np.asarray(corner_uv, dtype=np.float64).reshape(-1, 2), uv_tol),
                             dtype=np.float64) + 0.0
    # one complex number per UV: numpy sorts complex lexicographically, 8x faster than unique(axis=0)
    _, uvid = np.unique(c.view(np.complex128).reshape(-1), return_inverse=True)
    uvid = uvid.reshape(-1).astype(np.int64)
    nan = rows_any(np.isnan(c))
    if nan.any():
        uvid[nan] = uvid.max(initial=-1) + 1 + np.arange(int(nan.sum()))
    return uvid.reshape(-1, 3)


def first_index(ids: np.ndarray, n: int) -> np.ndarray:
    """``(n,) int64``: the first position in ``ids`` of each of the dense ids ``0..n-1`` (each occurs):
    ``np.unique(ids, return_index=True)[1]`` without the sort."""
    first = np.full(n, len(ids), dtype=np.int64)
    np.minimum.at(first, ids, np.arange(len(ids), dtype=np.int64))
    return first


def indexed_uv_ids(UV: np.ndarray, FUV: np.ndarray) -> np.ndarray:
    """:func:`corner_uv_ids` of ``UV[FUV]`` with ``uv_tol=0`` (the same ids), from the UV rows the
    faces use: ``UV : (k, 2)`` finite, ``FUV : (m, 3) int`` -> ``(m, 3) int64``.  Corners sharing a
    row share a UV, so only the used rows are sorted (fewer than the ``3 m`` corners)."""
    used = np.zeros(len(UV), dtype=bool)
    used[FUV.reshape(-1)] = True
    rows = np.flatnonzero(used)
    c = np.ascontiguousarray(UV[rows], dtype=np.float64) + 0.0
    _, ids = np.unique(c.view(np.complex128).reshape(-1), return_inverse=True)
    of_row = np.zeros(len(UV), dtype=np.int64)
    of_row[rows] = ids.reshape(-1)
    return of_row[FUV]


def halfedge_keys(pos_id: np.ndarray, corner_uv: np.ndarray, uv_tol: float = 0.0,
                  uvid: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """``pos_id : (m, 3) int`` welded vertex ids, ``corner_uv : (m, 3, 2)`` ->
    ``(edge3d (3m,) int64, edgeuv (3m,) int64)``: dense ids of every half-edge's 3D key
    and UV key, half-edge ``3 f + e`` being edge ``e`` of face ``f`` (module docstring).
    ``uvid``: :func:`corner_uv_ids` of ``corner_uv`` at ``uv_tol`` when the caller has it.
    """
    m = len(pos_id)
    a = pos_id[:, [0, 1, 2]].reshape(-1).astype(np.int64)
    b = pos_id[:, [1, 2, 0]].reshape(-1).astype(np.int64)
    uvid = corner_uv_ids(corner_uv, uv_tol) if uvid is None else uvid
    ua, ub = uvid[:, [0, 1, 2]].reshape(-1), uvid[:, [1, 2, 0]].reshape(-1)
    swap = a > b
    lo, hi = np.where(swap, b, a), np.where(swap, a, b)
    ulo, uhi = np.where(swap, ub, ua), np.where(swap, ua, ub)
    n = int(max(a.max(initial=0), b.max(initial=0))) + 1
    k = int(uvid.max(initial=0)) + 1
    if m and n * n * k * k < 2 ** 62:
        # one sort of the key (3D edge, low UV, high UV) gives both: the dense ids of a sorted key are
        # its ranks, and the 3D edge's are the ranks of the key's leading part (what np.unique gives)
        key = (lo * n + hi) * (k * k) + (ulo * k + uhi)
        order = np.argsort(key)
        ks = key[order]
        edgeuv, edge3d = np.empty(3 * m, dtype=np.int64), np.empty(3 * m, dtype=np.int64)
        edgeuv[order] = np.cumsum(np.r_[True, ks[1:] != ks[:-1]]) - 1
        ks //= k * k
        edge3d[order] = np.cumsum(np.r_[True, ks[1:] != ks[:-1]]) - 1
    else:
        _, edge3d = np.unique(lo * n + hi, return_inverse=True)
        E = int(edge3d.max(initial=0)) + 1
        if E * k * k < 2 ** 62:  # one key (edge, low UV, high UV): the same dense ids as the two steps below
            _, edgeuv = np.unique((edge3d * k + ulo) * k + uhi, return_inverse=True)
        else:
            _, uvpair = np.unique(ulo * k + uhi, return_inverse=True)
            _, edgeuv = np.unique(edge3d * (3 * m) + uvpair, return_inverse=True)
    edgeuv = edgeuv.reshape(-1)
    nan = rows_any(np.isnan(np.asarray(corner_uv, dtype=np.float64)).reshape(-1, 2)).reshape(m, 3)
    if nan.any():  # a NaN agrees with nothing, itself included: its half-edges' UV keys are all distinct
        he = (nan[:, [0, 1, 2]] | nan[:, [1, 2, 0]]).reshape(-1)
        edgeuv[he] = edgeuv.max() + 1 + np.arange(int(he.sum()))
        _, edgeuv = np.unique(edgeuv, return_inverse=True)
    return edge3d.reshape(-1), edgeuv.reshape(-1)


def island_labels(edgeuv: np.ndarray) -> np.ndarray:
    """``(m,) int64`` island of each face from the UV keys of its half-edges (``edgeuv (3m,)``,
    :func:`halfedge_keys`), numbered in order of each island's first face."""
    m = len(edgeuv) // 3
    if m == 0:
        return np.zeros(0, dtype=np.int64)
    k = int(edgeuv.max()) + 1
    from .jit import kernel
    compiled = kernel("artuv_bench.geometry.islands_kernel", "island_labels")
    if compiled is not None and edgeuv.min() >= 0 and len(edgeuv) == 3 * m:
        from numba.core.errors import NumbaError
        try:
            return compiled(np.ascontiguousarray(edgeuv, dtype=np.int64), k)
        except NumbaError:  # where it cannot compile: the sparse graph below (the same labels)
            pass
    g = coo_matrix((np.ones(3 * m), (np.repeat(np.arange(m), 3), m + edgeuv)), shape=(m + k, m + k))
    n, labels = connected_components(g, directed=False)
    labels = labels[:m]
    # renumber by first face so the order is a property of the mesh, not of scipy
    first = first_index(labels, n)  # every component holds a face (each key is a face's half-edge)
    remap = np.empty(len(first), dtype=np.int64)
    remap[np.argsort(first)] = np.arange(len(first))
    return remap[labels]


def face_island_labels(pos_id: np.ndarray, corner_uv: np.ndarray, uv_tol: float = 0.0) -> np.ndarray:
    """``pos_id : (m, 3)`` welded vertex ids, ``corner_uv : (m, 3, 2)`` -> ``(m,)`` island label.

    Labels are numbered in order of each island's first face.
    """
    if len(pos_id) == 0:
        return np.zeros(0, dtype=np.int64)
    return island_labels(halfedge_keys(pos_id, corner_uv, uv_tol)[1])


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


def seam_pairs(pos_id: np.ndarray, corner_uv: np.ndarray, uv_tol: float = 0.0) -> np.ndarray:
    """``(s, 2) int64`` seams as welded vertex pairs ``lo < hi`` (``lo == hi`` for an edge of a face
    with a repeated vertex), sorted, one row per seam (module docstring)."""
    pos_id = np.asarray(pos_id, dtype=np.int64).reshape(-1, 3)
    if len(pos_id) == 0:
        return np.zeros((0, 2), dtype=np.int64)
    h = seam_edges(*halfedge_keys(pos_id, corner_uv, uv_tol))
    f, e = h // 3, h % 3
    a, b = pos_id[f, e], pos_id[f, (e + 1) % 3]
    lo, hi = np.minimum(a, b), np.maximum(a, b)
    n = int(pos_id.max()) + 1
    keys = np.unique(lo * n + hi)
    return np.column_stack([keys // n, keys % n])


def uv_index_charts(FUV: np.ndarray, n_uv: int) -> tuple[np.ndarray, np.ndarray]:
    """``FUV : (m, 3)`` UV indices -> ``(face_chart (m,), uv_chart (n_uv,))``: the components of faces
    joined through a shared UV *index* (a corner is enough), and the component of every UV vertex.

    Not the islands: what a packer is handed is the indexed UV mesh, so its charts are these
    (:func:`artuv_bench.evaluation.packer.counter_clockwise` mirrors them as units).  Labels are scipy's.
    """
    m = len(FUV)
    g = coo_matrix((np.ones(3 * m), (np.repeat(np.arange(m), 3), m + FUV.reshape(-1))),
                   shape=(m + n_uv, m + n_uv))
    _, lab = connected_components(g, directed=False)
    return lab[:m], lab[m:]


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


def edge_table(F: np.ndarray, n: int):
    """Undirected edges of ``F`` over ``n`` vertices: ``(keys (e,), inverse (3m,), counts (e,))``, an edge
    ``(a, b)``, ``a <= b``, as the key ``a * n + b``; half-edge ``3f + c`` is corner ``c`` -> ``c + 1``."""
    a = F[:, [0, 1, 2]].reshape(-1)
    b = F[:, [1, 2, 0]].reshape(-1)
    key = np.minimum(a, b) * n + np.maximum(a, b)
    keys, inv, counts = np.unique(key, return_inverse=True, return_counts=True)
    return keys, inv.reshape(-1), counts


def chart_topology(Fc: np.ndarray, n_cut: int, labels: np.ndarray, n_charts: int | None = None
                   ) -> dict[str, np.ndarray]:
    """Per chart ``labels (m,)`` of the faces ``Fc (m, 3)`` over ``n_cut`` vertices (charts share no
    vertex, as after :func:`artuv_bench.geometry.charts.cut`): vertices, edges, faces, Euler
    characteristic, boundary loops, non-manifold edges and ``is_disk``, all ``(C,)`` arrays
    (``C = n_charts``, or the largest label + 1).

    The vertices of a chart are those its faces use; its boundary loops are the connected
    components of its boundary edges (edges of one face); a topological disk has one boundary
    loop, Euler characteristic 1 and no edge of three or more faces.
    """
    Fc = np.asarray(Fc, dtype=np.int64).reshape(-1, 3)
    labels = np.asarray(labels, dtype=np.int64)
    C = (int(labels.max()) + 1 if len(labels) else 0) if n_charts is None else int(n_charts)
    keys, inv, counts = edge_table(Fc, n_cut)
    face_of_half = np.repeat(np.arange(len(Fc)), 3)
    edge_chart = np.empty(len(keys), np.int64)
    edge_chart[inv] = labels[face_of_half]
    vchart = np.full(n_cut, -1, np.int64)
    vchart[Fc.reshape(-1)] = np.repeat(labels, 3)
    used = vchart >= 0
    nv = np.bincount(vchart[used], minlength=C)
    ne = np.bincount(edge_chart, minlength=C)
    nf = np.bincount(labels, minlength=C)
    bnd = counts == 1
    loops = np.zeros(C, np.int64)
    if bnd.any():
        a, b = keys[bnd] // n_cut, keys[bnd] % n_cut
        g = coo_matrix((np.ones(len(a)), (a, b)), shape=(n_cut, n_cut))
        comp = connected_components(g, directed=False)[1]
        pairs = np.unique(edge_chart[bnd] * (n_cut + 1) + comp[a])
        loops = np.bincount(pairs // (n_cut + 1), minlength=C)
    nm = np.bincount(edge_chart[counts > 2], minlength=C)
    euler = nv - ne + nf
    return {"vertices": nv, "edges": ne, "faces": nf, "euler": euler, "boundary_loops": loops,
            "nonmanifold_edges": nm, "is_disk": (loops == 1) & (euler == 1) & (nm == 0)}


def topology(F: np.ndarray, n_vertices: int) -> dict:
    """Boundary loops, Euler characteristic and non-manifold edges of a triangle mesh
    (:func:`chart_topology` of one chart; the Euler characteristic of no faces is ``n_vertices``)."""
    return topology_many([F], [n_vertices])[0]


def topology_many(faces: list[np.ndarray], n_vertices: list[int]) -> list[dict]:
    """:func:`topology` of many meshes (the islands of a primitive): one :func:`chart_topology` call
    with the meshes stacked, their vertex ids offset so they share no vertex, each mesh a chart."""
    n = len(faces)
    if n == 0:
        return []
    nf = np.array([len(F) for F in faces], dtype=np.int64)
    nv = np.asarray(n_vertices, dtype=np.int64)
    offset = np.concatenate([[0], np.cumsum(nv)[:-1]])
    owner_f = np.repeat(np.arange(n), nf)
    if nf.sum():
        F = np.concatenate([np.asarray(f, dtype=np.int64).reshape(-1, 3) for f in faces]) + offset[owner_f, None]
        t = chart_topology(F, int(nv.sum()), owner_f, n)
        loops, euler, nonmanifold = t["boundary_loops"], t["euler"], t["nonmanifold_edges"]
    out = []
    for i in range(n):
        if nf[i] == 0:
            out.append({"boundary_loops": 0, "euler": int(nv[i]), "nonmanifold_edges": 0})
        else:
            out.append({"boundary_loops": int(loops[i]), "euler": int(euler[i]),
                        "nonmanifold_edges": int(nonmanifold[i])})
    return out
