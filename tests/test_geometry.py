import numpy as np
import pytest

from artuv_bench.geometry import folded_faces, orientation, signed_areas_2d, triangle_areas_3d
from artuv_bench.geometry.overlap import overlap_area, overlapping_pairs
from artuv_bench.geometry.shapes import grid


def test_areas():
    V = np.array([[0, 0, 0], [2, 0, 0], [0, 3, 0]], float)
    assert triangle_areas_3d(V, np.array([[0, 1, 2]])) == pytest.approx([3.0])
    UV = V[:, :2]
    assert signed_areas_2d(UV, np.array([[0, 1, 2], [0, 2, 1]])) == pytest.approx([3.0, -3.0])


def test_two_triangles_with_known_overlap_area():
    # right triangles (0,0),(2,0),(0,2) and (1,0),(3,0),(1,2): overlap is (1,0),(2,0),(1,1): area 0.5
    UV = np.array([[0, 0], [2, 0], [0, 2], [1, 0], [3, 0], [1, 2]], float)
    F = np.array([[0, 1, 2], [3, 4, 5]])
    i, j, area = overlapping_pairs(UV, F)
    assert i.tolist() == [0] and j.tolist() == [1]
    assert area == pytest.approx([0.5])
    assert overlap_area(UV, F) == pytest.approx(0.5)


def test_touching_edges_and_vertices_are_not_overlap():
    P, F = grid(5)
    assert len(overlapping_pairs(P, F)[0]) == 0
    UV = np.array([[0, 0], [1, 0], [0, 1], [1, 0], [2, 0], [1, 1]], float)  # share one vertex
    assert len(overlapping_pairs(UV, np.array([[0, 1, 2], [3, 4, 5]]))[0]) == 0


def test_overlap_between_groups_only():
    UV = np.array([[0, 0], [2, 0], [0, 2], [1, 0], [3, 0], [1, 2]], float)
    F = np.array([[0, 1, 2], [3, 4, 5]])
    assert len(overlapping_pairs(UV, F, group=np.array([7, 7]))[0]) == 0
    assert len(overlapping_pairs(UV, F, group=np.array([7, 8]))[0]) == 1


def test_fold_is_found_and_mirroring_is_not_a_fold():
    P, F = grid(3)
    assert not folded_faces(P, F).any()
    assert not folded_faces(P * [-1, 1], F).any()  # a mirrored chart: all clockwise
    assert orientation(P, F) == 1 and orientation(P * [-1, 1], F) == -1
    Q = P.copy()
    centre = 5  # interior vertex (1,1) of the 4x4 grid, pushed beyond its neighbours
    Q[centre] = [1.2, 1.2]
    folded = folded_faces(Q, F)
    assert folded.any() and folded.sum() < len(F) / 2
    assert len(overlapping_pairs(Q, F)[0]) > 0


# ---------------------------------------------------------------- overlapping_pairs vs brute force

def _brute_pairs(UV, F, rel_tol=1e-6, group=None):
    """Reference: every pair i < j; those a plain separating-axis test finds only touching
    (a gap of at least -1e-9 times the pair's size on one of the six edge normals) are
    out, the others are measured by shapely's exact intersection.  (Shapely alone is not
    a reference: on nearly collinear edges its clipping can fail, e.g. return a whole
    triangle lying outside the other.)"""
    import shapely
    area = np.abs(signed_areas_2d(UV, F))
    live = np.flatnonzero(area > 0)
    i, j = np.triu_indices(len(live), k=1)
    i, j = live[i], live[j]
    if group is not None:
        keep = group[i] != group[j]
        i, j = i[keep], j[keep]
    A, B = UV[F[i]], UV[F[j]]
    tol = 1e-9 * np.maximum(np.ptp(A, axis=1).max(axis=1), np.ptp(B, axis=1).max(axis=1))
    touch = np.zeros(len(i), dtype=bool)
    for T in (A, B):
        for e in range(3):
            d = T[:, (e + 1) % 3] - T[:, e]
            n = np.column_stack([-d[:, 1], d[:, 0]]) / np.linalg.norm(d, axis=1, keepdims=True)
            pa, pb = np.einsum("kij,kj->ki", A, n), np.einsum("kij,kj->ki", B, n)
            touch |= (pa.max(axis=1) <= pb.min(axis=1) + tol) | (pb.max(axis=1) <= pa.min(axis=1) + tol)
    i, j = i[~touch], j[~touch]
    polys = shapely.polygons(UV[F])
    inter = shapely.area(shapely.intersection(polys[i], polys[j]))
    hit = inter > rel_tol * np.minimum(area[i], area[j])
    return i[hit], j[hit], inter[hit]


