"""The filter stage's fast paths against plain references (correctness only, never timing).

The fast paths: candidate pairs by testing every pair's boxes for few triangles, classes of
bitwise-equal triangles (each distinct pair of classes tested and measured once; candidates found
among the classes when most triangles are copies), the shared-index test skipped for pairs of
islands without a common vertex, small islands measured together
(:func:`overlapping_pairs_within`), the degenerate checks for a primitive's islands at once, and
the primitives read from the split table once.  Each must give exactly what the plain computation
gives: the same pairs, the same areas bit for bit, the same sums, the same rows.
"""
import numpy as np
import pandas as pd
import pytest
import shapely

from artuv_bench.geometry import overlap
from artuv_bench.curate.filter import Filter, degenerate_reasons, folded_counts, run_sums
from artuv_bench.curate.split import island_arrays, island_row
from artuv_bench.geometry import folded_faces, signed_areas_2d
from artuv_bench.geometry.islands import Island
from artuv_bench.geometry.overlap import overlapping_pairs, overlapping_pairs_within, separated
from artuv_bench.geometry.shapes import grid

#: (_SMALL, _STACKED): the default, the grid for everything, the classes for everything, never the classes
PATHS = [(96, 0.5), (0, 0.5), (0, 1.0), (0, 0.0), (10 ** 9, 0.5)]


def brute_pairs(UV, F, rel_tol=1e-6, group=None, need=None):
    """Every pair ``i < j`` of live triangles (positive area, finite): those the separating-axis
    test leaves and whose shapely intersection exceeds ``rel_tol`` of the smaller, as
    ``[(i, j, area)]`` in ``(i, j)`` order (no grid, no classes, no shared-index test)."""
    F = np.asarray(F, dtype=np.int64).reshape(-1, 3)
    area = np.abs(signed_areas_2d(UV, F))
    UV = np.asarray(UV, dtype=np.float64)
    live = np.flatnonzero((area > 0) & np.isfinite(area) & np.isfinite(UV[F]).all(axis=(1, 2)))
    i, j = np.triu_indices(len(live), k=1)
    i, j = live[i], live[j]
    keep = np.ones(len(i), dtype=bool)
    if group is not None:
        keep &= group[i] != group[j]
    if need is not None:
        keep &= need[i] | need[j]
    i, j = i[keep], j[keep]
    keep = ~separated(UV[F[i]], UV[F[j]])
    i, j = i[keep], j[keep]
    inter = shapely.area(shapely.intersection(shapely.polygons(UV[F[i]]), shapely.polygons(UV[F[j]])))
    hit = inter > rel_tol * np.minimum(area[i], area[j])
    return list(zip(i[hit].tolist(), j[hit].tolist(), inter[hit].tolist()))


def as_list(res):
    i, j, a = res
    assert i.dtype == np.int64 and j.dtype == np.int64 and a.dtype == np.float64
    return list(zip(i.tolist(), j.tolist(), a.tolist()))


def same_bytes(r1, r2):
    return all(x.dtype == y.dtype and x.tobytes() == y.tobytes() for x, y in zip(r1, r2))


@pytest.fixture
def every_path(monkeypatch):
    def run(*args, **kw):
        results = []
        for small, stacked in PATHS:
            monkeypatch.setattr(overlap, "_SMALL", small)
            monkeypatch.setattr(overlap, "_STACKED", stacked)
            results.append(overlapping_pairs(*args, **kw))
        for r in results[1:]:
            assert same_bytes(results[0], r)
        return results[0]
    return run


# ---------------------------------------------------------------- hand-built pairs

TRI = np.array([[0, 0], [1, 0], [0, 1]], float)


