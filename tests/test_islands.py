import numpy as np

from artuv_bench.geometry.islands import face_island_labels, split_islands, topology
from artuv_bench.geometry import weld
from artuv_bench.geometry.mesh import Mesh
from artuv_bench.geometry.shapes import bent_strip, cube_six_islands, cylinder_three_islands, grid, mirrored_pair


def test_cube_has_six_islands_of_four_vertices():
    islands = split_islands(cube_six_islands())
    assert len(islands) == 6
    assert [len(i.V) for i in islands] == [4] * 6
    assert [len(i.F) for i in islands] == [2] * 6
    for isl in islands:
        assert np.isclose(isl.area_3d, 1.0) and np.isclose(isl.signed_area_uv, 1.0)
        assert topology(isl.F, len(isl.V)) == {"boundary_loops": 1, "euler": 1, "nonmanifold_edges": 0}


def test_cylinder_has_side_and_two_caps():
    n = 12
    islands = split_islands(cylinder_three_islands(n))
    assert len(islands) == 3
    side, cap0, cap1 = islands
    # the side is cut along one line: its seam column is doubled in UV
    assert len(side.V) == 2 * (n + 1) and len(side.F) == 2 * n
    assert len(cap0.V) == len(cap1.V) == n + 1
    for isl in islands:
        assert topology(isl.F, len(isl.V))["boundary_loops"] == 1
    # the side's UV is the developed cylinder (2 pi x height); its 3D area is the prism's
    assert np.isclose(side.signed_area_uv, 2 * np.pi * 2.0)
    assert np.isclose(side.area_3d, n * 2 * np.sin(np.pi / n) * 2.0)


def test_mirrored_island_is_separate_and_clockwise():
    a, b = split_islands(mirrored_pair(4))
    assert len(a.V) == len(b.V) == 25
    assert a.signed_area_uv > 0 > b.signed_area_uv
    assert np.isclose(a.signed_area_uv, -b.signed_area_uv)


def test_one_sheet_with_continuous_uv_is_one_island():
    isl = split_islands(bent_strip())
    assert len(isl) == 1


def test_edge_uv_must_agree_at_both_ends():
    # two triangles sharing edge (1, 2); UVs agree at vertex 1 only -> two islands
    pos = np.array([[0, 1, 2], [2, 1, 3]])
    uv = np.array([[[0, 0], [1, 0], [0, 1]], [[0, 5], [1, 0], [1, 1]]], dtype=float)
    assert face_island_labels(pos, uv).tolist() == [0, 1]
    uv[1, 0] = [0, 1]
    assert face_island_labels(pos, uv).tolist() == [0, 0]


def test_uv_tolerance_merges_float_noise():
    pos = np.array([[0, 1, 2], [2, 1, 3]])
    uv = np.array([[[0, 0], [1, 0], [0, 1]], [[0, 1 + 1e-9], [1, 0], [1, 1]]], dtype=float)
    assert face_island_labels(pos, uv, 0.0).tolist() == [0, 1]
    assert face_island_labels(pos, uv, 1e-6).tolist() == [0, 0]


def test_weld_treats_negative_zero_as_zero():
    idx, unique = weld(np.array([[0.0, 1, 2], [-0.0, 1, 2], [1, 1, 1]]))
    assert idx[0] == idx[1] != idx[2] and len(unique) == 2


def test_islands_join_across_duplicated_positions():
    # glTF-style: a seam-free grid whose vertices are duplicated per face still is one island
    P, F = grid(3)
    V = np.c_[P, np.zeros(len(P))]
    Vd, UVd = V[F.reshape(-1)], P[F.reshape(-1)]
    mesh = Mesh(Vd, np.arange(len(Vd)).reshape(-1, 3), UVd)
    islands = split_islands(mesh)
    assert len(islands) == 1 and len(islands[0].V) == 16


def test_topology_of_annulus_and_closed_surface():
    P, F = grid(4)
    # remove the two central faces: a hole -> 2 boundary loops
    keep = np.ones(len(F), bool)
    centre = [i for i, f in enumerate(F) if np.allclose(P[f].mean(0), [0.5, 0.5], atol=0.2)]
    keep[centre] = False
    t = topology(F[keep], len(P))
    assert t["boundary_loops"] == 2 and t["euler"] == 0
    tet = np.array([[0, 1, 2], [0, 3, 1], [1, 3, 2], [2, 3, 0]])
    assert topology(tet, 4) == {"boundary_loops": 0, "euler": 2, "nonmanifold_edges": 0}


def reference_topology(F, n_vertices: int) -> dict:
    """topology's definitions written out with dicts and a union-find, one face at a time."""
    F = [tuple(int(v) for v in f) for f in np.asarray(F).reshape(-1, 3)]
    if not F:
        return {"boundary_loops": 0, "euler": n_vertices, "nonmanifold_edges": 0}
    count = {}
    for a, b, c in F:
        for u, v in ((a, b), (b, c), (c, a)):
            count[min(u, v), max(u, v)] = count.get((min(u, v), max(u, v)), 0) + 1
    parent = {}

    def find(x):
        while parent.setdefault(x, x) != x:
            x = parent[x]
        return x
    for (u, v), c in count.items():
        if c == 1:  # a boundary edge joins its two ends
            parent[find(u)] = find(v)
    return {"boundary_loops": len({find(x) for x in list(parent)}),
            "euler": len({v for f in F for v in f}) - len(count) + len(F),
            "nonmanifold_edges": sum(c > 2 for c in count.values())}