def _assert_same_pairs(UV, F, **kw):
    i, j, a = overlapping_pairs(UV, F, **kw)
    ri, rj, ra = _brute_pairs(UV, F, **kw)
    assert (i < j).all()
    got = dict(zip(zip(i.tolist(), j.tolist()), a.tolist()))
    ref = dict(zip(zip(ri.tolist(), rj.tolist()), ra.tolist()))
    assert len(got) == len(i)  # no pair twice
    assert set(got) == set(ref)
    for k, v in ref.items():
        assert got[k] == pytest.approx(v, rel=1e-12, abs=0)
    return len(ref)


def _random_layout(rng, n_grid=9, n_free=120):
    """A perturbed grid (shared edges and vertices, folds), an unwelded copy of part of it
    (collinear touching without shared indices), free random triangles of varied sizes
    (some mirrored), exact duplicates, degenerate triangles and T-junctions."""
    P, F = grid(n_grid)
    P = P.copy()
    inner = np.flatnonzero((P > 0).all(axis=1) & (P < 1).all(axis=1))
    P[inner] += rng.normal(scale=rng.choice([0.01, 0.05, 0.12]), size=(len(inner), 2))  # some folds
    UV, faces = [P], [F]
    n = len(P)
    # unwelded copy of some grid triangles, shifted by whole cells: touches without shared indices
    sub = F[rng.choice(len(F), 30, replace=False)]
    Q, _ = grid(n_grid)
    shift = np.array([rng.integers(0, 3), rng.integers(0, 3)]) / n_grid
    UV.append(Q[sub].reshape(-1, 2) + shift)
    faces.append(n + np.arange(3 * len(sub)).reshape(-1, 3))
    n += 3 * len(sub)
    # free triangles: random centres, sizes over two orders of magnitude, random winding
    c = rng.uniform(-0.2, 1.2, size=(n_free, 1, 2))
    s = 10 ** rng.uniform(-2.5, -0.5, size=(n_free, 1, 1))
    T = c + s * rng.normal(size=(n_free, 3, 2))
    UV.append(T.reshape(-1, 2))
    faces.append(n + np.arange(3 * n_free).reshape(-1, 3))
    n += 3 * n_free
    # a fan around one free vertex sharing it (shared vertex only), wedges partly overlapping
    centre = n - 1
    ang = np.sort(rng.uniform(0, 2 * np.pi, 8))
    fan = UV[-1][-1] + 0.05 * np.column_stack([np.cos(ang), np.sin(ang)])
    UV.append(fan)
    faces.append(np.column_stack([np.full(4, centre), n + np.arange(0, 8, 2), n + np.arange(1, 8, 2)]))
    n += 8
    # T-junction: a triangle whose edge lies along part of a grid boundary edge, outside the grid
    UV.append(np.array([[0.1, 0.0], [0.05, 0.0], [0.07, -0.05]]))
    faces.append(n + np.array([[0, 1, 2]]))
    n += 3
    # degenerate: collinear vertices, and a repeated index
    UV.append(np.array([[0.2, 0.2], [0.4, 0.4], [0.6, 0.6]]))
    faces.append(n + np.array([[0, 1, 2], [0, 0, 1]]))
    n += 3
    F = np.concatenate(faces)
    dup = F[rng.choice(len(F), 10, replace=False)]
    F = np.concatenate([F, dup, dup[:3, ::-1]])  # exact duplicates, also with reversed winding
    UV = np.concatenate(UV)
    # duplicated vertices: same positions, other indices
    k = rng.choice(len(F), 5, replace=False)
    UV = np.concatenate([UV, UV[F[k]].reshape(-1, 2)])
    F = np.concatenate([F, len(UV) - 15 + np.arange(15).reshape(-1, 3)])
    return UV, F


