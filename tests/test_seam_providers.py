"""Cut repair (every chart a disk), the seam-provider protocol, the VSA baseline and seam quality."""

import numpy as np
import pytest
import trimesh
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from artuv_bench.geometry.cutgraph import repair_cuts
from artuv_bench.geometry.islands import chart_topology
from artuv_bench.geometry.islands import edge_counts
from artuv_bench.geometry import weld
from artuv_bench.methods import MethodError
from artuv_bench.geometry.charts import cut, edge_keys, split_charts, uv_seams
from artuv_bench.geometry.mesh import Mesh
from artuv_bench.metrics.seam_quality import seam_quality
from artuv_bench.geometry.shapes import cube_six_islands, cylinder_three_islands, grid

NONE = np.zeros((0, 2), np.int64)


def charts(V, F, seams):
    return split_charts(Mesh(V, F), seams)


def all_disks(V, F, seams):
    return all(c.is_disk for c in charts(V, F, seams))


def keyset(seams, V):
    return set(edge_keys(seams, len(weld(V)[1])).tolist())


def open_annulus(n=12, rings=3):
    t = np.linspace(0, 2 * np.pi, n, endpoint=False)
    r = np.linspace(0.5, 1.0, rings + 1)
    V = np.array([[ri * np.cos(a), ri * np.sin(a), 0.0] for ri in r for a in t])
    F = []
    for k in range(rings):
        for i in range(n):
            a, b, c, d = k * n + i, k * n + (i + 1) % n, (k + 1) * n + (i + 1) % n, (k + 1) * n + i
            F += [[a, b, c], [a, c, d]]
    return V, np.array(F)


def open_tube(n=12):
    m = cylinder_three_islands(n)
    return m.V, m.F[:2 * n]


def torus():
    t = trimesh.creation.torus(1.0, 0.4, major_sections=16, minor_sections=8)
    return t.vertices, t.faces


# ---------------------------------------------------------------- cut repair

@pytest.mark.parametrize("name,mesh,loops", [
    ("sphere", lambda: (trimesh.creation.icosphere(2).vertices, trimesh.creation.icosphere(2).faces), 0),
    ("torus", torus, 0),
    ("annulus", open_annulus, 2),
    ("tube", open_tube, 2),
    ("closed cylinder", lambda: (cylinder_three_islands(12).V, cylinder_three_islands(12).F), 0),
])
def test_repair_makes_one_disk_of_a_seamless_surface(name, mesh, loops):
    V, F = mesh()
    Fc, vo, lab = cut(weld(V)[0][F], len(weld(V)[1]), NONE)
    assert chart_topology(Fc, len(vo), lab)["boundary_loops"].tolist() == [loops]
    s = repair_cuts(V, F, NONE)
    ch = charts(V, F, s)
    assert len(ch) == 1 and ch[0].is_disk, name
    assert len(s) >= 1


def test_sphere_cut_is_one_open_path():
    s = trimesh.creation.icosphere(2)
    seams = repair_cuts(s.vertices, s.faces, NONE)
    deg = np.bincount(seams.reshape(-1))
    assert len(seams) >= 2 and sorted(np.unique(deg[deg > 0]).tolist()) == [1, 2]
    assert (deg == 1).sum() == 2                                  # a simple path: two ends


def test_charts_that_are_disks_keep_their_seams():
    for m in (cylinder_three_islands(16), cube_six_islands()):
        s = uv_seams(m)
        assert keyset(repair_cuts(m.V, m.F, s), m.V) == keyset(s, m.V)
    P, F = grid(4)
    V = np.c_[P, np.zeros(len(P))]
    assert len(repair_cuts(V, F, NONE)) == 0                      # a flat square is a disk already


