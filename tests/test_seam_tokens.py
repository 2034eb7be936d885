"""SeamGPT's seam tokens: vocabulary, normalisation, ordering, round trips and malformed sequences."""
import numpy as np
import pytest

from artuv_bench.geometry import weld
from artuv_bench.geometry.charts import edge_keys, split_charts, uv_seams
from artuv_bench.geometry.mesh import Mesh
from artuv_bench.models.seamgpt import tokens as T
from artuv_bench.geometry.shapes import cube_six_islands, cylinder_three_islands, grid


def keyset(seams, V):
    return set(edge_keys(seams, len(weld(V)[1])).tolist())


def flat_grid(n=4):
    P, F = grid(n)
    return np.c_[P, np.zeros(len(P))], F


def test_vocabulary():
    assert (T.N_BINS, T.SOS, T.EOS, T.PAD, T.VOCAB) == (1024, 1024, 1025, 1026, 1027)
    assert T.TOKENS_PER_SEGMENT == 6 and T.COORD_ORDER == (1, 2, 0)


def test_normalize_into_the_unit_cube_and_back():
    V = np.array([[1.0, 2.0, 3.0], [5.0, 3.0, 4.0], [3.0, 2.5, 3.5]])
    Vn, c, s = T.normalize(V)
    assert s == 4.0 and np.allclose(c, [3.0, 2.5, 3.5])
    assert np.allclose(Vn.min(axis=0), [-0.5, -0.125, -0.125]) and np.allclose(Vn.max(axis=0), [0.5, 0.125, 0.125])
    assert np.allclose(T.denormalize(Vn, c, s), V)
    assert T.normalize(np.ones((3, 3)))[2] == 1.0            # a point: scale 1, no division by zero


def test_quantize_bins_and_cell_centres():
    x = np.array([-0.5, -0.5 + 1 / 1024 - 1e-12, 0.0, 0.5, 0.7])
    assert T.quantize(x).tolist() == [0, 0, 512, 1023, 1023]
    y = np.linspace(-0.5, 0.5, 101)
    assert np.abs(T.dequantize(T.quantize(y)) - y).max() <= 0.5 / 1024 + 1e-12


def test_token_order_is_y_z_x_sorted_endpoints_then_segments():
    # a triangle in z = 0; bins (x, y, z): A (0, 0, 512), B (1023, 0, 512), C (0, 1023, 512)
    V = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0]])
    F = np.array([[0, 1, 2]])
    ids = weld(V)[0]                                             # welded ids (sorted positions)
    A, B, C = ids
    t = T.tokenize(V, np.array([[C, A], [B, A]]))
    # endpoints written (y, z, x); A < B < C in that order; segments AB then AC
    assert t.tolist() == [T.SOS, 0, 512, 0, 0, 512, 1023, 0, 512, 0, 1023, 512, 0, T.EOS]
    assert t.dtype == np.int64 and len(T.tokenize(V, np.zeros((0, 2), int))) == 2
    out = T.detokenize(t, V, F, repair=False)
    assert keyset(out, V) == keyset(np.array([[A, B], [A, C]]), V)
    assert len(T.tokenize(V, np.array([[C, A], [B, A]]), max_tokens=9)) == 8  # whole segments only


@pytest.mark.parametrize("make", [cylinder_three_islands, cube_six_islands])
def test_round_trip_reproduces_artist_seams_exactly(make):
    m = make()
    s = uv_seams(m)
    out = T.detokenize(T.tokenize(m.V, s), m.V, m.F, repair=False)
    assert keyset(out, m.V) == keyset(s, m.V)
    # the artist charts are disks already: repair adds nothing
    assert keyset(T.detokenize(T.tokenize(m.V, s), m.V, m.F), m.V) == keyset(s, m.V)


def test_round_trip_on_a_glTF_style_mesh_uses_welded_ids():
    m = cylinder_three_islands(16)
    # unweld: every face corner its own vertex, as glTF stores it
    V2, F2 = m.V[m.F].reshape(-1, 3), np.arange(3 * len(m.F)).reshape(-1, 3)
    s = uv_seams(Mesh(V2, F2, m.UV, m.FUV))
    out = T.detokenize(T.tokenize(V2, s), V2, F2, repair=False)
    assert keyset(out, V2) == keyset(s, V2)


