"""The evaluation's faster metric paths against the straightforward computations they replace, bit for
bit, on layouts built here (folded, stacked copies, mirrored charts, charts touching at a point):

* the separating-axis test that skips the tests of pairs an earlier test separated;
* the box sweep whose last entries are paired in one go;
* the shared-index test reading corner coordinates (and int32 indices);
* the classes of equal triangles skipped when a hash shows every triangle distinct;
* the half-edge keys' two dense ids from one sort, ``weld`` by a lexicographic sort;
* the boundary-alignment sums over the boundary half-edges only, the chart rectangles' octagon
  hull filter, sorted runs and multipoints from well-known binary;
* ``rows_all`` / ``rows_any``.
"""
import numpy as np
import pytest
import shapely

from artuv_bench.geometry import corner_signed_areas_2d, overlap, rows_all, rows_any, weld
from artuv_bench.geometry.mesh import Mesh
from artuv_bench.geometry.overlap import overlapping_pairs, separated
from artuv_bench.geometry.shapes import all_shapes, grid
from artuv_bench.metrics import compute_metrics
from artuv_bench.metrics import neatness as N
from artuv_bench.metrics.seams import corner_uv_ids, halfedge_keys, island_labels, uv_boundary


def same_bytes(r1, r2):
    return len(r1) == len(r2) and all(x.dtype == y.dtype and x.tobytes() == y.tobytes() for x, y in zip(r1, r2))


def charts(rng, n_charts=30):
    """``(UV, F)``: grid charts with their own indices, some perturbed into folds, some mirrored, some
    stacked copies of another, some shifted onto others."""
    UV, F, off = [], [], 0
    for k in range(n_charts):
        if UV and rng.random() < 0.2:
            c = int(rng.integers(len(UV)))
            P, f = UV[c], F[c] - F[c].min()  # a stacked copy, its own indices
        else:
            n = int(rng.integers(2, 9))
            P, f = grid(n, int(rng.integers(1, 6)))
            P = P.copy()
            inner = np.flatnonzero((P > 0).all(axis=1) & (P < 1).all(axis=1))
            P[inner] += rng.normal(scale=rng.choice([0.0, 0.05, 0.3]), size=(len(inner), 2))
            if rng.random() < 0.3:
                P = P * [-1, 1]  # mirrored
            P = P * rng.uniform(0.2, 1.0) + rng.uniform(0, 2.5, 2)
        UV.append(P)
        F.append(f + off)
        off += len(P)
    return np.concatenate(UV), np.concatenate(F)


LAYOUTS = [charts(np.random.default_rng(s)) for s in range(4)]


# ---------------------------------------------------------------- separating axes


def sat_every_test(DA, DB, rel_tol):
    """The separating-axis test with all twelve tests made on every pair (the former code)."""
    tol = rel_tol * np.maximum(DA[:, 18], DB[:, 18])
    sep = np.zeros(len(DA), dtype=bool)
    for S, O in ((DA, DB), (DB, DA)):
        for e in range(3):
            nx, ny = S[:, 6 + 2 * e], S[:, 7 + 2 * e]
            q0, q1, q2 = (O[:, 2 * v] * nx + O[:, 2 * v + 1] * ny for v in range(3))
            sep |= S[:, 15 + e] <= np.minimum(np.minimum(q0, q1), q2) + tol
            sep |= np.maximum(np.maximum(q0, q1), q2) <= S[:, 12 + e] + tol
    return sep