def test_topology_one_many_and_per_chart_equal_a_reference_written_out():
    from artuv_bench.geometry.islands import chart_topology, topology_many

    P, F = grid(4)
    keep = np.ones(len(F), bool)
    keep[[i for i, f in enumerate(F) if np.allclose(P[f].mean(0), [0.5, 0.5], atol=0.2)]] = False
    meshes = [(F[keep], len(P)),
              (np.array([[0, 1, 2], [0, 3, 1], [1, 3, 2], [2, 3, 0]]), 4),
              (np.array([[0, 1, 2], [0, 1, 3], [0, 1, 4]]), 5),
              (np.array([[0, 1, 2]]), 4),
              (np.array([[0, 0, 1], [0, 1, 2]]), 3),           # a degenerate face: a self-loop edge
              (np.array([[0, 1, 2], [3, 4, 5]]), 6),           # two components: two loops
              (np.zeros((0, 3), dtype=np.int64), 3)]
    for shape in (cube_six_islands(), cylinder_three_islands(12), mirrored_pair(), bent_strip()):
        meshes += [(isl.F, len(isl.V)) for isl in split_islands(shape)]
    want = [reference_topology(*m) for m in meshes]
    assert [topology(*m) for m in meshes] == want
    assert topology_many([m[0] for m in meshes], [m[1] for m in meshes]) == want
    assert want[2]["nonmanifold_edges"] == 1 and want[0]["boundary_loops"] == 2 and want[1]["boundary_loops"] == 0
    assert want[5]["boundary_loops"] == 2
    assert topology_many([], []) == []
    # chart_topology of the meshes as the charts of one stacked mesh
    offset = np.cumsum([0] + [m[1] for m in meshes])
    Fs = np.concatenate([np.asarray(f, dtype=np.int64).reshape(-1, 3) + o for (f, _), o in zip(meshes, offset)])
    labels = np.repeat(np.arange(len(meshes)), [len(f) for f, _ in meshes])
    t = chart_topology(Fs, int(offset[-1]), labels, n_charts=len(meshes))
    for i, (f, _) in enumerate(meshes):
        if len(f):
            assert {k: int(t[k][i]) for k in ("boundary_loops", "euler", "nonmanifold_edges")} == want[i]
        else:  # a chart without faces has no vertices either (the mesh's own Euler number is topology's rule)
            assert t["faces"][i] == 0 and t["vertices"][i] == 0


# ---------------------------------------------------------------- one definition of islands and seams


def _quad(uv_second):
    """Two triangles sharing the 3D edge (1, 2), each with its own UV vertices (an artist's split file)."""
    V = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0]], float)
    UV = np.array([[0, 0], [1, 0], [0, 1], *uv_second], float)
    return Mesh(V, [[0, 1, 2], [2, 1, 3]], UV, [[0, 1, 2], [3, 4, 5]])


def test_islands_and_seams_share_the_tolerance():
    from artuv_bench.geometry.charts import uv_seams
    from artuv_bench.geometry import UV_TOL
    from artuv_bench.metrics.seams import halfedge_keys, island_labels

    m = _quad([[0, 1 + 1e-7], [1, 0], [1, 1]])   # float noise at vertex 2
    pos = weld(m.V)[0][m.F]
    assert uv_seams(m, 0.0).tolist() == [[1, 2]] and face_island_labels(pos, m.corner_uv).tolist() == [0, 1]
    assert uv_seams(m).tolist() == [] and face_island_labels(pos, m.corner_uv, UV_TOL).tolist() == [0, 0]
    # the metrics' keys are the same keys (exact)
    assert island_labels(halfedge_keys(pos, m.corner_uv)[1]).tolist() == [0, 1]


def test_a_nan_uv_agrees_with_nothing_not_even_itself():
    from artuv_bench.geometry.charts import uv_seams

    m = _quad([[0, 1], [1, 0], [1, 1]])
    pos = weld(m.V)[0][m.F]
    assert uv_seams(m).tolist() == [] and face_island_labels(pos, m.corner_uv).tolist() == [0, 0]
    m.UV[4] = [np.nan, 0]                         # vertex 1 of the second face
    assert uv_seams(m).tolist() == [[1, 2]] and face_island_labels(pos, m.corner_uv).tolist() == [0, 1]
    # a face with a repeated vertex: its edges (0, 1) and (1, 0) through the same NaN corner still differ
    V = np.array([[0, 0, 0], [1, 0, 0]], float)
    tri = Mesh(V, [[0, 1, 0]], np.array([[0, 0], [np.nan, 0]]), [[0, 1, 0]])
    assert uv_seams(tri, 0.0).tolist() == [[0, 1]]
    tri.UV[1] = [1, 0]
    assert uv_seams(tri, 0.0).tolist() == []


def test_packer_charts_join_at_shared_uv_indices_islands_at_agreeing_edges():
    from artuv_bench.geometry.islands import uv_index_charts

    # two triangles touching at one vertex that shares its UV index: one packer chart, two islands
    V = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [-1, 0, 0], [0, -1, 0]], float)
    F = np.array([[0, 1, 2], [0, 3, 4]])
    UV = np.array([[0, 0], [1, 0], [0, 1], [-1, 0], [0, -1]], float)
    face_chart, uv_chart = uv_index_charts(F, len(UV))
    assert len(set(face_chart.tolist())) == 1 and len(set(uv_chart.tolist())) == 1
    assert face_island_labels(weld(V)[0][F], UV[F]).tolist() == [0, 1]
