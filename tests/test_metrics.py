"""Metrics on tiny meshes built in code, against hand-computed answers and libigl."""
import math
import subprocess
import sys

import numpy as np
import pytest

from artuv_bench.geometry.islands import face_island_labels
from artuv_bench.geometry import weld
from artuv_bench.geometry.mesh import Mesh
from artuv_bench.metrics import METRICS, MetricInfo, compute_metrics
from artuv_bench.metrics import distortion as D
from artuv_bench.metrics.jacobian import face_jacobians, mesh_jacobians, singular_values
from artuv_bench.metrics.neatness import chart_rectangles
from artuv_bench.metrics.utilization import clipped_areas, utilization
from artuv_bench.metrics.seams import halfedge_keys, island_labels
from artuv_bench.geometry.shapes import all_shapes, cube_six_islands, cylinder_three_islands, grid

PHI = (1 + math.sqrt(5)) / 2


def rotation(seed: int = 0) -> np.ndarray:
    q, _ = np.linalg.qr(np.random.default_rng(seed).normal(size=(3, 3)))
    return q * np.sign(np.linalg.det(q))


def flat(P: np.ndarray, F: np.ndarray, UV: np.ndarray, *, R=None, t=(0.0, 0.0, 0.0), FUV=None) -> Mesh:
    """A flat sheet ``P (n, 2)`` placed in 3D by ``R``, ``t``, with UVs ``UV``."""
    V = np.c_[P, np.zeros(len(P))]
    if R is not None:
        V = V @ R.T
    return Mesh(V + np.asarray(t), F, UV, FUV)


def metrics(mesh: Mesh, **kw) -> dict:
    return compute_metrics(mesh, **kw)


# ---------------------------------------------------------------- registry


def test_registry_declares_every_metric_and_compute_returns_them_all():
    assert all(isinstance(m, MetricInfo) and m.name == k for k, m in METRICS.items())
    assert {m.family for m in METRICS.values()} == {"distortion", "overlap", "packing", "seams", "neatness"}
    for name in ("distortion", "conformal", "mips", "symmetric_dirichlet", "flipped_pct", "overlap_pct",
                 "fragments", "seam_length"):
        assert METRICS[name].higher_is_better is False
    for name in ("utilization", "angular_partuv", "boundary_axis_alignment", "rectangularity"):
        assert METRICS[name].higher_is_better is True
    out = metrics(cube_six_islands())
    assert list(out) == list(METRICS) and all(isinstance(v, float) for v in out.values())
    assert list(compute_metrics(cube_six_islands(), names=["fragments", "mips"])) == ["fragments", "mips"]
    with pytest.raises(KeyError):
        compute_metrics(cube_six_islands(), names=["no_such_metric"])


