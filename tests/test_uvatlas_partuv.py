"""UVAtlas (Open3D) and PartUV (its C++ core on a geometric tree): valid layouts on meshes built here,
the non-manifold input that crashes both solvers made safe first, and the cut that does it."""
import numpy as np
import pytest

from artuv_bench.geometry.charts import manifold_cut
from artuv_bench.geometry import signed_areas_2d, weld
from artuv_bench.geometry.mesh import Mesh
from artuv_bench.geometry.shapes import cylinder_three_islands

# three triangles on the edge (0, 1): a "book" whose spine is an edge of three faces
BOOK_V = np.array([[0, 0, 0], [0, 0, 1], [1, 0, 0.5], [-1, 0, 0.5], [0, 1, 0.5]], float)
BOOK_F = np.array([[0, 1, 2], [1, 0, 3], [0, 1, 4]])


def test_manifold_cut_splits_an_edge_of_three_faces_and_a_repeated_vertex():
    Fs, vert_of = manifold_cut(BOOK_F, 5)
    assert Fs.shape == BOOK_F.shape
    assert np.array_equal(vert_of[Fs], BOOK_F)            # same positions, corner for corner
    e = np.sort(Fs[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2), axis=1)
    assert np.unique(e, axis=0, return_counts=True)[1].max() == 1   # no face shares an edge any more
    Fs, vert_of = manifold_cut(np.array([[0, 1, 2], [0, 0, 1]]), 3)
    assert len(set(Fs[1])) == 3 and np.array_equal(vert_of[Fs], [[0, 1, 2], [0, 0, 1]])
    cyl = cylinder_three_islands(8)
    index, W = weld(cyl.V)
    Fs, vert_of = manifold_cut(index[cyl.F], len(W))
    assert len(vert_of) == len(W)                             # a manifold mesh keeps its vertices


def _check(out: Mesh, mesh: Mesh):
    assert out.FUV.shape == mesh.F.shape and np.isfinite(out.UV).all()
    a = signed_areas_2d(out.UV, out.FUV)
    assert (np.abs(a) > 0).mean() > 0.99


def test_uvatlas_unwraps_a_cylinder_and_a_non_manifold_book():
    pytest.importorskip("open3d", exc_type=ImportError)  # also when a system library it needs is missing (libusb)
    from artuv_bench.methods import get_method
    from artuv_bench.metrics import compute_metrics

    cyl = cylinder_three_islands(16)
    m = get_method("uvatlas")
    out = m.unwrap(Mesh(cyl.V, cyl.F))
    _check(out, cyl)
    v = compute_metrics(out, names=["fragments", "flipped_pct", "overlap_pct"])
    assert v["fragments"] == m.stats["uvatlas_charts"] >= 2 and v["flipped_pct"] == 0 and v["overlap_pct"] < 1e-6
    assert out.UV.min() >= 0 and out.UV.max() <= 1                          # packed in its texture
    book = get_method("uvatlas").unwrap(Mesh(BOOK_V, BOOK_F))               # UVAtlas alone: SIGSEGV here
    _check(book, Mesh(BOOK_V, BOOK_F))


def test_partuv_on_a_geometric_tree_is_deterministic_and_takes_a_non_manifold_book():
    pytest.importorskip("sklearn")
    from artuv_bench.methods import get_method
    from artuv_bench.methods.partuv_method import geometric_tree
    from artuv_bench.metrics import compute_metrics

    cyl = cylinder_three_islands(16)
    index, W = weld(cyl.V)
    tree = geometric_tree(W, index[cyl.F])
    m = len(cyl.F)
    assert sorted(tree) == list(range(m, 2 * m - 1))                           # PartUV's full binary tree
    assert sorted(c for n in tree.values() for c in (n["left"], n["right"])) == list(range(2 * m - 2))
    a, b = get_method("partuv"), get_method("partuv")
    out, again = a.unwrap(Mesh(cyl.V, cyl.F)), b.unwrap(Mesh(cyl.V, cyl.F))
    _check(out, cyl)
    assert np.array_equal(out.UV[out.FUV], again.UV[again.FUV])
    v = compute_metrics(out, names=["fragments", "flipped_pct", "overlap_pct", "conformal"])
    assert v["fragments"] == a.stats["partuv_charts"] >= 1 and v["flipped_pct"] == 0 and v["overlap_pct"] < 1e-6
    assert v["conformal"] < 1.5                                                 # ABF charts under its threshold
    _check(get_method("partuv").unwrap(Mesh(BOOK_V, BOOK_F)), Mesh(BOOK_V, BOOK_F))  # the core: exit(3) alone