@pytest.mark.parametrize("other, overlaps", [
    (TRI + [0.25, 0.25], True),                     # overlapping
    (np.array([[1, 0], [0, 1], [1, 1]], float), False),   # touching along an edge (no common index)
    (np.array([[1, 0], [2, 0], [1, 1]], float), False),   # touching at a vertex
    (np.array([[0.2, 0.8], [0.8, 0.2], [1, 1]], float), False),  # along part of the hypotenuse
    (TRI * 0.1 + [0.1, 0.1], True),                 # inside
    (TRI.copy(), True),                             # an exact copy
    (TRI[::-1].copy(), True),                       # a copy, wound the other way
    (TRI * 1e-4 + [0.2, 0.2], True),                # tiny inside: over rel_tol of the smaller, not the larger
    (np.array([[1 - 1e-7, 0], [2, 0], [1, 1]], float), False),  # a sliver far under rel_tol: not an overlap
])
def test_two_triangles(every_path, other, overlaps):
    UV = np.concatenate([TRI, other])
    F = np.array([[0, 1, 2], [3, 4, 5]])
    got = as_list(every_path(UV, F))
    assert got == brute_pairs(UV, F)
    assert bool(got) == overlaps
    # the same with a shared edge or vertex by index, where the geometry allows it
    assert as_list(every_path(UV, F, group=np.array([0, 1]))) == brute_pairs(UV, F, group=np.array([0, 1]))
    assert as_list(every_path(UV, F, group=np.array([4, 4]))) == []


def test_shared_edge_and_vertex_by_index(every_path):
    UV = np.array([[0, 0], [1, 0], [0, 1], [1, 1], [0.2, 0.3], [-1, 0]], float)
    F = np.array([[0, 1, 2], [1, 3, 2],   # a shared edge, touching
                  [0, 1, 4],               # a shared edge, folded over the first
                  [0, 5, 2]])              # a shared vertex and edge, outside
    for kw in ({}, {"group": np.array([0, 1, 2, 3])}, {"group": np.array([0, 0, 1, 1])},
               {"group": np.array([0, 1, 2, 3]), "need": np.array([False, False, True, False])}):
        got = as_list(every_path(UV, F, **kw))
        assert got == brute_pairs(UV, F, **kw)
    assert [(i, j) for i, j, _ in as_list(every_path(UV, F))] == [(0, 2)]  # the fold lies inside the first


# ---------------------------------------------------------------- stacks of copies

def stacked_layout(rng, n_islands=40, n_shapes=4):
    """Islands that are exact copies of a few small charts (some shifted, some wound the other
    way), fragments among them, each island with its own vertex indices."""
    shapes = []
    for _ in range(n_shapes):
        k = int(rng.integers(3, 8))
        ang = np.sort(rng.uniform(0, 2 * np.pi, k))
        shapes.append(np.column_stack([np.cos(ang), np.sin(ang)]) * rng.uniform(0.2, 0.6) + rng.uniform(0, 1, 2))
    UV, F, group = [], [], []
    off = 0
    for k in range(n_islands):
        P = shapes[int(rng.integers(n_shapes))]
        if rng.random() < 0.25:
            P = P + rng.uniform(-0.3, 0.3, 2)
        f = np.array([[0, q, q + 1] for q in range(1, len(P) - 1)])
        if rng.random() < 0.2:
            f = f[:, ::-1]
        UV.append(P)
        F.append(f + off)
        group += [k] * len(f)
        off += len(P)
    return np.concatenate(UV), np.concatenate(F), np.array(group)


@pytest.mark.parametrize("seed", range(4))
def test_stacked_copies_match_brute_force(every_path, seed):
    rng = np.random.default_rng(seed)
    UV, F, group = stacked_layout(rng)
    need = rng.random(group.max() + 1)[group] < 0.3
    for kw in ({}, {"group": group}, {"group": group, "need": need}, {"need": need}):
        got = as_list(every_path(UV, F, **kw))
        assert got == brute_pairs(UV, F, **kw)
    assert len(as_list(every_path(UV, F, group=group))) > 50


