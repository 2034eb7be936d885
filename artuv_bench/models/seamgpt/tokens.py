"""Seams as token sequences, SeamGPT's representation (numpy only).

A seam is a set of mesh-edge segments.  Each segment is its two endpoints, each
endpoint three coordinates quantised to ``N_BITS = 10`` bits: six tokens per
segment.  The mesh is first normalised into the unit cube (:func:`normalize`):
the bounding box is centred at the origin and its longest side scaled to 1, so
coordinates lie in ``[-0.5, 0.5]``; :func:`denormalize` is the inverse.

Order (the canonical sequence of a seam set): an endpoint is written as its
quantised ``(y, z, x)`` (:data:`COORD_ORDER`), which is also its sort key; the two
endpoints of a segment are sorted, then the segments ascending, lexicographically;
repeated segments (two edges in the same pair of cells) are written once.  The
sequence is ``[SOS, y0 z0 x0 y1 z1 x1, ..., EOS]``.

Vocabulary: tokens ``0 .. N_BINS-1`` are coordinate bins, then ``SOS``, ``EOS``,
``PAD`` (``VOCAB = N_BINS + 3``).  The paper's SeamGPT reads up to
:data:`MAX_TOKENS` tokens.

:func:`detokenize` turns any sequence back into seam edges on a given mesh (a
model's output included): it never fails on a malformed sequence (see
:func:`parse`), snaps points to mesh vertices, joins them along mesh edges and,
by default, repairs the cut so every chart is a disk
(:func:`artuv_bench.geometry.cutgraph.repair_cuts`).  Seam ids are welded vertex ids, i.e.
indices into ``artuv_bench.io.loaders.weld(V)[1]``, for ``V`` raw or welded alike.
"""
from __future__ import annotations

import numpy as np

N_BITS = 10
N_BINS = 1 << N_BITS                      # 1024 coordinate values
SOS, EOS, PAD = N_BINS, N_BINS + 1, N_BINS + 2
VOCAB = N_BINS + 3
TOKENS_PER_SEGMENT = 6
COORD_ORDER = (1, 2, 0)                   # an endpoint is written (y, z, x), its sort key too
MAX_TOKENS = 36_864                       # SeamGPT's longest sequence (ArtUV supplement)


