"""Variational Shape Approximation charts: a geometric seam baseline.

Cohen-Steiner, Alliez and Desbrun, "Variational Shape Approximation", SIGGRAPH 2004,
with the L^{2,1} metric: a chart (region) R_i has a proxy normal N_i and the error
of a face f is ``area(f) |n_f - N_i|^2``.  Lloyd iterations alternate

* partitioning: a global priority queue floods the faces from one seed face per
  proxy, always assigning the (face, proxy) pair of least error next, so regions
  are connected and grow into the faces they fit best;
* fitting: N_i is the area-weighted mean normal of R_i, and the new seed the face
  of R_i with the least error.

Charts are added the VSA way (a new proxy at the worst face of every region
over the limit, then Lloyd again) until every face's normal is within
``angle_limit`` degrees of its chart's proxy (default 66, Smart UV Project's
default angle limit), or ``max_charts`` is reached.  With a limit below 90
degrees a chart is close to a height field over its proxy plane, so it flattens
with little distortion and is never a closed surface (though it can be an annulus
or have handles).  Every connected component gets at least one proxy.

The partition is VSA's priority-queue flood, inherently sequential: it is the one
Python loop over faces here (a few microseconds per face and flood; a 13k-face
mesh takes a few seconds in all).  Lloyd-clustered charts for texture atlases are the idea
of Sander et al., "Multi-chart geometry images", SGP 2003; D-Charts (Julius et al.
2005) refine it.  The seams are the chart boundaries, repaired to disks by the
seam provider (:mod:`artuv_bench.evaluation.seam_providers`).
"""
from __future__ import annotations

import heapq

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from . import weld


def _dual(Fw: np.ndarray) -> tuple[list[list[int]], np.ndarray, np.ndarray]:
    """Face adjacency across welded edges (consecutive faces around a non-manifold edge are adjacent)."""
    m = len(Fw)
    n = int(Fw.max()) + 1 if m else 1
    a, b = Fw.reshape(-1), Fw[:, [1, 2, 0]].reshape(-1)
    key = np.minimum(a, b) * n + np.maximum(a, b)
    order = np.argsort(key, kind="stable")
    k = key[order]
    same = np.flatnonzero(k[1:] == k[:-1])
    i, j = order[same] // 3, order[same + 1] // 3
    keep = i != j
    i, j = i[keep], j[keep]
    g = coo_matrix((np.ones(len(i)), (i, j)), shape=(m, m)).tocsr()
    g = (g + g.T).tocsr()
    nbrs = [g.indices[g.indptr[f]:g.indptr[f + 1]].tolist() for f in range(m)]
    return nbrs, key, order


def _flood(nbrs, normals, area, seeds, proxies) -> np.ndarray:
    m = len(nbrs)
    labels = [-1] * m
    nx, ny, nz = normals[:, 0].tolist(), normals[:, 1].tolist(), normals[:, 2].tolist()
    ar = area.tolist()
    P = proxies.tolist()
    heap: list[tuple[float, int, int]] = []
    push = heapq.heappush
    for i, s in enumerate(seeds.tolist()):
        labels[s] = i
    for i, s in enumerate(seeds.tolist()):
        px, py, pz = P[i]
        for g in nbrs[s]:
            if labels[g] < 0:
                push(heap, (ar[g] * ((nx[g] - px) ** 2 + (ny[g] - py) ** 2 + (nz[g] - pz) ** 2), g, i))
    pop = heapq.heappop
    while heap:
        _, f, i = pop(heap)
        if labels[f] >= 0:
            continue
        labels[f] = i
        px, py, pz = P[i]
        for g in nbrs[f]:
            if labels[g] < 0:
                push(heap, (ar[g] * ((nx[g] - px) ** 2 + (ny[g] - py) ** 2 + (nz[g] - pz) ** 2), g, i))
    return np.asarray(labels, dtype=np.int64)


def _fit(normals, area, labels, k, fallback):
    P = np.stack([np.bincount(labels, weights=area * normals[:, c], minlength=k) for c in range(3)], axis=1)
    norm = np.linalg.norm(P, axis=1)
    P = np.where(norm[:, None] > 1e-300, P / np.maximum(norm, 1e-300)[:, None], fallback)
    return P