def test_only_the_non_disk_charts_get_new_seams():
    # a cube cut into its six faces, plus a separate seamless sphere
    c = cube_six_islands()
    s = trimesh.creation.icosphere(1)
    V = np.r_[c.V, s.vertices + 5]
    F = np.r_[c.F, s.faces + len(c.V)]
    seams = uv_seams(Mesh(V, F, np.r_[c.UV, np.zeros((len(s.vertices), 2))],
                          np.r_[c.FUV, s.faces + len(c.UV)]))
    out = repair_cuts(V, F, seams)
    new = keyset(out, V) - keyset(seams, V)
    W = weld(V)[1]
    assert new and all((W[[k // len(W), k % len(W)]] > 4).all() for k in new)   # all on the sphere
    assert all_disks(V, F, out)


def test_non_manifold_edges_and_moebius_strips_are_repaired():
    V = np.array([[0, 0, 0], [1, 0, 0], [0.5, 1, 0], [0.5, -1, 0], [0.5, 0, 1]], float)
    F = np.array([[0, 1, 2], [1, 0, 3], [0, 1, 4]])                 # three faces on one edge
    assert all_disks(V, F, repair_cuts(V, F, NONE))
    n, t = 12, np.linspace(0, 2 * np.pi, 12, endpoint=False)
    V = np.array([[(1 + s * np.cos(a / 2)) * np.cos(a), (1 + s * np.cos(a / 2)) * np.sin(a), s * np.sin(a / 2)]
                  for s in (-0.3, 0.3) for a in t])
    F = [[i, i + 1, n + i + 1] for i in range(n - 1)] + [[i, n + i + 1, n + i] for i in range(n - 1)]
    F += [[n - 1, n, 0], [n - 1, 0, 2 * n - 1]]                    # the half twist
    F = np.array(F)
    Fc, vo, lab = cut(weld(V)[0][F], len(weld(V)[1]), NONE)
    topo = chart_topology(Fc, len(vo), lab)
    assert (topo["boundary_loops"][0], topo["euler"][0]) == (1, 0)
    assert all_disks(V, F, repair_cuts(V, F, NONE))


def test_chart_topology_agrees_with_chart_is_disk():
    rng = np.random.default_rng(3)
    V, F = torus()
    E = edge_counts(weld(V)[0][F])[0]
    for _ in range(5):
        S = E[rng.random(len(E)) < 0.3]
        index, W = weld(V)
        Fc, vo, lab = cut(index[F], len(W), S)
        topo = chart_topology(Fc, len(vo), lab)
        ch = charts(V, F, S)
        assert topo["is_disk"].tolist() == [c.is_disk for c in ch]


SMALL = {"icosphere": trimesh.creation.icosphere(1), "torus": trimesh.creation.torus(1.0, 0.4, major_sections=10,
                                                                                        minor_sections=6)}


@settings(max_examples=30, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow])
@given(st.sampled_from(sorted(SMALL)), st.floats(0.0, 0.9), st.integers(0, 2 ** 31 - 1))
def test_cut_repair_always_yields_disks(name, p, seed):
    m = SMALL[name]
    V, F = m.vertices, m.faces
    E = edge_counts(weld(V)[0][F])[0]
    S = E[np.random.default_rng(seed).random(len(E)) < p]
    out = repair_cuts(V, F, S)
    assert keyset(S, V) <= keyset(out, V)
    assert all_disks(V, F, out)
    if all_disks(V, F, S):
        assert keyset(out, V) == keyset(S, V)


def test_cut_repair_on_real_meshes_with_random_partial_seams(data):
    rng = np.random.default_rng(7)
    for name in ("cow", "spot", "teapot"):
        tm = trimesh.load(data / "fam" / f"{name}.obj", process=False, force="mesh")
        V, F = np.asarray(tm.vertices), np.asarray(tm.faces)
        E = edge_counts(weld(V)[0][F])[0]
        for p in (0.0, 0.02):
            S = E[rng.random(len(E)) < p]
            assert all_disks(V, F, repair_cuts(V, F, S)), (name, p)


# ---------------------------------------------------------------- providers

def test_registry_and_protocol():
    from artuv_bench.evaluation.seam_providers import DEFAULT_FULL, PROVIDERS, SeamProvider, get_provider

    assert sorted(PROVIDERS) == ["artist", "blender-smart", "seamgpt", "vsa", "xatlas"] and DEFAULT_FULL in PROVIDERS
    assert {n for n, i in PROVIDERS.items() if i.repaired} == {"seamgpt", "vsa"}
    assert PROVIDERS["seamgpt"].loader == "artuv_bench.models.seamgpt.provider:SeamGPTProvider"
    for name in ("artist", "vsa", "xatlas"):
        p = get_provider(name)
        assert isinstance(p, SeamProvider) and p.info.name == name
    with pytest.raises(ValueError, match="unknown seam provider"):
        get_provider("no-such-provider")
    with pytest.raises(MethodError, match="provider_unavailable"):
        get_provider("artuv_bench.models.seamgpt.no_such_module:Provider")


def test_seamgpt_without_its_module_is_a_method_error(monkeypatch):
    """An install without the model code (its module gone) gives a failure reason, not a crash."""
    import dataclasses

    from artuv_bench.evaluation import seam_providers as seams
    from artuv_bench.evaluation.seam_providers import provide

    gone = dataclasses.replace(seams.PROVIDERS["seamgpt"], loader="artuv_bench.models.seamgpt.gone:SeamGPTProvider")
    monkeypatch.setitem(seams.PROVIDERS, "seamgpt", gone)
    with pytest.raises(MethodError, match="provider_unavailable"):
        provide("seamgpt", cylinder_three_islands(8))


def test_artist_provider_and_provide():
    from artuv_bench.evaluation.seam_providers import provide

    m = cylinder_three_islands(12)
    assert keyset(provide("artist", m), m.V) == keyset(uv_seams(m), m.V)
    with pytest.raises(MethodError, match="no_artist_uv"):
        provide("artist", Mesh(m.V, m.F))
    s = provide("xatlas", Mesh(m.V, m.F))
    assert s.dtype == np.int64 and s.shape[1] == 2 and len(s) > 0


def test_vsa_cuts_a_cube_into_its_sides():
    from artuv_bench.geometry.segmentation import label_seams, vsa_labels

    box = trimesh.creation.box()
    normals = np.round(box.face_normals).astype(int)
    side = np.unique(normals, axis=0, return_inverse=True)[1].reshape(-1)
    # below 45 degrees no two orthogonal sides fit one proxy: the six sides
    labels = vsa_labels(box.vertices, box.faces, angle_limit=40)
    assert len(np.unique(labels)) == 6 and len(np.unique(labels * 6 + side)) == 6
    s = label_seams(box.vertices, box.faces, labels)
    W = weld(box.vertices)[1]
    assert len(s) == 12 and np.all((np.abs(W[s[:, 0]] - W[s[:, 1]]) > 0).sum(axis=1) == 1)  # the 12 cube edges
    # at the default 66 degrees three sides around a corner fit (54.7 degrees): whole sides, fewer charts
    labels = vsa_labels(box.vertices, box.faces)
    assert len(np.unique(labels * 6 + side)) == 6 and 2 <= len(np.unique(labels)) < 6


@pytest.mark.parametrize("mesh", [lambda: trimesh.creation.icosphere(2), torus, lambda: trimesh.creation.annulus(
    0.5, 1.0, 0.5, sections=12)])
def test_vsa_provider_charts_are_disks(mesh):
    from artuv_bench.evaluation.seam_providers import provide

    m = mesh()
    V, F = (m.vertices, m.faces) if hasattr(m, "vertices") else m
    s = provide("vsa", Mesh(V, F))
    ch = charts(V, F, s)
    assert len(ch) > 1 and all(c.is_disk for c in ch)


# ---------------------------------------------------------------- seam quality

def row(n, j):
    """Edges of grid row ``j`` of an ``n x n`` grid, in the vertex ids of :func:`grid` (``j (n + 1) + i``)."""
    return np.array([[j * (n + 1) + i, j * (n + 1) + i + 1] for i in range(n)])


def flat(n):
    P, F = grid(n)
    V = np.c_[P, np.zeros(len(P))]
    # welded ids are lexicographic in (x, y, z); map grid ids to welded ids
    return V, F, weld(V)[0]


def test_seam_quality_on_a_grid_shifted_by_one_row():
    n = 5
    V, F, wid = flat(n)
    h, diag = 1 / n, np.sqrt(2)
    ref, pred = wid[row(n, 2)], wid[row(n, 3)]
    same = seam_quality(V, F, ref, ref)
    assert (same["precision"], same["recall"], same["f1"]) == (1.0, 1.0, 1.0)
    assert same["charts_pred"] == same["charts_ref"] == 2 and same["edges_ref"] == n
    near = seam_quality(V, F, pred, ref, tol=1.01 * h / diag)
    far = seam_quality(V, F, pred, ref, tol=0.99 * h / diag)
    assert (near["precision"], near["recall"], near["f1"]) == (1.0, 1.0, 1.0)
    assert (far["precision"], far["recall"], far["f1"]) == (0.0, 0.0, 0.0)
    # half of the reference predicted: precision 1, recall 1/2 (within a tolerance below one edge)
    part = seam_quality(V, F, ref[:2], ref[:4], tol=0.1 * h / diag)
    assert (part["precision"], part["recall"]) == (1.0, 0.5) and part["f1"] == pytest.approx(2 / 3)
    empty = seam_quality(V, F, NONE, ref)
    assert np.isnan(empty["precision"]) and empty["recall"] == 0.0 and np.isnan(empty["f1"])
    assert empty["charts_pred"] == 1


def test_seam_cache_key_changes_with_the_provider_version_and_options():
    from artuv_bench.evaluation.seam_providers import PROVIDERS, ProviderInfo, cache_key

    class Fake:
        def __init__(self, version):
            base = PROVIDERS["vsa"]
            self.info = ProviderInfo(base.name, version, base.reference, base.description, base.loader, base.repaired)

    sha = "ab" * 32
    a = cache_key(Fake("1"), sha)
    assert a == cache_key(Fake("1"), sha)                       # stable
    assert a != cache_key(Fake("2"), sha)                       # a new version (or new weights) recomputes
    assert a != cache_key(Fake("1"), sha, {"angle_limit": 50})  # so does another option
    assert a != cache_key(Fake("1"), "cd" * 32)                 # and another mesh


def test_worker_seam_cache_recomputes_when_the_provider_changes(tmp_path, monkeypatch):
    from artuv_bench.evaluation import seam_providers as S
    from artuv_bench.evaluation import worker
    from artuv_bench.geometry.shapes import cube_six_islands

    mesh = cube_six_islands()
    mesh_file = tmp_path / "m.bin"
    mesh_file.write_bytes(b"the mesh file")
    task = {"seam_cache": str(tmp_path / "cache"), "mesh_path": str(mesh_file)}
    calls = []
    real = S.seams_of
    monkeypatch.setattr(S, "seams_of", lambda p, m: calls.append(p.info.version) or real(p, m))
    worker._cached_seams(task, "artist", mesh)
    worker._cached_seams(task, "artist", mesh)
    assert calls == ["1"]                                        # the second call read the cache
    monkeypatch.setitem(S.PROVIDERS, "artist", S.ProviderInfo(**{**S.PROVIDERS["artist"].as_dict(), "version": "2"}))
    monkeypatch.setattr(S.Artist, "__init__", lambda self: setattr(self, "info", S.PROVIDERS["artist"]))
    worker._cached_seams(task, "artist", mesh)
    assert calls == ["1", "2"]                                   # a new provider version recomputed
    assert len(list((tmp_path / "cache" / "artist").glob("*.npz"))) == 2