def test_importing_the_package_is_cheap():
    code = ("import sys, artuv_bench.metrics; "
            "print(sorted(m for m in ('shapely', 'scipy', 'trimesh', 'igl') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


def test_undefined_is_nan_not_an_error():
    no_uv = Mesh(np.eye(3), [[0, 1, 2]])
    assert all(math.isnan(v) for v in metrics(no_uv).values())
    # every face degenerate in 3D (collinear): no valid face
    V = np.array([[0, 0, 0], [1, 0, 0], [2, 0, 0]], float)
    out = metrics(Mesh(V, [[0, 1, 2]], np.array([[0, 0], [1, 0], [0, 1]], float)))
    for name in ("distortion", "conformal", "mips", "symmetric_dirichlet", "stretch_l2", "flipped_pct"):
        assert math.isnan(out[name]), name


# ---------------------------------------------------------------- Jacobians


def test_jacobian_singular_values_match_svd_of_an_explicit_jacobian():
    rng = np.random.default_rng(1)
    X = rng.normal(size=(200, 3, 3))
    U = rng.normal(size=(200, 3, 2))
    J, valid = face_jacobians(X, U)
    assert valid.all()
    # independent construction: the 2x3 map [u2-u1, u3-u1] . pinv([x2-x1, x3-x1]) on the triangle's plane
    E = np.stack([X[:, 1] - X[:, 0], X[:, 2] - X[:, 0]], axis=2)      # (m, 3, 2)
    Du = np.stack([U[:, 1] - U[:, 0], U[:, 2] - U[:, 0]], axis=2)     # (m, 2, 2)
    J3 = Du @ np.linalg.pinv(E)                                         # (m, 2, 3)
    s_ref = np.linalg.svd(J3, compute_uv=False)
    s1, s2, det = singular_values(J)
    np.testing.assert_allclose(s1, s_ref[:, 0], rtol=1e-9)
    np.testing.assert_allclose(s2, s_ref[:, 1], rtol=1e-7, atol=1e-12)
    np.testing.assert_allclose(np.linalg.svd(J, compute_uv=False), s_ref, rtol=1e-7, atol=1e-12)
    # det J has the sign of the UV triangle's signed area (the local frame has det > 0)
    signed_uv = Du[:, 0, 0] * Du[:, 1, 1] - Du[:, 0, 1] * Du[:, 1, 0]
    assert (np.sign(det) == np.sign(signed_uv)).all()
    # and |det J| = A_uv / A_3d
    a3 = 0.5 * np.linalg.norm(np.cross(E[..., 0], E[..., 1]), axis=1)
    np.testing.assert_allclose(np.abs(det), 0.5 * np.abs(signed_uv) / a3, rtol=1e-9)


def test_jacobian_valid_mask_flags_degenerate_and_non_finite_faces():
    X = np.array([[[0, 0, 0], [1, 0, 0], [0, 1, 0]],
                  [[0, 0, 0], [1, 0, 0], [2, 0, 0]],       # collinear
                  [[0, 0, 0], [0, 0, 0], [0, 0, 0]],       # a point
                  [[0, 0, 0], [1, 0, 0], [0, 1, 0]]], float)
    U = np.array([[[0, 0], [1, 0], [0, 1]]] * 4, float)
    U[3, 1, 0] = np.nan
    J, valid = face_jacobians(X, U)
    assert valid.tolist() == [True, False, False, False]
    assert np.isnan(J[~valid]).all() and np.allclose(J[0], np.eye(2))


def test_cross_check_with_libigl_gradients():
    igl = pytest.importorskip("igl")
    P, F = grid(6)
    rng = np.random.default_rng(2)
    V = np.c_[P, 0.3 * np.sin(4 * P[:, 0]) * np.cos(3 * P[:, 1])]
    UV = P * [1.7, 0.6] + 0.02 * rng.normal(size=P.shape)  # one chart, anisotropic and noisy
    mesh = Mesh(V, F, UV)
    m = len(F)
    G = igl.grad(V, F)
    grad_u = (G @ UV[:, 0]).reshape(3, m).T
    grad_v = (G @ UV[:, 1]).reshape(3, m).T
    Jfull = np.stack([grad_u, grad_v], axis=1)  # (m, 2, 3): the 3D->UV differential per face
    s_igl = np.linalg.svd(Jfull, compute_uv=False)
    J, valid = mesh_jacobians(mesh)
    s1, s2, _ = singular_values(J)
    np.testing.assert_allclose(s1, s_igl[:, 0], rtol=1e-9)
    np.testing.assert_allclose(s2, s_igl[:, 1], rtol=1e-9)
    w = igl.doublearea(V, F) / 2
    a, b = s_igl[:, 0], s_igl[:, 1]
    r = (w * a * b).sum() / w.sum()
    out = metrics(mesh)
    assert out["mips"] == pytest.approx(((a / b + b / a) * w).sum() / w.sum(), rel=1e-12)
    a2, b2 = a * a / r, b * b / r
    assert out["symmetric_dirichlet"] == pytest.approx(((a2 + 1 / a2 + b2 + 1 / b2) * w).sum() / w.sum(), rel=1e-12)
    assert out["conformal"] == pytest.approx(((a / b) * w).sum() / w.sum(), rel=1e-12)
    assert out["distortion"] == pytest.approx(1024 * (np.abs(a - b) * w).sum() / w.sum(), rel=1e-12)
    # PartUV's angle: between the gradients of u and v, as in J^-1's columns dP/du, dP/dv
    cos = np.abs((grad_u * grad_v).sum(1)) / (np.linalg.norm(grad_u, axis=1) * np.linalg.norm(grad_v, axis=1))
    assert out["angular_partuv"] == pytest.approx(1 - (cos * w).sum() / w.sum(), rel=1e-12)
    assert out["mips"] > 2.1 and out["angular_partuv"] < 1  # the case is not trivial


def test_angular_matches_the_inverse_jacobian_columns():
    rng = np.random.default_rng(3)
    J = rng.normal(size=(50, 2, 2))
    Jinv = np.linalg.inv(J)
    du, dv = Jinv[:, :, 0], Jinv[:, :, 1]
    cos = np.abs((du * dv).sum(1)) / (np.linalg.norm(du, axis=1) * np.linalg.norm(dv, axis=1))
    w = rng.uniform(0.5, 2, 50)
    assert D.angular_partuv(J, w, np.ones(50, bool)) == pytest.approx(1 - (cos * w).sum() / w.sum(), rel=1e-12)


# ---------------------------------------------------------------- distortion on analytic maps


def test_isometry_has_no_distortion():
    P, F = grid(4)
    mesh = flat(P, F, P.copy(), R=rotation(4), t=(3.0, -2.0, 7.0))
    s1, s2, det = singular_values(mesh_jacobians(mesh)[0])
    np.testing.assert_allclose(np.c_[s1, s2, det], 1.0, atol=1e-12)
    out = metrics(mesh)
    assert out["distortion"] == pytest.approx(0, abs=1e-9)
    assert out["distortion_scale_free"] == pytest.approx(0, abs=1e-12)
    expected = dict(conformal=1, mips=2, symmetric_dirichlet=4, area_distortion_log=0, area_distortion_partuv=1,
                    stretch_l2=1, stretch_linf=1, angular_partuv=1, flipped_pct=0, flipped_pct_raw=0,
                    overlap_pct=0, overlap_pct_within=0, utilization=100, fragments=1, seam_length=0,
                    degenerate_uv_pct=0, rectangularity=1, boundary_axis_alignment=1)
    for name, value in expected.items():
        assert out[name] == pytest.approx(value, abs=1e-9), name


def test_uniform_scale_is_conformal_and_scale_free_metrics_ignore_it():
    P, F = grid(3)
    k = 3.0
    mesh = flat(P, F, k * P, R=rotation(5))
    s1, s2, _ = singular_values(mesh_jacobians(mesh)[0])
    np.testing.assert_allclose(s1, k, rtol=1e-12)
    np.testing.assert_allclose(s2, k, rtol=1e-12)
    np.testing.assert_allclose(s1 * s2, k * k, rtol=1e-12)  # area ratio
    out = metrics(mesh)
    assert out["distortion"] == pytest.approx(0, abs=1e-9)
    for name, value in dict(conformal=1, mips=2, symmetric_dirichlet=4, area_distortion_log=0,
                            area_distortion_partuv=1, stretch_l2=1, stretch_linf=1).items():
        assert out[name] == pytest.approx(value, abs=1e-12), name


def test_anisotropic_scale_two_by_one():
    P, F = grid(3)
    mesh = flat(P, F, P * [2.0, 1.0], R=rotation(6), t=(1.0, 2.0, 3.0))
    s1, s2, _ = singular_values(mesh_jacobians(mesh)[0])
    np.testing.assert_allclose(np.c_[s1, s2], [[2.0, 1.0]] * len(F), rtol=1e-12)
    out = metrics(mesh, texels=1)
    assert out["distortion"] == pytest.approx(1.0)
    assert out["conformal"] == pytest.approx(2.0)
    assert out["mips"] == pytest.approx(2.5)
    # global scale 1/sqrt(2): sigma = sqrt(2), 1/sqrt(2) -> 2 + 1/2 + 1/2 + 2
    assert out["symmetric_dirichlet"] == pytest.approx(5.0)
    assert out["distortion_scale_free"] == pytest.approx(1 / math.sqrt(2))
    assert out["area_distortion_log"] == pytest.approx(0, abs=1e-12)
    assert out["area_distortion_partuv"] == pytest.approx(1.0)
    # texture->surface: Gamma = 1, gamma = 1/2; L2 = sqrt((1 + 1/4)/2), times sqrt(2)
    assert out["stretch_l2"] == pytest.approx(math.sqrt(1.25))
    assert out["stretch_linf"] == pytest.approx(math.sqrt(2))
    assert out["angular_partuv"] == pytest.approx(1.0)


def test_paper_distortion_scales_with_texels_and_inverse_mesh_size():
    P, F = grid(3)
    base = metrics(flat(P, F, P * [2.0, 1.0]), texels=1)["distortion"]
    assert base == pytest.approx(1.0)
    assert metrics(flat(P, F, P * [2.0, 1.0]))["distortion"] == pytest.approx(1024.0)
    assert metrics(flat(P, F, P * [2.0, 1.0]), texels=256)["distortion"] == pytest.approx(256.0)
    big = flat(2 * P, F, P * [2.0, 1.0])  # the mesh twice as large, the same UV
    assert metrics(big, texels=1)["distortion"] == pytest.approx(0.5)
    assert metrics(big)["distortion_scale_free"] == pytest.approx(1 / math.sqrt(2))


def test_shear():
    # UV = (2x + y, y): J = [[2, 1], [0, 1]], J^T J has eigenvalues 3 +- sqrt(5), det 2
    P, F = grid(2)
    mesh = flat(P, F, np.c_[2 * P[:, 0] + P[:, 1], P[:, 1]], R=rotation(7))
    s1, s2, det = singular_values(mesh_jacobians(mesh)[0])
    np.testing.assert_allclose(s1, math.sqrt(3 + math.sqrt(5)), rtol=1e-12)
    np.testing.assert_allclose(s2, math.sqrt(3 - math.sqrt(5)), rtol=1e-12)
    np.testing.assert_allclose(det, 2.0, rtol=1e-12)
    out = metrics(mesh, texels=1)
    assert out["distortion"] == pytest.approx(math.sqrt(2))           # (s1 - s2)^2 = 6 - 2*2
    assert out["conformal"] == pytest.approx(PHI ** 2)                # s1/s2 = s1^2/det = (3 + sqrt5)/2
    assert out["mips"] == pytest.approx(3.0)                          # phi^2 + phi^-2
    assert out["symmetric_dirichlet"] == pytest.approx(6.0)           # s^2/2 = phi^2, phi^-2
    assert out["angular_partuv"] == pytest.approx(1 - 1 / math.sqrt(5))  # grad u (2,1), grad v (0,1)
    assert out["stretch_l2"] == pytest.approx(math.sqrt(1.5))
    assert out["stretch_linf"] == pytest.approx(PHI)


def _two_triangle_square(apex) -> Mesh:
    """The unit square as two triangles, one chart; the UV of corner (0, 1) moved to ``apex``."""
    P = np.array([[0, 0], [1, 0], [1, 1], [0, 1]], float)
    UV = P.copy()
    UV[3] = apex
    return flat(P, np.array([[0, 1, 2], [0, 2, 3]]), UV)


def test_area_distortion_global_and_per_chart():
    # face 1: 3D area 1/2, UV (0,0),(1,1),(-1,2): area 3/2, ratio 3; face 0 ratio 1; chart ratio 2
    out = metrics(_two_triangle_square([-1, 2]))
    assert out["area_distortion_log"] == pytest.approx((math.log(2) + math.log(1.5)) / 2)
    assert out["area_distortion_partuv"] == pytest.approx((2 + 1.5) / 2)
    # the same two faces as two islands with UV scales 1 and 2: per-chart ratios are 1
    P = np.array([[0, 0], [1, 0], [0, 1]], float)
    V = np.r_[np.c_[P, np.zeros(3)], np.c_[P + [5, 0], np.zeros(3)]]
    UV = np.r_[P, 2 * P + [3, 0]]
    out = metrics(Mesh(V, [[0, 1, 2], [3, 4, 5]], UV))
    assert out["fragments"] == 2
    assert out["area_distortion_partuv"] == pytest.approx(1.0)
    assert out["area_distortion_log"] == pytest.approx(math.log(2))  # |log(1/2.5)| + |log(4/2.5)| = log 4


def test_partuv_area_distortion_is_clipped_at_ten():
    # apex (-20, 21): face 1 ratio 41, chart ratio 21: r = 1/21 (clipped to 10) and 41/21
    out = metrics(_two_triangle_square([-20, 21]))
    assert out["area_distortion_partuv"] == pytest.approx((10 + 41 / 21) / 2)


def test_uv_degenerate_faces_are_skipped_by_divergent_energies_and_reported():
    P, F = grid(2)
    FUV = F.copy()
    UV = np.r_[P, [[0.0, 0.0]]]
    FUV[0] = len(P)  # face 0's UV collapsed to one point (its own UV vertex, so islands stay simple)
    out = metrics(flat(P, F, UV, FUV=FUV))
    assert out["degenerate_uv_pct"] == pytest.approx(100 / len(F))
    for name, value in dict(conformal=1, mips=2, stretch_l2=1, stretch_linf=1, area_distortion_log=0).items():
        assert out[name] == pytest.approx(value, abs=1e-12), name
    # bounded measures give the collapsed face its limit: PartUV clip 10, |cos| = 1, |s1 - s2| = 0
    assert out["area_distortion_partuv"] == pytest.approx((10 + 7) / 8)
    assert out["angular_partuv"] == pytest.approx(7 / 8)
    assert out["distortion"] == pytest.approx(0, abs=1e-9)
    assert out["flipped_pct"] == 0 and out["flipped_pct_raw"] == 0


def test_degenerate_3d_faces_do_not_change_the_result():
    P, F = grid(3)
    mesh = flat(P, F, P * [2.0, 1.0], R=rotation(8))
    bad = Mesh(np.r_[mesh.V, [[0, 0, 0], [1, 0, 0], [2, 0, 0]]], np.r_[mesh.F, [[16, 17, 18]]],
               np.r_[mesh.UV, [[0, 0], [5, 0], [0, 5]]])
    a, b = metrics(mesh), metrics(bad)
    for name in ("distortion", "conformal", "mips", "symmetric_dirichlet", "stretch_l2", "angular_partuv",
                 "area_distortion_partuv", "flipped_pct"):
        assert b[name] == pytest.approx(a[name], rel=1e-12), name


# ---------------------------------------------------------------- flips and overlap


def _fan(c_uv) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The unit square as a fan of 4 counter-clockwise triangles around its centre; centre UV ``c_uv``."""
    P = np.array([[0, 0], [1, 0], [1, 1], [0, 1], [0.5, 0.5]], float)
    F = np.array([[0, 1, 4], [1, 2, 4], [2, 3, 4], [3, 0, 4]])
    UV = P.copy()
    UV[4] = c_uv
    return P, F, UV


def _fan_and_mirrored_fan() -> Mesh:
    # fan 1: centre pushed to (1.5, 0.5): face (1,2,c) is clockwise, the three others overlap it
    P, F, UV = _fan([1.5, 0.5])
    # fan 2: a separate sheet in 3D, its UV the plain fan mirrored in u (every face clockwise), at u in [-3, -2]
    P2, _, UV2 = _fan([0.5, 0.5])
    V = np.r_[np.c_[P, np.zeros(5)], np.c_[P2 + [5, 0], np.zeros(5)]]
    return Mesh(V, np.r_[F, F + 5], np.r_[UV, UV2 * [-1, 1] - [2, 0]])


def test_flipped_faces_relative_to_chart_and_raw():
    mesh = _fan_and_mirrored_fan()
    out = metrics(mesh)
    assert out["fragments"] == 2
    assert out["flipped_pct"] == pytest.approx(100 * 1 / 8)       # the one face turned over in fan 1
    assert out["flipped_pct_raw"] == pytest.approx(100 * 5 / 8)   # ... plus the 4 faces of the mirrored chart
    igl = pytest.importorskip("igl")
    assert len(igl.flipped_triangles(mesh.UV, mesh.FUV)) == 5


def test_overlap_inside_a_folded_chart():
    # the flipped face (1,0),(1,1),(1.5,.5) (area 1/4) is covered by its three neighbours, 1/12 each;
    # total UV area 1/4 + 1/4 + 1/4 + 3/4 (fan 1) + 1 (fan 2)
    # used (united) area: 2.5 - the 1/4 counted twice; covered twice: the flipped face, 1/4
    out = metrics(_fan_and_mirrored_fan())
    assert out["overlap_pct"] == pytest.approx(100 * 0.25 / 2.25)
    assert out["overlap_stacked_pct"] == pytest.approx(100 * 0.25 / 2.5)
    assert out["overlap_pct_within"] == pytest.approx(100 * 0.25 / 2.5)
    assert out["utilization"] == pytest.approx(100.0)  # fan 1 covers the unit square; fan 2 is outside


def test_overlap_between_two_islands():
    # right triangles (0,0),(2,0),(0,2) and (1,0),(3,0),(1,2) overlap in (1,0),(2,0),(1,1): area 0.5
    P = np.array([[0, 0], [2, 0], [0, 2]], float)
    V = np.r_[np.c_[P, np.zeros(3)], np.c_[P, np.ones(3)]]
    mesh = Mesh(V, [[0, 1, 2], [3, 4, 5]], np.r_[P, P + [1, 0]])
    out = metrics(mesh)
    assert out["fragments"] == 2
    assert out["overlap_pct"] == pytest.approx(100 * 0.5 / 3.5)        # of the used area, 4 - 0.5
    assert out["overlap_stacked_pct"] == pytest.approx(100 * 0.5 / 4)
    assert out["overlap_pct_within"] == 0
    assert out["flipped_pct"] == 0


def test_overlap_share_is_bounded_and_the_stacking_ratio_counts_each_pair_of_layers():
    # k identical triangles of area 1/2: the whole used area is covered twice or more (100%);
    # the stacking ratio counts k(k-1)/2 pairs of area 1/2 over a total of k/2
    P = np.array([[0, 0], [1, 0], [0, 1]], float)
    for k, stacked in ((3, 100.0), (10, 450.0)):
        V = np.concatenate([np.c_[P, np.full(3, z)] for z in range(k)])
        out = metrics(Mesh(V, np.arange(3 * k).reshape(k, 3), np.tile(P, (k, 1))))
        assert out["overlap_pct"] == pytest.approx(100.0)
        assert out["overlap_stacked_pct"] == pytest.approx(stacked)
        assert out["utilization"] == pytest.approx(50.0)  # the union counts once


# ---------------------------------------------------------------- packing


def _squares(*boxes) -> tuple[np.ndarray, np.ndarray]:
    UV, F = [], []
    for x0, y0, x1, y1 in boxes:
        b = len(UV)
        UV += [[x0, y0], [x1, y0], [x1, y1], [x0, y1]]
        F += [[b, b + 1, b + 2], [b, b + 2, b + 3]]
    return np.array(UV, float), np.array(F)


def test_utilization_of_known_packings():
    UV, F = _squares((0, 0, 0.5, 0.5), (0.5, 0.5, 1, 1))
    assert utilization(UV, F) == pytest.approx(50.0)
    UV, F = _squares((0, 0, 0.5, 0.5), (0, 0, 0.5, 0.5), (0, 0, 0.5, 0.5))  # three layers count once
    assert utilization(UV, F) == pytest.approx(25.0)
    UV, F = _squares((0.75, 0, 1.25, 0.5), (2, 2, 3, 3))                      # half outside, all outside
    assert utilization(UV, F) == pytest.approx(12.5)
    # a triangle half outside: only the part with u <= 1 counts, 0.375 of its 0.5
    UV = np.array([[0.5, 0], [1.5, 0], [0.5, 1]], float)
    assert clipped_areas(UV, np.array([[0, 1, 2]])) == pytest.approx([0.375])
    assert utilization(UV, np.array([[0, 1, 2]])) == pytest.approx(37.5)


def test_utilization_of_a_mesh_matches_rasterised_coverage():
    from artuv_bench.geometry.render import coverage

    rng = np.random.default_rng(9)
    centre = rng.uniform(-0.1, 1.1, size=(60, 1, 2))
    UV = (centre + rng.normal(scale=0.12, size=(60, 3, 2))).reshape(-1, 2)
    F = np.arange(180).reshape(60, 3)
    value = utilization(UV, F)
    res = 2048
    cov = coverage(UV[F] * res, res)
    raster = 100 * (cov > 0).mean()
    assert 20 < value < 95  # overlapping, partly outside: a real test of the union and the clipping
    assert value == pytest.approx(raster, abs=0.3)


# ---------------------------------------------------------------- seams and fragments


def test_cube_seams_and_fragments():
    out = metrics(cube_six_islands())
    assert out["fragments"] == 6
    assert out["seam_length"] == pytest.approx(12 / math.sqrt(6 / math.pi))


def test_cylinder_seams():
    n, h = 12, 2.0
    out = metrics(cylinder_three_islands(n, h))
    chord = 2 * math.sin(math.pi / n)
    area = n * chord * h + 2 * n * 0.5 * math.sin(2 * math.pi / n)
    assert out["fragments"] == 3
    assert out["seam_length"] == pytest.approx((h + 2 * n * chord) / math.sqrt(area / math.pi))


def test_a_cut_sheet_has_one_seam_and_mesh_boundaries_are_not_seams():
    P, F = grid(4)
    assert metrics(flat(P, F, P))["seam_length"] == 0
    right = P[F].mean(axis=1)[:, 0] > 0.5
    FUV = np.where(right[:, None], F + len(P), F)
    mesh = flat(P, F, np.r_[P, P + [1.5, 0]], FUV=FUV)
    out = metrics(mesh)
    assert out["fragments"] == 2
    assert out["seam_length"] == pytest.approx(1 / math.sqrt(1 / math.pi))


def test_island_labels_agree_with_face_island_labels():
    P, F = grid(4)
    right = P[F].mean(axis=1)[:, 0] > 0.5
    cut = flat(P, F, np.r_[P, P + [1.5, 0]], FUV=np.where(right[:, None], F + len(P), F))
    for mesh in all_shapes() + [cut, _fan_and_mirrored_fan()]:
        pos_id = weld(mesh.V)[0][mesh.F]
        expected = face_island_labels(pos_id, mesh.corner_uv)
        assert (island_labels(halfedge_keys(pos_id, mesh.corner_uv)[1]) == expected).all(), mesh.name


# ---------------------------------------------------------------- neatness proxies


def test_rectangularity_of_square_and_triangle():
    P, F = grid(3)
    assert metrics(flat(P, F, P @ np.array([[0.8, 0.6], [-0.6, 0.8]])))["rectangularity"] == pytest.approx(1.0)
    tri = Mesh(np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], float), [[0, 1, 2]], np.array([[0, 0], [1, 0], [0, 1]], float))
    assert metrics(tri)["rectangularity"] == pytest.approx(0.5)
    assert metrics(cube_six_islands())["rectangularity"] == pytest.approx(1.0)


def _house(angle: float) -> Mesh:
    """A pentagon (0,0),(2,0),(2,1),(1,2),(0,1): area 3, minimum rectangle 2 x 2 (axis-aligned)."""
    P = np.array([[0, 0], [2, 0], [2, 1], [1, 2], [0, 1]], float)
    c, s = math.cos(angle), math.sin(angle)
    return flat(P, np.array([[0, 1, 2], [0, 2, 3], [0, 3, 4]]), P @ np.array([[c, s], [-s, c]]))


@pytest.mark.parametrize("angle", [0.0, 0.3, 1.0, -2.0])
def test_neatness_of_a_rotated_house(angle):
    out = metrics(_house(angle))
    assert out["rectangularity"] == pytest.approx(3 / 4)
    # boundary 2 + 1 + sqrt2 + sqrt2 + 1; the two roof edges (45 deg) are not aligned
    assert out["boundary_axis_alignment"] == pytest.approx(4 / (4 + 2 * math.sqrt(2)))


def test_axis_alignment_of_rotated_square_and_cube():
    P, F = grid(4)
    c, s = math.cos(0.5), math.sin(0.5)
    out = metrics(flat(P, F, P @ np.array([[c, s], [-s, c]])))
    assert out["boundary_axis_alignment"] == pytest.approx(1.0)
    # against the axes as returned, the square turned by 0.5 rad (28.6 deg) has no aligned edge
    assert out["boundary_axis_alignment_uv"] == pytest.approx(0.0)
    assert metrics(flat(P, F, P))["boundary_axis_alignment_uv"] == pytest.approx(1.0)
    assert metrics(cube_six_islands())["boundary_axis_alignment"] == pytest.approx(1.0)
    # an obtuse triangle: its minimum rectangle (area 2A) lies along its longest side only; that side aligns
    c, s = math.cos(0.7), math.sin(0.7)
    T = np.array([[0, 0], [1, 0], [0.3, 0.2]]) @ np.array([[c, s], [-s, c]])
    tri = Mesh(np.c_[T, np.zeros(3)], [[0, 1, 2]], T)
    out = metrics(tri)
    assert out["rectangularity"] == pytest.approx(0.5)
    assert out["boundary_axis_alignment"] == pytest.approx(1 / (1 + math.hypot(0.3, 0.2) + math.hypot(0.7, 0.2)))


def test_chart_rectangles_are_minimum_area():
    rng = np.random.default_rng(10)
    pts = rng.normal(size=(30, 2)) * [3, 1]
    corner = pts[np.arange(30).reshape(10, 3)]
    angle, rect, _ = chart_rectangles(corner, np.zeros(10, dtype=np.int64))
    from scipy.spatial import ConvexHull

    hull = pts[ConvexHull(pts).vertices]
    edge = np.roll(hull, -1, axis=0) - hull
    th = np.mod(np.arctan2(edge[:, 1], edge[:, 0]), np.pi / 2)  # the optimum has a side on a hull edge
    d = np.c_[np.cos(th), np.sin(th)]
    n = np.c_[-np.sin(th), np.cos(th)]
    areas = np.ptp(pts @ d.T, axis=0) * np.ptp(pts @ n.T, axis=0)
    assert rect[0] == pytest.approx(areas.min(), rel=1e-12)
    best = th[areas.argmin()]
    assert min(abs(angle[0] - best) % (np.pi / 2), np.pi / 2 - abs(angle[0] - best) % (np.pi / 2)) < 1e-9


def test_given_islands_are_used():
    # labelling the two squares of the cut sheet as one island changes fragments and PartUV's chart ratio
    P, F = grid(2)
    right = P[F].mean(axis=1)[:, 0] > 0.5
    mesh = flat(P, F, np.r_[P, 2 * P + [1.5, 0]], FUV=np.where(right[:, None], F + len(P), F))
    own = metrics(mesh)
    one = metrics(mesh, islands=np.zeros(len(F), dtype=np.int64))
    assert own["fragments"] == 2 and one["fragments"] == 1
    assert own["area_distortion_partuv"] == pytest.approx(1.0)
    assert one["area_distortion_partuv"] == pytest.approx((4 / 2.5 + 2.5) / 2)  # ratios 4 and 1 vs 2.5


def test_non_finite_uvs_leave_the_face_out():
    P, F = grid(3)
    UV = P * [2.0, 1.0]
    clean = metrics(flat(P, F, UV))
    UV = np.r_[UV, [[np.nan, 0.0]]]
    FUV = F.copy()
    FUV[0, 0] = len(P)  # one corner of face 0 has a NaN UV
    out = metrics(flat(P, F, UV, FUV=FUV))
    for name in ("distortion", "conformal", "mips", "symmetric_dirichlet", "stretch_l2", "angular_partuv"):
        assert out[name] == pytest.approx(clean[name], rel=1e-12), name
    assert out["flipped_pct"] == 0 and out["overlap_pct"] == 0
    assert not any(math.isnan(v) for v in out.values())


def test_a_subset_of_metrics_equals_the_full_run():
    mesh = cylinder_three_islands()
    full = metrics(mesh)
    part = compute_metrics(mesh, names=["seam_length", "mips", "rectangularity"])
    assert part == {k: full[k] for k in part}


def test_one_metric_registry_and_no_name_twice():
    from artuv_bench.metrics import ALL_METRICS, METRICS, RUN_METRICS, _union
    assert set(ALL_METRICS) == set(METRICS) | set(RUN_METRICS) and not set(METRICS) & set(RUN_METRICS)
    with pytest.raises(ValueError, match="registered twice"):
        _union(METRICS, {"distortion": METRICS["distortion"]})


def test_a_union_geos_cannot_form_exactly_is_formed_again_on_a_fine_grid(monkeypatch):
    """GEOS raises a TopologyException on some near-degenerate stacks of charts (PartUV's unpacked
    teapot did); the overlap share is then computed with snap rounding instead of failing the mesh."""
    import shapely
    from shapely.errors import GEOSException

    from artuv_bench.metrics import overlap_metrics as O

    UV = np.array([[0, 0], [1, 0], [0, 1], [0.5, 0], [1.5, 0], [0.5, 1]], float)
    F = np.array([[0, 1, 2], [3, 4, 5]])
    exact = O.overlap_pct(UV, F)
    real = shapely.union_all
    calls = []

    def fragile(geoms, grid_size=None, **kw):
        calls.append(grid_size)
        if grid_size is None:
            raise GEOSException("TopologyException: Ring edge missing")
        return real(geoms, grid_size=grid_size, **kw)

    monkeypatch.setattr(shapely, "union_all", fragile)
    assert O.overlap_pct(UV, F) == pytest.approx(exact, rel=1e-6)
    assert exact == pytest.approx(100 * 0.125 / 0.875)    # overlap 1/8 of the union 7/8
    assert calls and all(c == pytest.approx(1.5 * O.UNION_GRID_REL) for c in calls if c is not None)


# ---------------------------------------------------------------- shared intermediates: the same bits


def _layouts() -> list[Mesh]:
    """Shapes with their UVs, and the same shapes with overlapping, mirrored, stacked, -0.0 and
    non-finite UVs (a UV row no face uses is NaN too)."""
    rng = np.random.default_rng(7)
    out = []
    for mesh in all_shapes():
        out.append(mesh)
        if len(mesh.F) > 64:  # scrambled, the bent strips overlap so much that their unions take seconds
            continue
        UV = mesh.UV * rng.uniform(0.5, 3.0) + rng.normal(size=2)  # crosses the unit square's border
        UV[rng.random(len(UV)) < 0.2] *= -1.0                      # folds and overlaps
        UV = np.r_[UV, [[np.nan, np.nan]]]                        # an unused row
        UV[0] = [-0.0, 0.0]
        out.append(Mesh(mesh.V, mesh.F, UV, mesh.FUV, name=mesh.name + "-scrambled"))
        FUV = mesh.FUV.copy()
        FUV[1, 1] = len(UV) - 1                                    # one corner with a NaN UV
        out.append(Mesh(mesh.V, mesh.F, UV, FUV, name=mesh.name + "-nan"))
    return out


def _bits(d: dict) -> dict:
    return {k: np.float64(v).tobytes() for k, v in d.items()}


def test_each_metric_alone_and_with_a_shared_surface_has_the_bits_of_the_full_run():
    from artuv_bench.metrics import Surface

    for mesh in _layouts():
        full = _bits(compute_metrics(mesh))
        for name in METRICS:
            assert _bits(compute_metrics(mesh, names=[name])) == {name: full[name]}, (mesh.name, name)
        surface = Surface(mesh.V, mesh.F)
        other = Mesh(mesh.V.copy(), mesh.F.copy(), mesh.UV[::-1].copy(), len(mesh.UV) - 1 - mesh.FUV)
        assert _bits(compute_metrics(mesh, surface=surface)) == full, mesh.name
        assert _bits(compute_metrics(other, surface=surface)) == _bits(compute_metrics(other)), mesh.name
        with pytest.raises(ValueError, match="surface"):
            compute_metrics(Mesh(mesh.V + 1.0, mesh.F, mesh.UV, mesh.FUV), surface=surface)


def test_faster_intermediates_equal_their_definitions():
    from artuv_bench.metrics import neatness as N
    from artuv_bench.metrics import seams as S

    for mesh in _layouts():
        U = mesh.corner_uv
        finite = np.isfinite(U).all()
        if finite:  # ids from the used UV rows == ids of the corners
            assert np.array_equal(S.indexed_uv_ids(mesh.UV, mesh.FUV), S.corner_uv_ids(U)), mesh.name
        Uf = np.where(np.isfinite(U), U, 0.0)
        pos_id = weld(mesh.V)[0][mesh.F]
        edge3d, edgeuv = halfedge_keys(pos_id, Uf)
        for ids in (edge3d, edgeuv):  # first positions == np.unique's
            assert np.array_equal(S.first_index(ids, int(ids.max()) + 1), np.unique(ids, return_index=True)[1])
        labels = island_labels(edgeuv)
        assert np.array_equal(labels, np.unique(labels, return_inverse=True)[1])  # dense, already numbered
        # the hull filter leaves the minimum rectangles bit for bit as they are with every point
        kept = N.chart_rectangles(U, labels)
        every = N._hull_candidates
        try:
            N._hull_candidates = lambda pts, group, n: np.ones(len(pts), dtype=bool)
            assert [a.tobytes() for a in kept] == [a.tobytes() for a in N.chart_rectangles(U, labels)], mesh.name
        finally:
            N._hull_candidates = every


def test_half_edge_uv_keys_in_one_sort_equal_the_two_step_keys():
    from artuv_bench.metrics.seams import corner_uv_ids

    for mesh in _layouts():
        U = np.where(np.isfinite(mesh.corner_uv), mesh.corner_uv, 0.0)
        pos_id = weld(mesh.V)[0][mesh.F]
        edge3d, edgeuv = halfedge_keys(pos_id, U)
        uvid = corner_uv_ids(U)
        k, m = int(uvid.max()) + 1, len(pos_id)
        assert (int(edge3d.max()) + 1) * k * k < 2 ** 62  # these meshes take the single-key branch
        ua, ub = uvid[:, [0, 1, 2]].reshape(-1), uvid[:, [1, 2, 0]].reshape(-1)
        a, b = pos_id[:, [0, 1, 2]].reshape(-1), pos_id[:, [1, 2, 0]].reshape(-1)
        swap = a > b
        _, uvpair = np.unique(np.where(swap, ub, ua) * k + np.where(swap, ua, ub), return_inverse=True)
        _, two = np.unique(edge3d * (3 * m) + uvpair, return_inverse=True)  # the definition, in two steps
        assert np.array_equal(edgeuv, two), mesh.name


def test_weighted_means_do_not_depend_on_blas_threads():
    # the area-weighted means behind the published distortions are numpy's pairwise sums, not a BLAS
    # dot: with a dot, 1 and 2 OpenBLAS threads gave different last bits on meshes of 100k faces
    from artuv_bench.metrics.distortion import _wmean, area_ratio
    from artuv_bench.metrics.neatness import _chart_mean

    rng = np.random.default_rng(7)
    n = 200_000
    x, w, s2 = rng.random(n), rng.random(n), rng.random(n)
    mask = rng.random(n) > 0.1
    wm = np.where(mask, w, 0.0)
    want = float((np.where(mask, x, 0.0) * wm).sum() / wm.sum())
    assert _wmean(x, w, mask) == want
    assert _chart_mean(x, w, mask) == want
    assert area_ratio(x, s2, w, mask) == float((np.where(mask, x * s2, 0.0) * wm).sum() / wm.sum())
    threadpoolctl = pytest.importorskip("threadpoolctl")
    values = []
    for threads in (1, 2):
        with threadpoolctl.threadpool_limits(threads):
            values.append((_wmean(x, w, mask), area_ratio(x, s2, w, mask), _chart_mean(x, w, mask)))
    assert values[0] == values[1]