def vsa_labels(V: np.ndarray, F: np.ndarray, *, angle_limit: float = 66.0, max_charts: int = 2000,
               lloyd_iterations: int = 2, max_rounds: int = 15, faces_per_seed: int = 2000) -> np.ndarray:
    """``(m,) int64`` chart of every face of ``(V, F)`` (welded exactly), connected, numbered from 0.

    ``lloyd_iterations`` per round (fewer when the seeds stop moving), at most ``max_rounds``
    rounds of proxy insertion; the first proxies are one per connected component and one per
    ``faces_per_seed`` faces (drawn by area, fixed seed: deterministic).
    """
    index, W = weld(np.asarray(V, dtype=np.float64))
    Fw = index[np.asarray(F, dtype=np.int64).reshape(-1, 3)]
    m = len(Fw)
    if m == 0:
        return np.zeros(0, np.int64)
    cr = np.cross(W[Fw[:, 1]] - W[Fw[:, 0]], W[Fw[:, 2]] - W[Fw[:, 0]])
    dbl = np.linalg.norm(cr, axis=1)
    area = dbl / 2
    normals = np.where(dbl[:, None] > 0, cr / np.where(dbl > 0, dbl, 1.0)[:, None], 0.0)
    nbrs, _, _ = _dual(Fw)
    ii = np.repeat(np.arange(m), [len(x) for x in nbrs])
    jj = np.concatenate([np.asarray(x, np.int64) for x in nbrs]) if len(ii) else np.zeros(0, np.int64)
    _, comp = connected_components(coo_matrix((np.ones(len(ii)), (ii, jj)), shape=(m, m)), directed=False)
    # one seed per connected component (its largest face), plus one per faces_per_seed faces
    # drawn by area with a fixed generator, so large meshes need fewer insertion rounds
    order = np.lexsort((-area, comp))
    seeds = order[np.r_[True, comp[order][1:] != comp[order][:-1]]]
    extra = min(m // faces_per_seed, max_charts) - len(seeds)
    if extra > 0 and area.sum() > 0:
        pick = np.random.default_rng(0).choice(m, size=extra, replace=False, p=area / area.sum())
        seeds = np.union1d(seeds, pick)
    proxies = normals[seeds].copy()
    cos_limit = np.cos(np.radians(angle_limit))
    labels = np.zeros(m, np.int64)
    for _ in range(max_rounds):
        for _ in range(lloyd_iterations):
            labels = _flood(nbrs, normals, area, seeds, proxies)
            proxies = _fit(normals, area, labels, len(seeds), proxies)
            dev = np.where(area > 0, 1.0 - (normals * proxies[labels]).sum(axis=1), 2.0)
            o = np.lexsort((-area, dev, labels))     # per region: least deviation, then largest
            new = o[np.r_[True, labels[o][1:] != labels[o][:-1]]]
            if np.array_equal(new, seeds):
                break
            seeds = new
        dev = np.where(area > 0, 1.0 - (normals * proxies[labels]).sum(axis=1), 0.0)
        worst = dev > 1.0 - cos_limit
        worst[seeds] = False
        if not worst.any() or len(seeds) >= max_charts:
            break
        # a new proxy at the worst face of every region over the limit
        o = np.lexsort((-dev, labels))
        o = o[worst[o]]
        add = o[np.r_[True, labels[o][1:] != labels[o][:-1]]][: max_charts - len(seeds)]
        seeds = np.concatenate([seeds, add])
        proxies = np.concatenate([proxies, normals[add]])
    labels = _flood(nbrs, normals, area, seeds, proxies)
    _, labels = np.unique(labels, return_inverse=True)
    return labels.reshape(-1).astype(np.int64)


def label_seams(V: np.ndarray, F: np.ndarray, labels: np.ndarray) -> np.ndarray:
    """Welded edges ``(s, 2) int64`` whose faces lie in different charts (``labels (m,)``)."""
    index, W = weld(np.asarray(V, dtype=np.float64))
    Fw = index[np.asarray(F, dtype=np.int64).reshape(-1, 3)]
    n = len(W)
    a, b = Fw.reshape(-1), Fw[:, [1, 2, 0]].reshape(-1)
    key = np.minimum(a, b) * n + np.maximum(a, b)
    lab = np.repeat(np.asarray(labels, np.int64), 3)
    o = np.lexsort((lab, key))
    k, lb = key[o], lab[o]
    differ = (k[1:] == k[:-1]) & (lb[1:] != lb[:-1])
    s = np.unique(k[1:][differ])
    return np.column_stack([s // n, s % n]).astype(np.int64).reshape(-1, 2)
