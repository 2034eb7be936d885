"""Cut-graph repair: add seams until every chart of the cut mesh is a topological disk.

A chart is a disk when it is manifold, has one boundary loop and Euler
characteristic 1 (:attr:`artuv_bench.geometry.charts.Chart.is_disk`).  Seam sets
from a model or a segmentation often leave closed charts (a sphere with no
seam), annuli (a washer's face), charts with handles (a mug with its handle) or
non-manifold edges.  :func:`repair_cuts` adds seams, and only to charts that are
not disks, so seams that already give disks come back unchanged:

1. every non-manifold welded edge (more than two faces) becomes a seam;
2. per non-disk chart of the cut mesh, a cut graph (Eppstein's tree-cotree,
   with Erickson and Whittlesey's greedy loop choice) on the closed surface made
   by capping every boundary loop with a cone (an apex vertex, edges of length
   ~0): T is the shortest-path tree from the first loop's apex (or from a vertex
   of a closed chart), C* a maximum spanning tree of the dual graph over the edges
   not in T, weighted by the length of each edge's loop through T; each edge in
   neither closes one handle loop (2g of them, for genus g).  The cut is those
   loops plus the T-path from every other apex to the root (shortest paths joining
   the boundary loops), pruned of dangling stems that end at no apex (2-core);
3. a closed chart of genus 0 (a sphere) gets one shortest path between two far
   apart vertices (two sweeps of Dijkstra; at least two edges, as a single cut
   edge does not open the surface);
4. cut again and check; a chart still not a disk after ``max_rounds`` (faces with
   a repeated welded vertex can never be) has all its edges cut, which makes each
   of its non-degenerate faces a disk.

Eppstein, "Dynamic generators of topologically embedded graphs", SODA 2003;
Erickson and Whittlesey, "Greedy optimal homotopy and homology generators", SODA 2005.
"""
from __future__ import annotations

from collections import deque

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components, dijkstra, minimum_spanning_tree

from . import weld
from .islands import chart_topology, edge_table