def test_near_copies_are_not_copies(every_path):
    """Copies one ulp apart, or with -0.0 for 0.0, are other triangles: measured on their own."""
    rng = np.random.default_rng(5)
    UV, F, group = stacked_layout(rng, n_islands=30, n_shapes=2)
    UV = UV.copy()
    moved = np.flatnonzero(group % 3 == 0)
    UV[F[moved, 1]] = np.nextafter(UV[F[moved, 1]], np.inf)
    UV = np.concatenate([UV, np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0], [-0.0, 0.0], [1.0, -0.0], [-0.0, 1.0]])])
    n = len(UV)
    F = np.concatenate([F, [[n - 6, n - 5, n - 4], [n - 3, n - 2, n - 1]]])
    group = np.r_[group, 100, 101]
    for kw in ({}, {"group": group}):
        got = every_path(UV, F, **kw)
        assert as_list(got) == brute_pairs(UV, F, **kw)
    assert len(got[0]) > 0


def test_stacks_in_small_batches_match(monkeypatch, every_path):
    rng = np.random.default_rng(7)
    UV, F, group = stacked_layout(rng, n_islands=60)
    need = rng.random(group.max() + 1)[group] < 0.5
    ref = overlapping_pairs(UV, F, group=group, need=need)
    monkeypatch.setattr(overlap, "_BATCH", 5)  # products and grid batches cut into many pieces
    assert same_bytes(ref, every_path(UV, F, group=group, need=need))