@pytest.mark.parametrize("seed", range(5))
def test_overlapping_pairs_match_brute_force(seed):
    rng = np.random.default_rng(seed)
    UV, F = _random_layout(rng)
    assert _assert_same_pairs(UV, F) > 0
    group = rng.integers(0, 4, size=len(F))
    _assert_same_pairs(UV, F, group=group)
    _assert_same_pairs(UV, F, rel_tol=1e-2)
    # the same under a transform that keeps nothing axis-aligned, mirrored
    R = np.array([[np.cos(0.7), -np.sin(0.7)], [np.sin(0.7), np.cos(0.7)]]) @ np.diag([-1.0, 1.0])
    _assert_same_pairs(UV @ R.T * 1e3 + 5.0, F, group=group)
    # face order does not matter: the same pairs, renumbered
    perm = rng.permutation(len(F))
    i, j, a = overlapping_pairs(UV, F[perm])
    i0, j0, a0 = overlapping_pairs(UV, F)
    ref = {(min(x, y), max(x, y)): v for x, y, v in zip(perm[i].tolist(), perm[j].tolist(), a.tolist())}
    assert ref == pytest.approx(dict(zip(zip(i0.tolist(), j0.tolist()), a0.tolist())), rel=1e-12)


def test_overlapping_pairs_on_injective_and_folded_grids():
    P, F = grid(12)
    assert len(overlapping_pairs(P, F)[0]) == 0
    assert len(overlapping_pairs(P * [-1, 1], F)[0]) == 0  # mirrored: all clockwise
    rng = np.random.default_rng(3)
    Q = P.copy()
    inner = np.flatnonzero((P > 0).all(axis=1) & (P < 1).all(axis=1))
    Q[inner] += rng.normal(scale=0.04, size=(len(inner), 2))
    assert _assert_same_pairs(Q, F) > 0


def test_overlapping_pairs_stacks_and_mixed_sizes():
    # ten exact copies of one triangle (other indices): every pair overlaps fully
    UV = np.tile(np.array([[0, 0], [1, 0], [0, 1]], float), (10, 1))
    F = np.arange(30).reshape(-1, 3)
    i, j, a = overlapping_pairs(UV, F)
    assert len(i) == 45 and a == pytest.approx(np.full(45, 0.5))
    # one huge triangle over many tiny ones (the grid cells must grow)
    rng = np.random.default_rng(0)
    c = rng.uniform(0, 1, size=(300, 1, 2))
    T = c + 1e-3 * rng.normal(size=(300, 3, 2))
    UV = np.concatenate([np.array([[-1, -1], [3, -1], [-1, 3]], float), T.reshape(-1, 2)])
    F = np.arange(len(UV)).reshape(-1, 3)
    assert _assert_same_pairs(UV, F) >= 300
    # several huge triangles over specks eleven orders of magnitude smaller
    big = rng.uniform(-1e3, 1e3, size=(12, 3, 2))
    specks = rng.uniform(-300, 300, size=(200, 1, 2)) + 1e-8 * rng.normal(size=(200, 3, 2))
    UV = np.concatenate([big, specks]).reshape(-1, 2)
    F = np.arange(len(UV)).reshape(-1, 3)
    assert _assert_same_pairs(UV, F) > 0


def test_separated_detects_touching_and_overlap():
    from artuv_bench.geometry.overlap import separated
    A = np.array([[[0, 0], [1, 0], [0, 1]]] * 4, float)
    B = np.array([[[1, 0], [0, 1], [1, 1]],          # shares an edge
                  [[1, 0], [2, 0], [1, 1]],          # shares a vertex
                  [[0.5, 0], [1.5, 0], [0.5, 1]],    # overlaps
                  [[0.2, 0.2], [0.3, 0.2], [0.2, 0.3]]], float)  # inside
    assert separated(A, B).tolist() == [True, True, False, False]


def test_box_pairs_match_brute_force():
    from artuv_bench.geometry.overlap import _box_pairs
    rng = np.random.default_rng(1)
    lo = rng.uniform(0, 1, size=(400, 2))
    w = 10 ** rng.uniform(-3, -0.3, size=(400, 2))
    lo[:5] = [0.25, 0.25]  # identical boxes
    w[:5] = 0.1
    hi = lo + w
    lo[10], hi[10] = [lo[11, 0] - 0.05, lo[11, 1]], [lo[11, 0], hi[11, 1]]  # box 10 ends where 11 starts
    got = set()
    for a, b in _box_pairs(lo[:, 0], lo[:, 1], hi[:, 0], hi[:, 1]):
        assert (a < b).all()
        pairs = set(zip(a.tolist(), b.tolist()))
        assert not pairs & got and len(pairs) == len(a)
        got |= pairs
    i, j = np.triu_indices(400, k=1)
    ov = (lo[i] < hi[j]).all(axis=1) & (lo[j] < hi[i]).all(axis=1)
    assert got == set(zip(i[ov].tolist(), j[ov].tolist()))