def normalize(V: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """``(Vn, center, scale)`` with ``Vn = (V - center) / scale`` in ``[-0.5, 0.5]^3``.

    ``center`` is the bounding-box centre, ``scale`` its longest side (1 for a point or no vertices).
    """
    V = np.asarray(V, dtype=np.float64).reshape(-1, 3)
    if len(V) == 0:
        return V.copy(), np.zeros(3), 1.0
    lo, hi = V.min(axis=0), V.max(axis=0)
    center = (lo + hi) / 2
    scale = float((hi - lo).max())
    scale = scale if scale > 0 else 1.0
    return (V - center) / scale, center, scale


def denormalize(Vn: np.ndarray, center: np.ndarray, scale: float) -> np.ndarray:
    """Inverse of :func:`normalize`."""
    return np.asarray(Vn, dtype=np.float64) * scale + np.asarray(center, dtype=np.float64)


def quantize(Vn: np.ndarray) -> np.ndarray:
    """Normalised coordinates -> bins ``0 .. N_BINS-1`` (``N_BINS`` equal cells over ``[-0.5, 0.5]``)."""
    q = np.floor((np.asarray(Vn, dtype=np.float64) + 0.5) * N_BINS)
    return np.clip(q, 0, N_BINS - 1).astype(np.int64)


def dequantize(q: np.ndarray) -> np.ndarray:
    """Bins -> the normalised coordinate of each cell's centre."""
    return (np.asarray(q, dtype=np.float64) + 0.5) / N_BINS - 0.5


def _cell_id(q: np.ndarray) -> np.ndarray:
    """``(..., 3)`` bins in x, y, z -> one int64 per cell, ordered like ``(y, z, x)``."""
    q = np.asarray(q, dtype=np.int64)
    return (q[..., 1] * N_BINS + q[..., 2]) * N_BINS + q[..., 0]


def segments(V: np.ndarray, seams: np.ndarray) -> np.ndarray:
    """``(k, 2, 3) int64``: the canonical segments of ``seams`` as bins, written in :data:`COORD_ORDER`."""
    from ...geometry import weld

    _, W = weld(np.asarray(V, dtype=np.float64).reshape(-1, 3))
    seams = np.asarray(seams, dtype=np.int64).reshape(-1, 2)
    if len(seams) == 0:
        return np.zeros((0, 2, 3), np.int64)
    q = quantize(normalize(W)[0])[:, list(COORD_ORDER)]
    ends = q[seams]                                            # (s, 2, 3)
    cid = _cell_id(q[:, [2, 0, 1]])[seams]                     # back to x, y, z for the id
    swap = cid[:, 0] > cid[:, 1]
    ends[swap] = ends[swap][:, ::-1]
    flat = np.unique(ends.reshape(-1, 6), axis=0)              # lexicographic == the canonical order
    return flat.reshape(-1, 2, 3)


def tokenize(V: np.ndarray, seams: np.ndarray, max_tokens: int | None = None) -> np.ndarray:
    """``int64`` token sequence ``[SOS, ..., EOS]`` of the seam edges ``seams (s, 2)`` of a mesh with vertices ``V``.

    ``max_tokens`` (``SOS`` and ``EOS`` included) keeps the first whole segments that fit.
    """
    body = segments(V, seams).reshape(-1)
    if max_tokens is not None:
        room = max(0, (int(max_tokens) - 2) // TOKENS_PER_SEGMENT) * TOKENS_PER_SEGMENT
        body = body[:room]
    return np.concatenate([[SOS], body, [EOS]]).astype(np.int64)


def parse(tokens) -> np.ndarray:
    """``(k, 2, 3) int64`` bins in ``x, y, z`` order from any token sequence, never raising.

    The content runs from after the first ``SOS`` (or the start) to the first ``EOS`` after it
    (or the end).  Inside it every token that is not a coordinate bin (a stray ``SOS``, ``PAD``,
    anything out of range or not an integer) is dropped; the rest is read six at a time and an
    incomplete trailing segment is dropped.
    """
    try:
        t = np.asarray(tokens, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError):
        try:
            t = np.array([float(x) if isinstance(x, (int, float, np.number)) else np.nan
                          for x in np.asarray(tokens, dtype=object).reshape(-1)])
        except Exception:
            return np.zeros((0, 2, 3), np.int64)
    ok = np.isfinite(t) & (t == np.round(t))
    t = np.where(ok, t, -1).astype(np.int64)
    start = np.flatnonzero(t == SOS)
    s = int(start[0]) + 1 if len(start) else 0
    end = np.flatnonzero(t[s:] == EOS)
    t = t[s:s + int(end[0])] if len(end) else t[s:]
    t = t[(t >= 0) & (t < N_BINS)]
    k = len(t) // TOKENS_PER_SEGMENT
    seg = t[:k * TOKENS_PER_SEGMENT].reshape(k, 2, 3)
    inv = np.argsort(COORD_ORDER)                              # written (y, z, x) -> x, y, z
    return seg[:, :, inv]


def detokenize(tokens, V: np.ndarray, F: np.ndarray, *, repair: bool = True) -> np.ndarray:
    """Seam edges ``(s, 2) int64`` (welded vertex pairs, ``lo < hi``) of the mesh ``(V, F)`` from ``tokens``.

    1. Each endpoint's cell is matched against the cells of the mesh's (welded, used) vertices.
       A segment whose two cells hold the two ends of mesh edges gives those edges, all of them
       (edges of the same pair of cells are written once by :func:`tokenize`).
    2. Any other segment has each endpoint snapped to the nearest mesh vertex (``cKDTree`` on the
       normalised vertices, from the cell centre); adjacent vertices give their edge, distinct
       non-adjacent ones the shortest edge path between them (Dijkstra on the edge graph weighted
       by length); coincident or disconnected ends give nothing.
    3. With ``repair`` the cut graph is repaired so every chart is a disk
       (:func:`artuv_bench.geometry.cutgraph.repair_cuts`); without it the result is what the tokens say.
    """
    from ...geometry import weld

    V = np.asarray(V, dtype=np.float64).reshape(-1, 3)
    F = np.asarray(F, dtype=np.int64).reshape(-1, 3)
    seg = parse(tokens)
    index, W = weld(V)
    n = len(W)
    Fw = index[F] if len(F) else np.zeros((0, 3), np.int64)
    out = np.zeros(0, np.int64)
    if len(seg) and len(Fw):
        out = _edges_of_segments(seg, W, Fw)
    if repair:
        from ...geometry.cutgraph import repair_cuts
        return repair_cuts(V, F, np.column_stack([out // n, out % n]) if len(out) else np.zeros((0, 2), np.int64))
    return np.column_stack([out // n, out % n]).astype(np.int64).reshape(-1, 2)


def _edges_of_segments(seg: np.ndarray, W: np.ndarray, Fw: np.ndarray) -> np.ndarray:
    """Edge keys ``lo * n + hi`` of the welded mesh for parsed segments (see :func:`detokenize`)."""
    n = len(W)
    e = np.sort(Fw[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2), axis=1)
    e = e[e[:, 0] != e[:, 1]]
    ekey = np.unique(e[:, 0] * n + e[:, 1])
    ea, eb = ekey // n, ekey % n
    Wn = normalize(W)[0]
    cell = _cell_id(quantize(Wn))
    # 1. cell-pair matching
    ca, cb = cell[ea], cell[eb]
    lo, hi = np.minimum(ca, cb), np.maximum(ca, cb)
    sc = _cell_id(seg)                                          # (k, 2)
    slo, shi = np.minimum(sc[:, 0], sc[:, 1]), np.maximum(sc[:, 0], sc[:, 1])
    big = np.int64(N_BINS) ** 3
    epair, spair = lo * big + hi, slo * big + shi
    found = ekey[np.isin(epair, spair)]
    rest = seg[~np.isin(spair, epair)]
    if not len(rest):
        return found
    # 2. snap to the nearest vertex, join along the shortest edge path
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import dijkstra
    from scipy.spatial import cKDTree

    used = np.unique(Fw)
    tree = cKDTree(Wn[used])
    _, near = tree.query(dequantize(rest.reshape(-1, 3)))
    ends = used[near].reshape(-1, 2)
    ends = np.sort(ends[ends[:, 0] != ends[:, 1]], axis=1)
    ends = np.unique(ends, axis=0)
    k = ends[:, 0] * n + ends[:, 1]
    adjacent = np.isin(k, ekey)
    paths = [k[adjacent]]
    far = ends[~adjacent]
    if len(far):
        length = np.linalg.norm(W[ea] - W[eb], axis=1)
        graph = coo_matrix((length + 1e-300, (ea, eb)), shape=(n, n)).tocsr()
        src = np.unique(far[:, 0])
        for i in range(0, len(src), 64):
            chunk = src[i:i + 64]
            _, pred = dijkstra(graph, directed=False, indices=chunk, return_predecessors=True)
            row = {int(s): j for j, s in enumerate(chunk)}
            for a, b in far[np.isin(far[:, 0], chunk)].tolist():
                p = pred[row[a]]
                if p[b] < 0:
                    continue                                  # another component: nothing to join
                path, x = [], b
                while x != a:
                    y = int(p[x])
                    path.append(min(x, y) * n + max(x, y))
                    x = y
                paths.append(np.array(path, np.int64))
    return np.unique(np.concatenate([found, *paths]))