def test_islands_sharing_vertices_across_groups(every_path):
    """Groups that share vertex indices: the shared-index test is needed there and must run."""
    P, F = grid(6)
    rng = np.random.default_rng(2)
    Q = P.copy()
    inner = np.flatnonzero((P > 0).all(axis=1) & (P < 1).all(axis=1))
    Q[inner] += rng.normal(scale=0.06, size=(len(inner), 2))  # folds
    group = (np.arange(len(F)) // 7) % 4
    for kw in ({"group": group}, {"group": group, "need": group == 1}):
        assert as_list(every_path(Q, F, **kw)) == brute_pairs(Q, F, **kw)


def test_float32_uvs_and_degenerate_triangles(every_path):
    rng = np.random.default_rng(3)
    UV, F, group = stacked_layout(rng, n_islands=30)
    F = np.concatenate([F, [[0, 0, 1]], [[F[0, 0], F[0, 1], F[0, 1]]]])  # repeated indices: no area
    group = np.r_[group, 98, 99]
    UV32 = UV.astype(np.float32)
    assert as_list(every_path(UV32, F, group=group)) == brute_pairs(UV32, F, group=group)


# ---------------------------------------------------------------- small charts at once

def charts(rng, n_charts=25, big=False):
    """Grid charts, some perturbed into folds, some mirrored, some stacked copies of another;
    with ``big``, some of more than ``_SMALL`` triangles."""
    out = []
    for k in range(n_charts):
        if out and rng.random() < 0.2:
            out.append(out[int(rng.integers(len(out)))])  # a stacked copy
            continue
        n = int(rng.integers(8, 12)) if big and rng.random() < 0.3 else int(rng.integers(2, 6))
        P, f = grid(n, int(rng.integers(1, 4)) if n < 8 else n)
        P = P.copy()
        inner = np.flatnonzero((P > 0).all(axis=1) & (P < 1).all(axis=1))
        P[inner] += rng.normal(scale=rng.choice([0.0, 0.05, 0.2]), size=(len(inner), 2))
        if rng.random() < 0.3:
            P = P * [-1, 1]  # mirrored
        out.append((P, f))
    return out


@pytest.mark.parametrize("seed, big", [(0, False), (1, False), (2, True), (3, True)])
def test_within_matches_a_call_per_group(monkeypatch, seed, big):
    parts = charts(np.random.default_rng(seed), big=big)
    off = np.cumsum([0] + [len(P) for P, _ in parts])
    UV = np.concatenate([P for P, _ in parts])
    F = np.concatenate([f + off[k] for k, (_, f) in enumerate(parts)])
    group = np.concatenate([np.full(len(f), k) for k, (_, f) in enumerate(parts)])
    results = []
    for small in (96, 0, 10 ** 9):  # the grid with groups, every pair tested
        monkeypatch.setattr(overlap, "_SMALL", small)
        results.append(overlapping_pairs_within(UV, F, group))
    assert all(same_bytes(results[0], r) for r in results[1:])
    i, j, a = results[0]
    gi = group[i]
    assert (group[j] == gi).all() and (np.diff(i) >= 0).all()
    n_overlapping = 0
    monkeypatch.setattr(overlap, "_SMALL", 96)
    for k, (P, f) in enumerate(parts):
        ri, rj, ra = overlapping_pairs(P, f)
        mine = gi == k
        first = int(np.searchsorted(group, k))  # the chart's first triangle
        assert (i[mine] - first).tolist() == ri.tolist() and (j[mine] - first).tolist() == rj.tolist()
        assert ra.tobytes() == a[mine].tobytes()
        assert float(ra.sum()) == float(a[lo_hi(gi, k)].sum())  # the filter sums the island's run
        assert brute_pairs(P, f) == as_list((ri, rj, ra))
        n_overlapping += len(ri) > 0
    assert n_overlapping > 0


def lo_hi(gi, k):
    return slice(int(np.searchsorted(gi, k, "left")), int(np.searchsorted(gi, k, "right")))


def test_within_any_grouping():
    """Groups need not be consecutive: pairs within a group, whatever the order of the triangles."""
    rng = np.random.default_rng(4)
    UV, F, group = stacked_layout(rng, n_islands=40)
    label = rng.integers(0, 5, size=group.max() + 1)[group]  # islands merged into five groups
    perm = rng.permutation(len(F))
    got = as_list(overlapping_pairs_within(UV, F[perm], label[perm]))
    every = overlapping_pairs(UV, F[perm])
    within = [(x, y, z) for x, y, z in as_list(every) if label[perm][x] == label[perm][y]]
    assert got == within and len(got) > 20


# ---------------------------------------------------------------- the stage

def plain_degenerate(V, F, UV):
    """The per-island computation, term by term."""
    if not (np.isfinite(V).all() and np.isfinite(UV).all()):
        return "non-finite position or UV"
    e = V[F[:, [1, 2, 0]]] - V[F]
    scale = float(np.linalg.norm(e, axis=2).sum()) ** 2
    a3 = 0.5 * np.linalg.norm(np.cross(e[:, 0], -e[:, 2]), axis=1).sum()
    if a3 <= 1e-12 * max(scale, 1e-300):
        return "zero 3D area"
    d = UV[F[:, [1, 2]]] - UV[F[:, [0, 0]]]
    if 0.5 * np.abs(d[:, 0, 0] * d[:, 1, 1] - d[:, 0, 1] * d[:, 1, 0]).sum() <= 1e-12:
        return "zero UV area"
    return ""


def sheet(P, F, lift=0.1):
    return Island(np.c_[P, lift * P[:, 0] ** 2], F, P, np.arange(len(F)))


def test_degenerate_reasons_match_the_per_island_checks():
    P, F = grid(3)
    flat = sheet(P, F, 0.0)
    flat.V = np.c_[P, np.zeros(len(P))]
    nan = sheet(P, F)
    nan.UV = nan.UV.copy()
    nan.UV[2, 1] = np.nan
    islands = [sheet(P, F), Island(sheet(P, F).V, F, np.zeros_like(P), np.arange(len(F))), nan,
               Island(np.zeros((len(P), 3)), F, P, np.arange(len(F))), sheet(P * 1e-7, F), sheet(P * 1e-3, F)]
    arrays = [(i.V, i.F, i.UV) for i in islands]
    assert degenerate_reasons(arrays) == [plain_degenerate(*a) for a in arrays]
    assert degenerate_reasons(arrays)[:4] == ["", "zero UV area", "non-finite position or UV", "zero 3D area"]


def test_run_sums_are_numpy_sums_bit_for_bit():
    """Runs of every length up to past numpy's pairwise blocks (8, 128), values spanning magnitudes
    (so that the order of the additions shows in the last bits), rows of 1 and of 3 columns."""
    rng = np.random.default_rng(0)
    lengths = np.r_[rng.integers(0, 40, 300), [0, 1, 7, 8, 9, 127, 128, 129, 255, 256, 257, 1000, 4099]]
    rng.shuffle(lengths)
    for shape in ((int(lengths.sum()),), (int(lengths.sum()), 3)):
        x = rng.random(shape) * 10.0 ** rng.integers(-9, 9, size=shape)
        got = run_sums(x, lengths)
        ends = np.cumsum(lengths)
        want = np.array([x[e - n:e].sum() for e, n in zip(ends, lengths)])
        assert got.tobytes() == want.tobytes()
        assert got.tobytes() != np.add.reduceat(x.reshape(len(x), -1).sum(axis=1), np.r_[0, ends[:-1]]).tobytes()


def test_folded_counts_match_folded_faces():
    rng = np.random.default_rng(1)
    arrays = []
    for k in range(40):
        P, F = grid(int(rng.integers(1, 6)), int(rng.integers(1, 4)))
        P = P + rng.normal(scale=rng.choice([0.0, 0.1, 0.3]), size=P.shape)
        if k % 5 == 0:
            P = P * [-1, 1]  # mirrored: not folded
        if k % 7 == 0:
            P = np.zeros_like(P)  # no area: none folded
        arrays.append((np.c_[P, np.zeros(len(P))], F, P))
    want = [int(folded_faces(UV, F).sum()) for _V, F, UV in arrays]
    assert folded_counts(arrays) == want and sum(want) > 5


def plain_primitive(islands, cfg):
    """The overlap columns of one primitive computed plainly: the brute-force pairs of each kept
    island on its own, and of every kept island against the other non-degenerate islands, summed
    in pair order."""
    c = cfg["filter"]
    arrays = [island_arrays(island_row("o", 0, "p", k, isl)) for k, isl in enumerate(islands)]
    deg = [plain_degenerate(*a) for a in arrays]
    rows = [island_row("o", 0, "p", k, isl) for k, isl in enumerate(islands)]
    kept = [not d and c["min_vertices"] <= len(a[0]) < c["max_vertices"] and r["nonmanifold_edges"] == 0
            and r["boundary_loops"] == 1 and r["euler"] == 1 for a, d, r in zip(arrays, deg, rows)]
    live = [k for k, d in enumerate(deg) if not d]
    off = np.cumsum([0] + [len(arrays[k][0]) for k in live])
    UV = np.concatenate([arrays[k][2] for k in live])
    F = np.concatenate([arrays[k][1] + off[n] for n, k in enumerate(live)])
    group = np.concatenate([np.full(len(arrays[k][1]), k) for k in live])
    pairs = brute_pairs(UV, F, c["overlap_rel_area"], group=group,
                        need=np.array([kept[k] for k in group]))
    out = {}
    for k, (V, Fk, UVk) in enumerate(arrays):
        if not kept[k]:
            out[k] = (-1, -1.0, -1, -1.0)
            continue
        own = np.array([a for _, _, a in brute_pairs(UVk, Fk, c["overlap_rel_area"])])
        mine = [(group[i], group[j], a) for i, j, a in pairs if k in (group[i], group[j])]
        partners = {gj if gi == k else gi for gi, gj, _ in mine}
        cross = np.array([a for _, _, a in mine])
        out[k] = (len(own), float(own.sum()), len(partners), float(cross.sum()))
    return out


def stacked_islands(rng, n=30):
    """Small disk charts (5 to 12 vertices), many stacked as exact copies, some shifted, some
    folded, with fragments (3-4 vertices) among them."""
    shapes = []
    for s in range(4):
        P, F = grid(int(rng.integers(1, 4)), int(rng.integers(1, 3))) if s else grid(1)  # grid(1): a fragment
        P = P * rng.uniform(0.3, 0.8) + rng.uniform(0, 0.5, 2)
        shapes.append((P, F))
    out = []
    for _ in range(n):
        P, F = shapes[int(rng.integers(len(shapes)))]
        P = P.copy()
        if rng.random() < 0.2:
            P = P + rng.uniform(-0.2, 0.2, 2)
        if rng.random() < 0.1 and len(P) > 4:
            P[len(P) // 2] += [0.6, 0.6]  # a fold
        out.append(sheet(P, F))
    for _ in range(3):  # crumpled: many overlapping pairs of all sizes within the island
        P, F = grid(4)
        out.append(sheet(P, F))
        out[-1].UV = rng.uniform(0, 1, size=P.shape) ** 3
    return out


@pytest.mark.parametrize("seed", range(3))
def test_filter_overlap_columns_match_plain_computation(cfg, seed):
    islands = stacked_islands(np.random.default_rng(seed))
    rows = [island_row("o", 0, "p", k, isl) for k, isl in enumerate(islands)]
    got = {r["island"]: r for r in Filter().process({"split": pd.DataFrame(rows)}, cfg).rows}
    ref = plain_primitive(islands, cfg)
    for k, (n_own, a_own, n_cross, a_cross) in ref.items():
        r = got[k]
        assert (r["overlap_pairs"], r["overlap_area"], r["cross_overlap_islands"], r["cross_overlap_area"]) == \
            (n_own, a_own, n_cross, a_cross)
    assert sum(v[2] > 0 for v in ref.values()) > 5
    assert any(r["reason"] == "fragment" for r in got.values())


def test_filter_rows_come_in_primitive_order(cfg):
    """Rows in sorted (object_id, primitive) order, each primitive's rows in table order, as a
    pandas groupby would give them; rows not ok or without an island are left out."""
    P, F = grid(2)
    rows = []
    for oid, prim, k in [("b", 1, 0), ("a", 2, 0), ("b", 0, 1), ("a", 2, 1), ("b", 0, 0), ("a", 10, 0),
                         ("a", 2, 2)]:
        rows.append(island_row(oid, prim, "p", k, sheet(P + [3.0 * k, 0.0], F)))
    rows.append({**rows[0], "island_id": "b#p1", "island": -1})
    rows.append({**rows[1], "island_id": "x", "status": "dropped"})
    df = pd.DataFrame(rows).sample(frac=1.0, random_state=0)
    got = [r["island_id"] for r in Filter().process({"split": df}, cfg).rows]
    ok = df[(df["status"] == "ok") & (df["island"] >= 0)]
    want = [i for _, g in ok.groupby(["object_id", "primitive"], sort=True) for i in g["island_id"]]
    assert got == want and len(got) == 7


# ---------------------------------------------------------------- hand-built islands, known answers

#: the triangle x, y >= 0, x + y <= 1 cut into four: 6 vertices, 4 faces, a disk
HALF_P = np.array([[0, 0], [0.5, 0], [1, 0], [0, 0.5], [0.5, 0.5], [0, 1]], float)
HALF_F = np.array([[0, 1, 3], [1, 2, 4], [3, 4, 5], [1, 4, 3]])


def flat(P, F):
    return Island(np.c_[P, np.zeros(len(P))] + [0, 0, 0], F, P, np.arange(len(F)))


def reference_rows(islands, cfg):
    """The stage's columns for one primitive, island by island as the stage was first written: the
    checks in order, each kept island's own pairs and its pairs with every other non-degenerate
    island by brute force (every pair of triangles, separating axes, shapely), no grid, no classes."""
    c = cfg["filter"]
    rows = [island_row("o", 0, "p", k, isl) for k, isl in enumerate(islands)]
    arrays = [island_arrays(r) for r in rows]
    deg = [plain_degenerate(*a) for a in arrays]
    out = []
    for k, (r, (V, F, UV), d) in enumerate(zip(rows, arrays, deg)):
        n = len(V)
        reason = ("degenerate" if d else "fragment" if n < c["min_vertices"] else "too_large"
                  if n >= c["max_vertices"] else "non_manifold" if r["nonmanifold_edges"] else "not_disk"
                  if (r["boundary_loops"], r["euler"]) != (1, 1) else "")
        row = dict(reason=reason, n_folded=-1, overlap_pairs=-1, overlap_area=-1.0, cross_overlap_islands=-1,
                   cross_overlap_area=-1.0)
        if not reason:
            own = brute_pairs(UV, F, c["overlap_rel_area"])
            partners, area = set(), []
            for m, (_V2, F2, UV2) in enumerate(arrays):
                if m == k or deg[m]:
                    continue
                both = np.concatenate([UV, UV2])
                pairs = brute_pairs(both, np.concatenate([F, F2 + len(UV)]), c["overlap_rel_area"],
                                    group=np.r_[np.zeros(len(F), int), np.ones(len(F2), int)])
                partners |= {m} if pairs else set()
                area += [a for _, _, a in pairs]
            folded = int(folded_faces(UV, F).sum())
            row.update(n_folded=folded, overlap_pairs=len(own), overlap_area=float(sum(a for _, _, a in own)),
                       cross_overlap_islands=len(partners), cross_overlap_area=float(sum(area)))
            if folded or own:
                row["reason"] = "uv_overlap"
        out.append(row)
    return out


def test_hand_built_islands_known_answers(cfg):
    """Disks whose boxes overlap but triangles do not, disks overlapping by a known area, a
    fragment lying on a disk, an annulus, a closed surface, a fold: exact reasons and counts,
    areas to rounding, and the same columns as the plain island-by-island reference."""
    P, F = grid(4)
    annulus = [f for f in F if not np.allclose(P[f].mean(0), [0.5, 0.5], atol=0.2)]
    octa_V = np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]], float)
    octa_F = np.array([[0, 2, 4], [2, 1, 4], [1, 3, 4], [3, 0, 4], [2, 0, 5], [1, 2, 5], [3, 1, 5], [0, 3, 5]])
    octa_UV = np.array([[1, 0.5], [0, 0.5], [0.5, 1], [0.5, 0], [0.5, 0.5], [0.52, 0.48]]) + [10, 0]
    folded = HALF_P.copy()
    folded[4] = [0.1, 0.1]  # the middle vertex pulled inside: the centre face turns over
    islands = [
        flat(HALF_P, HALF_F),                              # 0: x + y <= 1
        flat([1.1, 1.1] - HALF_P, HALF_F),                 # 1: x + y >= 1.2 (boxes overlap 0's, triangles not)
        flat([0.9, 0.9] - HALF_P + [0, 3], HALF_F),        # 2, 3: overlapping by 0.17 (above 0 and 1)
        flat(HALF_P + [0, 3], HALF_F),
        flat(np.array([[0.1, 0.1], [0.3, 0.1], [0.1, 0.3], [0.2, 0.2]]), np.array([[0, 1, 3], [0, 3, 2]])),  # 4
        Island(np.c_[P, np.zeros(len(P))], np.array(annulus), P + [5, 0], np.arange(len(annulus))),  # 5
        Island(octa_V, octa_F, octa_UV, np.arange(8)),     # 6: closed, no boundary
        flat(folded + [20, 0], HALF_F),                    # 7
    ]
    got = {r["island"]: r for r in Filter().process(
        {"split": pd.DataFrame([island_row("o", 0, "p", k, isl) for k, isl in enumerate(islands)])}, cfg).rows}
    got = [got[k] for k in range(len(islands))]
    assert [r["reason"] for r in got] == ["", "", "", "", "fragment", "not_disk", "not_disk", "uv_overlap"]
    assert got[5]["error"] == "2 boundary loops, Euler characteristic 0"
    assert got[6]["error"] == "0 boundary loops, Euler characteristic 2"
    assert got[4]["error"] == "4 vertices < 5"
    # 0 overlaps the fragment 4 lying on it (area 0.02: its two triangles, 0.01 each), not 1 (boxes overlap only)
    assert (got[0]["cross_overlap_islands"], got[1]["cross_overlap_islands"]) == (1, 0)
    assert got[0]["cross_overlap_area"] == pytest.approx(0.02, rel=1e-12) and got[1]["cross_overlap_area"] == 0.0
    assert [got[k]["cross_overlap_islands"] for k in (2, 3)] == [1, 1]
    assert got[2]["cross_overlap_area"] == pytest.approx(0.17, rel=1e-12)
    assert got[3]["cross_overlap_area"] == got[2]["cross_overlap_area"]
    assert all(got[k]["n_folded"] == 0 and got[k]["overlap_pairs"] == 0 for k in range(4))
    assert got[7]["n_folded"] == 1 and got[7]["overlap_pairs"] > 0
    assert [r["cross_overlap_islands"] for r in got[4:7]] == [-1, -1, -1]
    ref = reference_rows(islands, cfg)
    cols = list(ref[0])
    assert [[r[c] for c in cols] for r in got] == [[r[c] for c in cols] for r in ref]


