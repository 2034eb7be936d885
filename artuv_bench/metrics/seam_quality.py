"""Predicted seams against reference (artist) seams: precision, recall, F1 and chart counts.

Seams are ``(s, 2)`` welded vertex pairs (:func:`artuv_bench.io.loaders.weld` of ``V``).
Distances are shortest edge-path distances on the welded mesh (a graph
approximation of the geodesic), from every vertex of the other seam set at once
(multi-source Dijkstra).  The distance of an edge ``(a, b)``'s midpoint to a seam
set whose vertex distances are ``d`` is

    min((d[a] + d[b]) / 2, min(d[a], d[b]) + |ab| / 2)

(linear interpolation of the distance field along the edge, bounded by walking to
the nearer end): 0 on the set's own edges, ``h`` for an edge parallel to it one
row of height ``h`` away.  With ``tol`` a fraction of the bounding-box diagonal:

* precision: share of predicted seam edges whose midpoint is within ``tol`` of the reference;
* recall: share of reference seam edges whose midpoint is within ``tol`` of the prediction;
* F1: their harmonic mean.

Edges are counted (not weighted by length).  Precision is NaN without predicted
edges and recall NaN without reference edges; F1 is NaN when either is, 0 when
both are 0.  ``charts_*`` count the connected components of faces joined across
non-seam edges (the charts of :func:`artuv_bench.geometry.charts.cut`).  These
compare seam sets, not UV layouts, so they are not in :data:`artuv_bench.metrics.METRICS`.
"""
from __future__ import annotations

import numpy as np

#: default tolerance: 1% of the bounding-box diagonal
DEFAULT_TOL = 0.01


def _keys(pairs: np.ndarray, n: int) -> np.ndarray:
    p = np.sort(np.asarray(pairs, dtype=np.int64).reshape(-1, 2), axis=1)
    p = p[p[:, 0] != p[:, 1]]
    return np.unique(p[:, 0] * n + p[:, 1])


def chart_count(Fw: np.ndarray, n: int, seam_keys: np.ndarray) -> int:
    """Connected components of the faces of ``Fw (m, 3)`` (welded ids) joined across edges not in ``seam_keys``."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    m = len(Fw)
    if m == 0:
        return 0
    a, b = Fw.reshape(-1), Fw[:, [1, 2, 0]].reshape(-1)
    key = np.minimum(a, b) * n + np.maximum(a, b)
    order = np.argsort(key, kind="stable")
    k = key[order]
    join = np.flatnonzero((k[1:] == k[:-1]) & ~np.isin(k[1:], seam_keys))
    i, j = order[join] // 3, order[join + 1] // 3
    return int(connected_components(coo_matrix((np.ones(len(i)), (i, j)), shape=(m, m)), directed=False)[0])


def _midpoint_distance(W, graph, sources, a, b, limit) -> np.ndarray:
    from scipy.sparse.csgraph import dijkstra

    if len(sources) == 0:
        return np.full(len(a), np.inf)
    d = dijkstra(graph, directed=False, indices=sources, min_only=True, limit=limit)
    half = np.linalg.norm(W[a] - W[b], axis=1) / 2
    with np.errstate(invalid="ignore"):
        return np.minimum((d[a] + d[b]) / 2, np.minimum(d[a], d[b]) + half)


def seam_quality(V: np.ndarray, F: np.ndarray, pred_seams: np.ndarray, ref_seams: np.ndarray,
                 tol: float = DEFAULT_TOL) -> dict[str, float]:
    """``dict(precision, recall, f1, charts_pred, charts_ref, edges_pred, edges_ref)`` (see module docstring).

    ``V (n, 3), F (m, 3)``: the mesh; ``pred_seams, ref_seams (s, 2) int``: welded vertex pairs;
    ``tol``: the distance tolerance as a fraction of the bounding-box diagonal.
    """
    from scipy.sparse import coo_matrix

    from ..geometry import weld

    index, W = weld(np.asarray(V, dtype=np.float64).reshape(-1, 3))
    Fw = index[np.asarray(F, dtype=np.int64).reshape(-1, 3)]
    n = len(W)
    P, R = _keys(pred_seams, n), _keys(ref_seams, n)
    out = {"precision": float("nan"), "recall": float("nan"), "f1": float("nan"),
           "charts_pred": float(chart_count(Fw, n, P)), "charts_ref": float(chart_count(Fw, n, R)),
           "edges_pred": float(len(P)), "edges_ref": float(len(R))}
    if len(Fw) == 0:
        return out
    e = np.unique(np.sort(Fw[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2), axis=1), axis=0)
    e = e[e[:, 0] != e[:, 1]]
    length = np.linalg.norm(W[e[:, 0]] - W[e[:, 1]], axis=1)
    graph = coo_matrix((length + 1e-300, (e[:, 0], e[:, 1])), shape=(n, n)).tocsr()
    diag = float(np.linalg.norm(W.max(axis=0) - W.min(axis=0))) if n else 0.0
    tol_abs = tol * diag
    limit = 2 * tol_abs + (length.max() if len(length) else 0.0)
    pa, pb, ra, rb = P // n, P % n, R // n, R % n
    if len(P):
        dist = _midpoint_distance(W, graph, np.unique(np.r_[ra, rb]), pa, pb, limit)
        out["precision"] = float(np.mean(dist <= tol_abs))
    if len(R):
        dist = _midpoint_distance(W, graph, np.unique(np.r_[pa, pb]), ra, rb, limit)
        out["recall"] = float(np.mean(dist <= tol_abs))
    p, r = out["precision"], out["recall"]
    if np.isfinite(p) and np.isfinite(r):
        out["f1"] = 2 * p * r / (p + r) if p + r > 0 else 0.0
    return out