def test_non_adjacent_endpoints_are_joined_by_the_shortest_edge_path():
    V, F = flat_grid(4)                                          # 5 x 5 vertices, spacing 0.25
    ids = weld(V)[0]
    a, b = ids[0], ids[2]                                        # (0,0) and (0.5,0): two edges apart
    body = T.quantize(T.normalize(V)[0][[0, 2]])[:, list(T.COORD_ORDER)].reshape(-1)
    out = T.detokenize(np.r_[T.SOS, body, T.EOS], V, F, repair=False)
    assert keyset(out, V) == keyset(np.array([[a, ids[1]], [ids[1], b]]), V)


def test_points_off_the_mesh_snap_to_the_nearest_vertex():
    V, F = flat_grid(4)
    ids = weld(V)[0]
    # (0.05, 0.02) and (0.27, -0.01): nearest (0, 0) and (0.25, 0), the ends of an edge
    # the tokens are cells of the mesh's own normalised cube
    Vn = (np.array([[0.05, 0.02, 0.0], [0.27, -0.01, 0.0]]) - T.normalize(V)[1]) / T.normalize(V)[2]
    q = T.quantize(Vn)[:, list(T.COORD_ORDER)].reshape(-1)
    out = T.detokenize(np.r_[T.SOS, q, T.EOS], V, F, repair=False)
    assert keyset(out, V) == keyset(np.array([[ids[0], ids[1]]]), V)


def test_malformed_sequences_never_raise():
    m = cylinder_three_islands(12)
    s = uv_seams(m)
    t = T.tokenize(m.V, s)
    good = T.detokenize(t, m.V, m.F, repair=False)
    body = t[1:-1]
    cases = {
        "no SOS/EOS": body,
        "stray specials": np.insert(t, [7, 8, 31], [T.PAD, T.SOS, T.PAD]),
        "garbage after EOS": np.r_[t, [5, 5, 5, 7000]],
        "out of range": np.insert(body, 12, [-3, 5000]),
        "padding": np.r_[t, [T.PAD] * 10],
    }
    for name, seq in cases.items():
        out = T.detokenize(seq, m.V, m.F, repair=False)
        assert keyset(out, m.V) == keyset(good, m.V), name
    # truncated mid-segment: the incomplete segment is dropped, the rest kept
    cut = T.detokenize(t[:-1][:1 + 6 * 5 + 4], m.V, m.F, repair=False)
    assert 0 < len(cut) <= len(good) and keyset(cut, m.V) <= keyset(good, m.V)
    for seq in ([], [T.SOS], [T.SOS, T.EOS], [T.EOS, 1, 2], [1.5, 2, 3, 4, 5, 6], [np.nan] * 12, "abc",
                np.full(60, 1023), np.random.default_rng(0).integers(-5, 1100, 600)):
        out = T.detokenize(seq, m.V, m.F)
        assert out.dtype == np.int64 and out.shape[1] == 2
        assert all(c.is_disk for c in split_charts(Mesh(m.V, m.F), out))


def test_round_trip_on_real_artist_meshes(data):
    from artuv_bench.evaluation.benchmarks import load_mesh

    # exact on these (no two used vertices share a 10-bit cell near a seam) ...
    for name in ("360_twist", "acorn", "bowling_pin", "capsule"):
        m = load_mesh(data / "artist" / "base-meshes" / f"{name}.glb")
        s = uv_seams(m)
        assert keyset(T.detokenize(T.tokenize(m.V, s), m.V, m.F, repair=False), m.V) == keyset(s, m.V), name
    # ... a superset where distinct vertices share cells: every edge between the two cells comes back
    m = load_mesh(data / "artist" / "base-meshes" / "9mm_bullet.glb")
    s = uv_seams(m)
    got = keyset(T.detokenize(T.tokenize(m.V, s), m.V, m.F, repair=False), m.V)
    assert keyset(s, m.V) < got