@pytest.mark.parametrize("B, area", [
    (TRI + [0.25, 0.25], 0.125),                               # overlapping: a right triangle of legs 1/2
    (np.array([[1, 0], [0, 1], [1, 1]], float), None),         # touching along the hypotenuse
    (np.array([[1, 0], [2, 0], [1, 1]], float), None),         # touching at a vertex
    (np.array([[1, 1], [0.6, 1], [1, 0.6]], float), None),     # boxes overlap, triangles do not
    (np.array([[3, 3], [4, 3], [3, 4]], float), None),         # far apart
    (TRI * 0.5, 0.125),                                        # inside, sharing a corner
])
def test_triangle_pairs_known_answers(every_path, B, area):
    UV = np.concatenate([TRI, B])
    F = np.array([[0, 1, 2], [3, 4, 5]])
    for kw in ({}, {"group": np.array([0, 1])}, {"group": np.array([0, 1]), "need": np.array([False, True])}):
        i, j, a = every_path(UV, F, **kw)
        if area is None:
            assert len(i) == 0
        else:
            assert (i.tolist(), j.tolist()) == ([0], [1]) and a[0] == pytest.approx(area, rel=1e-12)
    assert len(every_path(UV, F, group=np.array([0, 1]), need=np.array([False, False]))[0]) == 0