def _pairs(keys: np.ndarray, n: int) -> np.ndarray:
    return np.column_stack([keys // n, keys % n]).astype(np.int64).reshape(-1, 2)


def _cut_graph(Fc: np.ndarray, Vc: np.ndarray, labels: np.ndarray, bad: np.ndarray) -> np.ndarray:
    """Cut-mesh edges (pairs of cut-vertex ids) whose cutting makes every chart in ``bad`` a disk.

    Works on the closed surface S' made by capping every boundary loop with a cone
    (apex ``n + loop``, virtual edges of length ~0), where the tree-cotree is standard.
    """
    faces = np.flatnonzero(bad[labels])
    Fb = Fc[faces]
    n = len(Vc)
    keys, _, counts = edge_table(Fb, n)
    bnd = keys[counts == 1]
    ba, bb = bnd // n, bnd % n
    vchart = np.full(n, -1, np.int64)
    vchart[Fb.reshape(-1)] = np.repeat(labels[faces], 3)
    loop_of = np.full(n, -1, np.int64)
    n_loops = 0
    if len(bnd):
        g = coo_matrix((np.ones(len(bnd)), (ba, bb)), shape=(n, n))
        comp = connected_components(g, directed=False)[1]
        bv = np.unique(np.concatenate([ba, bb]))
        _, loop_of[bv] = np.unique(comp[bv], return_inverse=True)
        n_loops = int(loop_of.max()) + 1
    NA = n + n_loops
    apex = n + loop_of[ba] if len(bnd) else np.zeros(0, np.int64)
    Fa = np.concatenate([Fb, np.column_stack([apex, ba, bb]).reshape(-1, 3)])
    achart = np.concatenate([vchart, np.zeros(n_loops, np.int64)])
    if n_loops:
        achart[apex] = vchart[ba]
    akeys, ainv, acounts = edge_table(Fa, NA)
    ea, eb = akeys // NA, akeys % NA
    real = eb < n
    scale = float(np.linalg.norm(Vc[ea[real]] - Vc[eb[real]], axis=1).mean()) if real.any() else 1.0
    elen = np.full(len(akeys), 1e-9 * scale)
    elen[real] = np.linalg.norm(Vc[ea[real]] - Vc[eb[real]], axis=1) + 1e-12 * scale
    charts = np.unique(labels[faces])
    first_apex = {}
    for a in range(n, NA):                         # a chart with boundary is rooted at its first loop's apex
        first_apex.setdefault(int(achart[a]), a)
    used = np.flatnonzero(vchart >= 0)
    first_vertex = dict(zip(*(x.tolist() for x in np.unique(vchart[used], return_index=True))))
    roots = np.array([first_apex.get(c, int(used[first_vertex[c]])) for c in charts.tolist()], np.int64)
    graph = coo_matrix((elen, (ea, eb)), shape=(NA, NA)).tocsr()
    dist, pred, _ = dijkstra(graph, directed=False, indices=roots, return_predecessors=True, min_only=True)
    dist = np.where(np.isfinite(dist), dist, 0.0)
    tv = np.flatnonzero(pred >= 0)
    tp = pred[tv]
    tree_edge = np.full(NA, -1, np.int64)
    tree_edge[tv] = np.searchsorted(akeys, np.minimum(tv, tp) * NA + np.maximum(tv, tp))
    in_tree = np.zeros(len(akeys), bool)
    in_tree[tree_edge[tv]] = True
    # dual spanning tree over the edges not in T: maximum spanning tree of the loop lengths
    he_face = np.repeat(np.arange(len(Fa)), 3)
    order = np.argsort(ainv, kind="stable")
    first = np.searchsorted(ainv[order], np.arange(len(akeys)))
    cand = np.flatnonzero((acounts == 2) & ~in_tree)
    f1, f2 = he_face[order[first[cand]]], he_face[order[first[cand] + 1]]
    loop_len = dist[ea[cand]] + dist[eb[cand]] + elen[cand]
    w = loop_len.max(initial=0.0) * 1.01 + 1e-9 * scale - loop_len
    flo, fhi = np.minimum(f1, f2), np.maximum(f1, f2)
    o = np.lexsort((w, fhi, flo))
    flo, fhi, w, cand_o = flo[o], fhi[o], w[o], cand[o]
    rep = np.r_[True, (flo[1:] != flo[:-1]) | (fhi[1:] != fhi[:-1])] if len(o) else np.zeros(0, bool)
    m = len(Fa)
    mst = minimum_spanning_tree(coo_matrix((w[rep], (flo[rep], fhi[rep])), shape=(m, m)).tocsr()).tocoo()
    tree_pairs = np.minimum(mst.row, mst.col).astype(np.int64) * m + np.maximum(mst.row, mst.col)
    crossed = np.zeros(len(akeys), bool)
    crossed[cand_o[rep][np.isin(flo[rep] * m + fhi[rep], tree_pairs)]] = True
    left = cand[~crossed[cand]]                    # each closes one handle loop through T
    cut = np.zeros(len(akeys), bool)
    cut[left] = True
    on_cut = np.zeros(NA, bool)

    def climb(x: int) -> None:
        while not on_cut[x]:
            on_cut[x] = True
            e = tree_edge[x]
            if e < 0:
                return
            cut[e] = True
            x = int(pred[x])

    for e in left:
        climb(int(ea[e]))
        climb(int(eb[e]))
    for a in range(n, NA):                         # every boundary loop joins its chart's root
        climb(a)
    cut = _two_core(ea, eb, cut, NA, anchored=np.arange(NA) >= n)
    has_cut = np.zeros(int(labels.max()) + 1, bool)
    has_cut[achart[ea[cut & real]]] = True
    spheres = [int(c) for c in charts if int(c) not in first_apex and not has_cut[c]]
    if spheres:                                    # closed, genus 0: one long shortest path
        cut |= _sphere_paths(spheres, akeys, ea, eb, elen, achart, NA)
    # real edges that are not already boundary of the cut mesh
    keep = cut & real & (acounts == 2) & ~np.isin(akeys, (ba * NA + bb) if len(bnd) else [])
    return np.column_stack([ea[keep], eb[keep]])


def _two_core(ea, eb, mask, n, anchored) -> np.ndarray:
    """The edges of ``mask`` left after repeatedly removing edges at non-anchored vertices of degree one."""
    idx = np.flatnonzero(mask)
    deg = np.bincount(np.concatenate([ea[idx], eb[idx]]), minlength=n)
    inc: dict[int, list[int]] = {}
    for e in idx.tolist():
        inc.setdefault(int(ea[e]), []).append(e)
        inc.setdefault(int(eb[e]), []).append(e)
    alive = mask.copy()
    q = deque(int(x) for x in np.flatnonzero((deg == 1) & ~anchored))
    while q:
        x = q.popleft()
        if deg[x] != 1:
            continue
        for e in inc[x]:
            if alive[e]:
                alive[e] = False
                y = int(eb[e] if ea[e] == x else ea[e])
                deg[x] -= 1
                deg[y] -= 1
                if deg[y] == 1 and not anchored[y]:
                    q.append(y)
                break
    return alive


def _sphere_paths(spheres, keys, ea, eb, elen, vchart, n) -> np.ndarray:
    """A shortest path between two far apart vertices (two Dijkstra sweeps) of every closed genus-0 chart."""
    sel = np.flatnonzero(np.isin(vchart[ea], spheres))
    graph = coo_matrix((elen[sel], (ea[sel], eb[sel])), shape=(n, n)).tocsr()
    graph = graph + graph.T
    cand = np.flatnonzero(np.isin(vchart, spheres))
    starts = cand[np.unique(vchart[cand], return_index=True)[1]]

    def farthest(src):
        d, pred, _ = dijkstra(graph, directed=False, indices=src, return_predecessors=True, min_only=True)
        d = np.where(np.isfinite(d), d, -1.0)
        order = np.lexsort((-d, vchart))           # per chart, the farthest vertex first
        head = order[np.r_[True, vchart[order][1:] != vchart[order][:-1]]]
        return head[np.isin(vchart[head], spheres)], pred

    a, _ = farthest(starts)
    ends, pred = farthest(a)
    cut = np.zeros(len(keys), bool)
    for b in ends.tolist():
        path = [b]
        while pred[path[-1]] >= 0:
            path.append(int(pred[path[-1]]))
        if len(path) == 2:                         # adjacent: go on to a third vertex
            row = graph.indices[graph.indptr[path[-1]]:graph.indptr[path[-1] + 1]]
            extra = [int(x) for x in row if x != path[0]]
            path += extra[:1]
        for x, y in zip(path[:-1], path[1:]):
            i = np.searchsorted(keys, min(x, y) * n + max(x, y))
            cut[i] = True
    return cut


def repair_cuts(V: np.ndarray, F: np.ndarray, seams: np.ndarray, *, max_rounds: int = 3) -> np.ndarray:
    """``seams`` plus the seams that make every chart of ``(V, F)`` cut along them a disk.

    ``V, F`` are the mesh (welded exactly here, :func:`artuv_bench.io.loaders.weld`), ``seams``
    ``(s, 2)`` welded vertex pairs; returns ``(s', 2) int64`` sorted unique pairs ``lo < hi``
    containing every input seam.  Charts that are disks already get no new seam.
    """
    from .charts import cut, edge_keys

    index, W = weld(np.asarray(V, dtype=np.float64))
    Fw = index[np.asarray(F, dtype=np.int64).reshape(-1, 3)]
    n = len(W)
    seams = np.asarray(seams, dtype=np.int64).reshape(-1, 2)
    S = np.unique(edge_keys(seams, n)) if len(seams) else np.zeros(0, np.int64)
    if len(Fw) == 0:
        return _pairs(S, n)
    keys, _, counts = edge_table(Fw, n)
    S = np.union1d(S, keys[counts > 2])            # a non-manifold edge cannot be inside a disk
    for r in range(max_rounds):
        Fc, vert_of, labels = cut(Fw, n, _pairs(S, n))
        bad = ~chart_topology(Fc, len(vert_of), labels)["is_disk"]
        if not bad.any():
            break
        add = np.zeros(0, np.int64)
        if r < max_rounds - 1:
            e = _cut_graph(Fc, W[vert_of], labels, bad)
            add = np.setdiff1d(edge_keys(vert_of[e], n), S) if len(e) else add
        if not len(add):                           # last round or no progress: cut every edge of the chart
            add = edge_table(Fw[bad[labels]], n)[0]
        S = np.union1d(S, add)
    return _pairs(S, n)