@pytest.mark.parametrize("UV, F", LAYOUTS)
def test_separating_axis_short_cut_equals_every_test(UV, F):
    from artuv_bench.geometry import SAT_REL_TOL

    i, j = np.triu_indices(len(F), k=1)
    A, B = UV[F[i]], UV[F[j]]
    want = sat_every_test(overlap._sat_data(A[..., 0], A[..., 1]), overlap._sat_data(B[..., 0], B[..., 1]), SAT_REL_TOL)
    assert want.any() and not want.all()
    assert np.array_equal(separated(A, B), want)
    T = overlap._Triangles(UV, F)  # both of its paths: a few pairs, and the data of every triangle
    live = np.full(len(F), -1)
    live[T.live] = np.arange(T.n)
    k = (live[i] >= 0) & (live[j] >= 0)
    a, b = live[i][k], live[j][k]
    few = np.arange(0, len(a), max(1, 4 * len(a) // T.n + 1))[: max(1, T.n // 4 - 1)]
    assert np.array_equal(T.separated(a[few], b[few]), want[k][few])
    assert T.D is None
    assert np.array_equal(T.separated(a, b), want[k])
    assert T.D is not None


# ---------------------------------------------------------------- box sweep


@pytest.mark.parametrize("tail", [-1, 0, 512, 10 ** 9])
def test_box_sweep_with_and_without_its_tail_finds_every_overlapping_pair(monkeypatch, tail):
    monkeypatch.setattr(overlap, "_SWEEP_TAIL", tail)
    rng = np.random.default_rng(3)
    lo = rng.uniform(0, 1, size=(1500, 2))
    w = 10 ** rng.uniform(-3, -0.5, size=(1500, 2))
    lo[:20] = [0.5, 0.5]  # identical boxes
    w[:20] = 0.05
    hi = lo + w
    hi[30] = [lo[31, 0], hi[30, 1]]  # box 30 ends where 31 starts: no area in common
    got = []
    for a, b in overlap._box_pairs(lo[:, 0], lo[:, 1], hi[:, 0], hi[:, 1]):
        assert (a < b).all()
        got.append(a * 1500 + b)
    got = np.concatenate(got)
    assert len(np.unique(got)) == len(got)
    i, j = np.triu_indices(1500, k=1)
    ov = (lo[i] < hi[j]).all(axis=1) & (lo[j] < hi[i]).all(axis=1)
    assert np.array_equal(np.sort(got), i[ov] * 1500 + j[ov])


@pytest.mark.parametrize("UV, F", LAYOUTS)
def test_overlapping_pairs_the_same_whatever_the_sweep_and_the_classes(monkeypatch, UV, F):
    results = []
    for tail, classes in [(512, None), (-1, None), (10 ** 9, None), (512, overlap._corner_classes)]:
        monkeypatch.setattr(overlap, "_SWEEP_TAIL", tail)
        if classes is not None:  # the classes made even when every triangle is distinct
            monkeypatch.setattr(overlap, "_classes", classes)
        for small in (96, 0):
            monkeypatch.setattr(overlap, "_SMALL", small)
            results.append(overlapping_pairs(UV, F))
    assert len(results[0][0]) > 0
    assert all(same_bytes(results[0], r) for r in results[1:])


@pytest.mark.parametrize("numba", ["0", "1"])  # the sort of the hashes, and the compiled hash table
def test_all_distinct_tells_copies_and_signed_zeros(monkeypatch, numba):
    monkeypatch.setenv("ARTUV_BENCH_NUMBA", numba)
    for UV, F in LAYOUTS:
        X, Y = UV[F, 0], UV[F, 1]
        assert overlap._all_distinct(X, Y) == (len(overlap._corner_classes(X, Y)[1]) == len(F))
    UV, F = LAYOUTS[0]
    X, Y = UV[F, 0], UV[F, 1]
    assert not overlap._all_distinct(X, Y)  # the layout has stacked copies
    cls, rep = overlap._classes(X, Y)
    assert cls is not None and len(rep) < len(F)
    P, f = grid(6)
    X, Y = P[f, 0], P[f, 1]
    assert overlap._all_distinct(X, Y) and overlap._classes(X, Y) == (None, None)
    Xz = np.r_[X, [[0.0, 1.0, 0.0]]]
    Yz = np.r_[Y, [[0.0, 0.0, 1.0]]]
    Xn = np.r_[Xz, [[-0.0, 1.0, 0.0]]]  # -0.0 is not 0.0 bit for bit: another class
    Yn = np.r_[Yz, [[0.0, 0.0, 1.0]]]
    assert overlap._all_distinct(Xn, Yn) == (len(overlap._corner_classes(Xn, Yn)[1]) == len(Xn))
    assert not overlap._all_distinct(np.r_[Xz, Xz[-1:]], np.r_[Yz, Yz[-1:]])


# ---------------------------------------------------------------- shared-index test


def topology_by_index(UV, FL, sign, a, b):
    """The shared-index test reading vertex coordinates by UV index (the former code)."""
    def cross(p, q):
        return p[:, 0] * q[:, 1] - p[:, 1] * q[:, 0]

    def norm(p):
        return np.sqrt(p[:, 0] * p[:, 0] + p[:, 1] * p[:, 1])

    eps = overlap._TOPO_EPS
    A0, A1, A2 = (c[a] for c in FL)
    B0, B1, B2 = (c[b] for c in FL)
    e00, e01, e02 = A0 == B0, A0 == B1, A0 == B2
    e10, e11, e12 = A1 == B0, A1 == B1, A1 == B2
    e20, e21, e22 = A2 == B0, A2 == B1, A2 == B2
    mA0, mA1, mA2 = e00 | e01 | e02, e10 | e11 | e12, e20 | e21 | e22
    mB0, mB1 = e00 | e10 | e20, e01 | e11 | e21
    ns = mA0.view(np.int8) + mA1.view(np.int8) + mA2.view(np.int8)
    out = np.zeros(len(a), dtype=bool)
    e = np.flatnonzero(ns == 2)
    m0, m1 = mA0[e], mA1[e]
    a0, a1, a2 = A0[e], A1[e], A2[e]
    u = np.where(~m0, a1, np.where(~m1, a2, a0))
    v = np.where(~m0, a2, np.where(~m1, a0, a1))
    w = np.where(~mB0[e], B0[e], np.where(~mB1[e], B1[e], B2[e]))
    U = UV[u]
    uv, uw = UV[v] - U, UV[w] - U
    out[e] = sign[a[e]] * cross(uv, uw) <= eps * norm(uv) * norm(uw)
    s = np.flatnonzero(ns == 1)

    def wedge(M0, M1, C0, C1, C2, sg):
        p = np.where(M0, C0, np.where(M1, C1, C2))
        nxt = np.where(M0, C1, np.where(M1, C2, C0))
        prv = np.where(M0, C2, np.where(M1, C0, C1))
        ccw = sg > 0
        return p, np.where(ccw, nxt, prv), np.where(ccw, prv, nxt)

    p, ia1, ia2 = wedge(mA0[s], mA1[s], A0[s], A1[s], A2[s], sign[a[s]])
    _, ib1, ib2 = wedge(mB0[s], mB1[s], B0[s], B1[s], B2[s], sign[b[s]])
    P = UV[p]
    a1, a2, b1, b2 = UV[ia1] - P, UV[ia2] - P, UV[ib1] - P, UV[ib2] - P
    la1, la2, lb1, lb2 = norm(a1), norm(a2), norm(b1), norm(b2)
    c11, m11 = cross(a1, b1), eps * la1 * lb1
    c12, m12 = cross(a1, b2), eps * la1 * lb2
    c21, m21 = cross(a2, b1), eps * la2 * lb1
    c22, m22 = cross(a2, b2), eps * la2 * lb2
    out[s] = (((c11 <= m11) & (c12 <= m12)) | ((c21 >= -m21) & (c22 >= -m22))
              | ((c11 >= -m11) & (c21 >= -m21)) | ((c12 <= m12) & (c22 <= m22)))
    return out


def shared_layouts():
    """Charts whose triangles share UV indices: a grid folded and twisted, mirrored, fans around one vertex."""
    rng = np.random.default_rng(11)
    out = []
    for scale, mirror in [(0.0, 1), (0.1, 1), (0.4, 1), (0.4, -1), (1.0, 1)]:
        P, f = grid(9, 7)
        P = P * [mirror, 1] + rng.normal(scale=scale / 9, size=P.shape)
        out.append((P, f))
    ang = np.sort(rng.uniform(0, 4 * np.pi, 15))  # a fan winding twice around its apex: wedges overlap
    P = np.r_[[[0.0, 0.0]], np.column_stack([np.cos(ang), np.sin(ang)])]
    out.append((P, np.array([[0, q, q + 1] for q in range(1, len(P) - 1)] + [[0, len(P) - 1, 1]])))
    return out


@pytest.mark.parametrize("UV, F", shared_layouts())
def test_shared_index_test_by_corner_equals_the_test_by_index(UV, F):
    T = overlap._Triangles(UV, F)
    a, b = np.triu_indices(T.n, k=1)
    want = topology_by_index(T.UV, tuple(np.ascontiguousarray(T.FL[:, k]) for k in range(3)), T.sign, a, b)
    assert want.any()
    assert np.array_equal(overlap._topology_disjoint(T.UV, T.cols, T.sign, a, b, T.XY), want)
    assert np.array_equal(overlap._topology_disjoint(T.UV, tuple(T.FL.T), T.sign, a, b), want)  # XY made
    assert all(c.dtype == np.int32 for c in T.cols)


# ---------------------------------------------------------------- welding, half-edge keys, per-row tests


def sweep_layouts():
    """Layouts for the compiled sweep: the random charts, the shared-index ones, many overlapping
    random triangles with one spanning all of them (its bands make the band height grow), a tall
    strip (every box overlaps every other in x) and a layout with NaN and degenerate triangles."""
    rng = np.random.default_rng(5)
    out = list(LAYOUTS) + shared_layouts()
    P = rng.uniform(0, 1, size=(900, 2))
    F = rng.integers(0, 900, size=(600, 3))
    P = np.r_[P, [[-0.1, -0.1], [1.2, -0.1], [0.0, 1.3]]]
    out.append((P, np.r_[F, [[900, 901, 902]]]))
    Q, f = grid(3, 120)
    out.append((Q * [0.01, 1.0] + rng.normal(scale=1e-4, size=Q.shape), f))
    A, fa = grid(6, 6)  # two charts side by side, touching along x = 1 without sharing an index
    out.append((np.r_[A, A + [1.0, 0.25]], np.r_[fa, fa + len(A)]))
    UV, F = LAYOUTS[0]
    UV = UV.copy()
    UV[F[5, 0]] = np.nan
    F = np.r_[F, [[F[0, 0], F[0, 0], F[0, 1]]]]  # a degenerate triangle
    out.append((UV, F))
    return out


@pytest.mark.parametrize("UV, F", sweep_layouts())
def test_compiled_sweep_keeps_the_pairs_the_numpy_search_keeps(monkeypatch, UV, F):
    # overlap_kernel.tested_pairs: the boxes, the shared-index test and the separating-axis test in one
    # compiled pass; the pairs and areas must be the numpy path's, bit for bit
    from artuv_bench.geometry import overlap_kernel  # noqa: F401  (numba present: the kernel compiles)

    monkeypatch.setattr(overlap, "_SMALL", 0)  # the sweep, not the all-pairs test, on small layouts too
    monkeypatch.setenv("ARTUV_BENCH_NUMBA", "0")
    want = overlapping_pairs(UV, F)
    assert overlap._compiled_keys(overlap._Triangles(UV, F)) is None
    # the pairs the numpy path hands to shapely (after the shared-index and separating-axis tests)
    measured = []
    areas = overlap._Triangles.areas
    monkeypatch.setattr(overlap._Triangles, "areas", lambda self, key, *a: measured.append(np.sort(key)) or
                        areas(self, key, *a))
    assert same_bytes(overlapping_pairs(UV, F), want)
    monkeypatch.setenv("ARTUV_BENCH_NUMBA", "1")
    T = overlap._Triangles(UV, F)
    if T.n >= 2:
        keys = overlap._compiled_keys(T)
        assert np.array_equal(np.sort(keys), measured[0] if measured else np.zeros(0, np.int64))
    assert same_bytes(overlapping_pairs(UV, F), want)


def test_compiled_shared_index_test_decides_each_pair_as_numpy_does():
    # pair by pair, against overlap._topology_disjoint, with near-collinear third vertices (inside the
    # 1e-12 margin) among the shared-index layouts' box pairs
    from artuv_bench.geometry import overlap_kernel as K

    P = np.array([[0.0, 0.0], [1.0, 0.0], [0.5, 1.0], [0.5, 1e-14], [0.5, -1e-14], [2.0, 1e-14], [-1.0, 3e-13]])
    near = (P, np.array([[0, 1, 2], [1, 0, 3], [1, 0, 4], [0, 1, 5], [0, 6, 2]]))
    decided = 0
    for UV, F in shared_layouts() + [near]:
        T = overlap._Triangles(UV, F)
        a, b = np.triu_indices(T.n, k=1)
        want = overlap._topology_disjoint(T.UV, T.cols, T.sign, a, b, T.XY)
        c0, c1, c2 = (np.ascontiguousarray(c, dtype=np.int64) for c in T.cols)
        sign = np.ascontiguousarray(T.sign, dtype=np.float64)
        got = [K._topology_disjoint(i, j, c0, c1, c2, sign, T.XY[0], T.XY[1], overlap._TOPO_EPS, K._EDGE_U,
                                    K._EDGE_V, K._EDGE_W, K._APEX, K._WEDGE_1, K._WEDGE_2) for i, j in zip(a, b)]
        assert np.array_equal(np.array(got, dtype=bool), want)
        decided += int(want.sum())
    assert decided > 0


def test_compiled_sweep_on_real_artist_layouts(data, monkeypatch):
    from artuv_bench.io.loaders import load_object

    n = 0
    for name in ["abacus.glb", "bandage_roll.glb", "bleach_bottle_01.glb"]:
        path = data / "artist" / "base-meshes" / name
        if not path.is_file():
            continue
        for prim in load_object(path, "glb"):
            if not prim.has_uv:
                continue
            monkeypatch.setenv("ARTUV_BENCH_NUMBA", "0")
            want = overlapping_pairs(prim.UV, prim.FUV)
            monkeypatch.setenv("ARTUV_BENCH_NUMBA", "1")
            assert same_bytes(overlapping_pairs(prim.UV, prim.FUV), want), name
            n += len(want[0])
    if n == 0:
        pytest.skip("no artist layout with overlapping triangles in the data root")


def weld_by_unique(V, tol=0.0):
    key = V + 0.0
    if tol > 0:
        key = np.round(V / tol)
    _, first, inverse = np.unique(key, axis=0, return_index=True, return_inverse=True)
    return inverse.reshape(-1).astype(np.int64), V[first]


def test_weld_by_sorted_columns_equals_unique_rows():
    rng = np.random.default_rng(5)
    V = rng.integers(-2, 3, size=(600, 3)).astype(float)
    V[V == 0] = np.where(rng.random(int((V == 0).sum())) < 0.5, -0.0, 0.0)  # -0.0 and 0.0 weld
    cases = [V, V * 0.37 + 1e-3, rng.normal(size=(300, 3)), np.zeros((1, 3)), np.zeros((0, 3)),
             np.r_[V[:50], [[np.nan, 0.0, 1.0]], [[np.nan, 0.0, 1.0]]]]  # non-finite: np.unique's own path
    cases += [m.V for m in all_shapes()]
    for W in cases:
        for tol in (0.0, 0.5, 1e-3):
            got, want = weld(W, tol), weld_by_unique(W, tol)
            assert same_bytes(got, want), (len(W), tol)


def keys_by_unique(pos_id, uvid):
    """The half-edge keys in two np.unique steps (the former code, all UVs finite)."""
    m = len(pos_id)
    a, b = pos_id.reshape(-1).astype(np.int64), pos_id[:, [1, 2, 0]].reshape(-1).astype(np.int64)
    ua, ub = uvid.reshape(-1), uvid[:, [1, 2, 0]].reshape(-1)
    swap = a > b
    lo, hi = np.where(swap, b, a), np.where(swap, a, b)
    ulo, uhi = np.where(swap, ub, ua), np.where(swap, ua, ub)
    n = int(max(a.max(), b.max())) + 1
    _, edge3d = np.unique(lo * n + hi, return_inverse=True)
    k = int(uvid.max()) + 1
    _, uvpair = np.unique(ulo * k + uhi, return_inverse=True)
    _, edgeuv = np.unique(edge3d * (3 * m) + uvpair, return_inverse=True)
    return edge3d.reshape(-1), edgeuv.reshape(-1)


def scrambled(mesh, seed):
    rng = np.random.default_rng(seed)
    UV = mesh.UV * rng.uniform(0.5, 3.0) + rng.normal(size=2)
    UV[rng.random(len(UV)) < 0.2] *= -1.0  # folds and overlaps
    return Mesh(mesh.V, mesh.F, UV, mesh.FUV, name=mesh.name + "-scrambled")


def layouts():
    out = []
    for k, mesh in enumerate(all_shapes()):
        out += [mesh, scrambled(mesh, k)]
    for UV, F in LAYOUTS[:2]:  # flat sheets: one 3D vertex per UV
        out.append(Mesh(np.c_[UV, np.zeros(len(UV))], F, UV, F, name="charts"))
    return out


def test_half_edge_keys_in_one_sort_equal_the_two_np_unique_steps():
    for mesh in layouts():
        pos_id = weld(mesh.V)[0][mesh.F]
        U = mesh.corner_uv
        uvid = corner_uv_ids(U)
        want = keys_by_unique(pos_id, uvid)
        assert same_bytes(halfedge_keys(pos_id, U), want), mesh.name
        assert same_bytes(halfedge_keys(pos_id, U, uvid=uvid), want), mesh.name
        big = pos_id * 10 ** 9  # keys too large for one sort: the np.unique steps (the same dense ids)
        assert same_bytes(halfedge_keys(big, U, uvid=uvid), keys_by_unique(big, uvid)), mesh.name


def test_rows_all_and_rows_any_equal_numpy():
    rng = np.random.default_rng(2)
    for shape in [(50, 3), (50, 3, 2), (0, 3), (0, 3, 2), (7, 1), (7, 0)]:
        for p in (0.0, 0.05, 0.95, 1.0):
            M = rng.random(shape) < p
            axes = tuple(range(1, M.ndim))
            assert np.array_equal(rows_all(M), M.all(axis=axes))
            assert np.array_equal(rows_any(M), M.any(axis=axes))


# ---------------------------------------------------------------- neatness


def alignment_with_every_half_edge(pos_id, corner_uv, labels, keys, rects, tol_deg=5.0):
    """boundary_axis_alignment summing over all half-edges, zeros for the inner ones (the former code)."""
    labels = np.asarray(labels, dtype=np.int64)
    ok = np.isfinite(corner_uv).all(axis=(1, 2))
    cuv = np.where(ok[:, None, None], corner_uv, 0.0)
    boundary = uv_boundary(keys[1]) & np.repeat(ok, 3)
    d = (cuv[:, [1, 2, 0]] - cuv).reshape(-1, 2)
    chart, phi, length = np.repeat(labels, 3), np.arctan2(d[:, 1], d[:, 0]), np.hypot(d[:, 0], d[:, 1])
    angle, rect, uv_area = rects
    half = np.pi / 2
    delta = np.mod(phi - angle[chart], half)
    aligned = np.minimum(delta, half - delta) <= np.deg2rad(tol_deg)
    C = len(angle)
    total = np.bincount(chart, np.where(boundary, length, 0.0), minlength=C)
    good = np.bincount(chart, np.where(boundary & aligned, length, 0.0), minlength=C)
    live = (total > 0) & (rect > 0) & (uv_area > 0)
    with np.errstate(divide="ignore", invalid="ignore"):
        share = good / total
    w = np.where(live, uv_area, 0.0)
    return float((np.where(live, share, 0.0) * w).sum() / w.sum()) if w.sum() > 0 else float("nan")


def rectangles_with_every_point(corner_uv, labels):
    """chart_rectangles with np.unique, every chart point and shapely's multipoints (the straightforward path)."""
    labels = np.asarray(labels, dtype=np.int64)
    C = int(labels.max()) + 1
    angle, rect = np.zeros(C), np.zeros(C)
    uv_area = np.bincount(labels, np.abs(corner_signed_areas_2d(corner_uv)), minlength=C)
    uvid = corner_uv_ids(corner_uv).reshape(-1)
    k = int(uvid.max()) + 1
    key = np.unique(np.repeat(labels, 3) * k + uvid)
    first = np.unique(uvid, return_index=True)[1]
    pts = corner_uv.reshape(-1, 2)[first[key % k]]
    present, group = np.unique(key // k, return_inverse=True)
    env = shapely.oriented_envelope(shapely.multipoints(pts, indices=group))
    rect[present] = shapely.area(env)
    coords, idx = shapely.get_coordinates(env, return_index=True)
    geom, start, count = np.unique(idx, return_index=True, return_counts=True)
    d = np.zeros((len(geom), 2))
    two = count >= 2
    d[two] = coords[start[two] + 1] - coords[start[two]]
    angle[present[geom]] = np.arctan2(d[:, 1], d[:, 0])
    return angle, rect, uv_area


def touching_charts():
    """Two square charts meeting at one UV point (one UV point in two charts), a chart folded onto a
    segment and one shrunk to a point (all of its extremes one point)."""
    P, f = grid(3)
    n = len(P)
    UV = np.r_[P, P + 1.0, P * [1.0, 0.0] + [3.0, 0.0], P * 0.0 + [5.0, 5.0]]
    F = np.r_[f, f + n, f + 2 * n, f + 3 * n]
    V = np.c_[np.r_[P, P, P, P], np.repeat(np.arange(4.0), n)]  # four separate sheets in 3D
    return Mesh(V, F, UV, F, name="touching")


def test_neatness_fast_paths_equal_the_straightforward_ones():
    for mesh in layouts() + [touching_charts()]:
        U = mesh.corner_uv
        pos_id = weld(mesh.V)[0][mesh.F]
        keys = halfedge_keys(pos_id, U)
        labels = island_labels(keys[1])
        rects = N.chart_rectangles(U, labels)
        assert same_bytes(rects, rectangles_with_every_point(U, labels)), mesh.name
        assert same_bytes(rects, N.chart_rectangles(U, labels, uvid=corner_uv_ids(U))), mesh.name
        sparse = corner_uv_ids(U) * 2  # ids that are not dense: np.unique's path
        assert same_bytes(rects, N.chart_rectangles(U, labels, uvid=sparse)), mesh.name
        for r in (rects, (np.zeros_like(rects[0]),) + tuple(rects[1:])):
            got = N.boundary_axis_alignment(pos_id, U, labels, keys=keys, rects=r)
            want = alignment_with_every_half_edge(pos_id, U, labels, keys, r)
            assert np.float64(got).tobytes() == np.float64(want).tobytes(), mesh.name


def grouped_points(seed: int, n_groups: int, max_n: int, kinds: list):
    """``(pts, group)``: ``n_groups`` groups of 1 to ``max_n - 1`` points, group ``g`` made by
    ``kinds[g % len(kinds)](rng, n)``."""
    rng = np.random.default_rng(seed)
    pts, group = [], []
    for g in range(n_groups):
        n = int(rng.integers(1, max_n))
        pts.append(kinds[g % len(kinds)](rng, n))
        group += [g] * n
    return np.concatenate(pts), np.array(group)


HULL_KINDS = [
    lambda rng, n: rng.normal(size=(n, 2)),
    lambda rng, n: rng.integers(0, 3, size=(n, 2)).astype(float),  # a grid: extremes shared by two directions
    lambda rng, n: np.outer(rng.random(n), [1.0, 2.0]),             # collinear
]


def test_hull_filter_keeps_every_hull_vertex_and_multipoints_from_wkb_are_shapelys():
    def one_point(rng, n):  # one point, repeated
        return np.repeat(rng.normal(size=(1, 2)), n, axis=0)

    pts, group = grouped_points(9, 40, 60, HULL_KINDS + [one_point])
    keep = N._hull_candidates(pts, group, 40)
    mp = shapely.multipoints(pts, indices=group)
    for g, hull in enumerate(shapely.convex_hull(mp)):
        kept = {tuple(p) for p in pts[keep & (group == g)]}
        assert kept and {tuple(p) for p in shapely.get_coordinates(hull)} <= kept, g
    assert [a.wkb for a in N._multipoints(pts, group, 40)] == [a.wkb for a in mp]
    assert [a.wkb for a in shapely.oriented_envelope(N._multipoints(pts[keep], group[keep], 40))] == \
        [a.wkb for a in shapely.oriented_envelope(mp)]


def test_compiled_hull_filter_gives_the_numpy_mask(monkeypatch):
    from artuv_bench.metrics import neatness_kernel  # noqa: F401  (numba present: the kernel compiles)

    def signed_zeros(rng, n):  # one point, repeated, with signed zeros
        P = np.repeat([[0.0, -0.0]], n, axis=0)
        P[::2] = [-0.0, 0.0]
        return P

    def near_sides(rng, n):  # nearly on the octagon's sides: inside the margin
        t = rng.random(n)
        return np.c_[t, 1.0 - t] + rng.normal(scale=1e-12, size=(n, 2))

    pts, group = grouped_points(17, 200, 80, HULL_KINDS + [signed_zeros, near_sides])
    masks = []
    for flag in ("0", "1"):
        monkeypatch.setenv("ARTUV_BENCH_NUMBA", flag)
        masks.append(N._hull_candidates(pts, group, 200))
    assert masks[0].dtype == masks[1].dtype == bool
    assert np.array_equal(masks[0], masks[1])
    assert (~masks[0]).sum() > 100  # the filter drops points
    for mesh in layouts():
        U = mesh.corner_uv
        labels = island_labels(halfedge_keys(weld(mesh.V)[0][mesh.F], U)[1])
        rects = []
        for flag in ("0", "1"):
            monkeypatch.setenv("ARTUV_BENCH_NUMBA", flag)
            rects.append(N.chart_rectangles(U, labels))
        assert same_bytes(rects[0], rects[1]), mesh.name


# ---------------------------------------------------------------- every metric


def test_metrics_of_overlapping_layouts_equal_with_the_straightforward_pair_search(monkeypatch):
    """compute_metrics with the overlap search's fast paths and with its plain ones (the sweep to the
    end, the classes always made, every pair's boxes tested): the same bits."""
    meshes = [m for m in layouts() if len(m.F) <= 400]
    fast = [compute_metrics(m) for m in meshes]
    monkeypatch.setattr(overlap, "_SWEEP_TAIL", -1)
    monkeypatch.setattr(overlap, "_classes", overlap._corner_classes)
    monkeypatch.setattr(overlap, "_SMALL", 10 ** 9)
    plain = [compute_metrics(m) for m in meshes]
    assert any(v["overlap_pct"] > 0 for v in fast)
    for m, a, b in zip(meshes, fast, plain):
        assert {k: np.float64(v).tobytes() for k, v in a.items()} == {k: np.float64(v).tobytes() for k, v in b.items()}, m.name


def _faces_to_measure(rng, m=4000):
    """Corner positions and UVs: random faces, and among them degenerate (repeated corner, collinear,
    tiny), huge, NaN and Inf ones, in 3D and in UV."""
    X = rng.standard_normal((m, 3, 3)) * rng.uniform(1e-3, 1e3, (m, 1, 1))
    U = rng.standard_normal((m, 3, 2)) * rng.uniform(1e-3, 1e3, (m, 1, 1))
    k = m // 20
    X[:k, 1] = X[:k, 0]                                    # a repeated corner
    X[k:2 * k, 2] = 0.5 * (X[k:2 * k, 0] + X[k:2 * k, 1])  # collinear
    X[2 * k:3 * k] *= 1e-160                               # tiny: products underflow
    X[3 * k:4 * k] *= 1e150                                # huge: products overflow
    X[4 * k, 0, 1], X[4 * k + 1, 2, 2] = np.nan, np.inf
    U[5 * k:6 * k, 2] = U[5 * k:6 * k, 1]                  # a UV-degenerate face
    U[6 * k:7 * k] = -0.0                                  # all signed zeros
    U[7 * k, 1, 0], U[7 * k + 1, 0, 1], U[7 * k + 2, 2, 0] = np.nan, np.inf, -np.inf
    U[8 * k:9 * k] *= 1e300
    return X, U


def test_compiled_jacobians_give_the_numpy_bits(monkeypatch):
    # triangle_frames, face_jacobians and singular_values: one compiled pass per face, numpy's bits
    from artuv_bench.metrics import jacobian as Jm

    X, U = _faces_to_measure(np.random.default_rng(11))
    got = {}
    for flag in ("0", "1"):
        monkeypatch.setenv("ARTUV_BENCH_NUMBA", flag)
        with np.errstate(all="ignore"):
            fr = Jm.triangle_frames(X)
            J, valid = Jm.face_jacobians(X, U, frames=fr)
            J2, valid2 = Jm.face_jacobians(X, U[:, :, ::-1])  # strided UVs, frames computed inside
            sv = Jm.singular_values(J)
        got[flag] = (*fr, J, valid, J2, valid2, *sv)
    assert same_bytes(got["0"], got["1"])
    a, b, c, tw, ok, J, valid = got["1"][:7]
    assert 0 < ok.sum() < len(ok) and 0 < valid.sum() < ok.sum()  # every kind of face was there
    assert np.isnan(J[~valid]).all()


def test_compiled_island_labels_equal_the_connected_components(monkeypatch):
    # a union-find over shared half-edge keys against scipy's components: the same labels, numbered by
    # first face, on charts built here (folds, stacked copies, mirrored) and on random key sharing
    rng = np.random.default_rng(5)
    cases = []
    for _ in range(5):
        UV, F = charts(rng)
        cases.append(halfedge_keys(weld(np.c_[UV, np.zeros(len(UV))])[0][F], UV[F])[1])
    for m, k in ((1, 3), (200, 500), (3000, 2000), (3000, 8000)):
        cases.append(rng.integers(0, k, 3 * m))
        _, dense = np.unique(cases[-1], return_inverse=True)
        cases[-1] = dense.reshape(-1)
    got = {}
    for flag in ("0", "1"):
        monkeypatch.setenv("ARTUV_BENCH_NUMBA", flag)
        got[flag] = [island_labels(e) for e in cases]
    assert same_bytes(got["0"], got["1"])
    assert len({int(g.max()) for g in got["1"]}) > 3  # from one island to many


def test_chart_rectangles_from_the_callers_face_areas_are_the_same():
    # compute_metrics hands chart_rectangles the layout's |signed_areas_2d|: the same bits as its own
    from artuv_bench.geometry import signed_areas_2d
    from artuv_bench.geometry.islands import face_island_labels

    for UV, F in LAYOUTS:
        for uv in (UV, UV.astype(np.float32)):
            T = uv[F]
            labels = face_island_labels(weld(np.c_[UV, np.zeros(len(UV))])[0][F], T)
            T[3, 1] = np.nan  # a face left out
            areas = np.abs(signed_areas_2d(np.asarray(T).reshape(-1, 2), np.arange(3 * len(F)).reshape(-1, 3)))
            assert same_bytes(N.chart_rectangles(T, labels), N.chart_rectangles(T, labels, areas=areas))


def test_compiled_signed_areas_give_the_numpy_doubles(monkeypatch):
    from artuv_bench.geometry import signed_areas_2d

    rng = np.random.default_rng(8)
    UV = rng.standard_normal((500, 2)) * rng.uniform(1e-3, 1e3, (500, 1))
    UV[:5] *= 1e300                       # overflowing products
    UV[5, 0], UV[6, 1] = np.nan, -np.inf
    UV[7:9] = -0.0
    F = rng.integers(0, len(UV), (3000, 3))
    F[:10, 1] = F[:10, 0]                  # a repeated corner
    cases = [(UV, F), (UV, F.astype(np.int32)), (UV[:, ::-1], F)]  # int32 faces, strided UVs
    got = {}
    for flag in ("0", "1"):
        monkeypatch.setenv("ARTUV_BENCH_NUMBA", flag)
        with np.errstate(all="ignore"):
            got[flag] = [signed_areas_2d(uv, f) for uv, f in cases]
    assert same_bytes(got["0"], got["1"])
    with pytest.raises(IndexError):       # out of range: numpy's path, numpy's error
        signed_areas_2d(UV, np.r_[F, [[0, 1, len(UV)]]])