def test_malformed_island_arrays_get_a_reason(cfg):
    """Split rows no split stage writes (a face index outside the island, fewer UVs than vertices,
    lists that are not rows) are degenerate with their reason, next to a normal island; no crash."""
    P, F = grid(2)
    good = island_row("o", 0, "p", 0, flat(P, F))
    outside = {**island_row("o", 0, "p", 1, flat(P + 3, F)), "faces": np.r_[F.reshape(-1)[:-1], 99]}
    negative = {**island_row("o", 0, "p", 2, flat(P + 6, F)), "faces": np.r_[-1, F.reshape(-1)[1:]]}
    short_uv = {**island_row("o", 0, "p", 3, flat(P + 9, F)), "uv": (P + 9)[:-1].reshape(-1)}
    ragged = {**island_row("o", 0, "p", 4, flat(P + 12, F)), "vertices": np.zeros(7)}
    got = {r["island"]: r for r in Filter().process(
        {"split": pd.DataFrame([good, outside, negative, short_uv, ragged])}, cfg).rows}
    assert got[0]["status"] == "ok" and got[0]["cross_overlap_islands"] == 0
    assert [(got[k]["reason"], got[k]["error"]) for k in range(1, 5)] == [
        ("degenerate", "face index outside the vertices"), ("degenerate", "face index outside the vertices"),
        ("degenerate", "not as many UVs as vertices"),
        ("degenerate", "island arrays not in rows of 3 (vertices, faces) and 2 (UVs)")]
