import numpy as np
import pytest

from artuv_bench.align import align, horn_rotation, normalise
from artuv_bench.curate.score import ssim_score
from artuv_bench.render import frame, render_uv
from artuv_bench.shapes import bent_strip, grid


def rot(deg):
    t = np.radians(deg)
    return np.array([[np.cos(t), -np.sin(t)], [np.sin(t), np.cos(t)]])


def asymmetric():
    P, F = grid(4, 2)
    P = P * [3, 1]
    P[:, 1] += 0.3 * P[:, 0] ** 2  # no symmetry, so the rotation is unique
    return P, F


def test_horn_recovers_a_known_rotation():
    P, F = asymmetric()
    C = normalise(P)
    R = rot(37.0)
    Q = C @ R.T  # Q is C rotated by 37 degrees
    Rh = horn_rotation(Q, C)  # maps Q back onto C: -37 degrees
    assert np.allclose(Rh, rot(-37.0), atol=1e-9)
    assert np.linalg.det(Rh) == pytest.approx(1.0)


def test_sign_correction_keeps_a_rotation_for_mirrored_data():
    P, F = asymmetric()
    C = normalise(P)
    M = C * [-1, 1]
    assert np.linalg.det(horn_rotation(M, C)) == pytest.approx(1.0)


def test_align_recovers_rotation_reflection_scale_and_shift():
    P, F = asymmetric()
    source = ((P * [-1, 1]) @ rot(123.0).T) * 4.2 + [10, -3]
    al = align(source, P, F)
    assert al.reflected
    assert np.allclose(al.source, al.target, atol=1e-9)
    assert al.l1 == pytest.approx(0.0, abs=1e-9)
    al2 = align(source, P, F, allow_reflection=False)
    assert not al2.reflected and al2.l1 > 0.1


def test_silhouette_render_covers_the_right_pixels():
    P, F = grid(2)
    img = render_uv(P, F, 100, origin=np.array([-0.5, -0.5]), scale=50.0)
    # the unit square spans x, y in [25, 75]: centres 25.5 .. 74.5 -> 50 x 50 pixels
    assert img.sum() == 50 * 50
    assert img[25:75, 25:75].all()
    origin, scale = frame(P, resolution=100, margin_px=10)
    assert scale == pytest.approx(80.0)


def test_ssim_of_identical_layouts_is_one():
    m = bent_strip()
    V, F, UV = m.V, m.F, m.UV
    for style in ("silhouette", "normals"):
        s = ssim_score(V, F, UV, UV.copy(), style=style, resolution=64)
        assert s["ssim"] == pytest.approx(1.0)
    moved = (UV @ rot(71).T) * 0.3 + 5
    assert ssim_score(V, F, UV, moved, resolution=64)["ssim"] == pytest.approx(1.0, abs=1e-6)


def test_ssim_drops_for_a_different_shape():
    m = bent_strip()
    other = bent_strip(straightened=False)
    s = ssim_score(m.V, m.F, m.UV, other.UV, resolution=128)["ssim"]
    assert 0.0 < s < 0.95


def test_coverage_counts_overlapping_triangles():
    from artuv_bench.render import coverage, rasterize
    # two 8x8-pixel right triangles; the second shifted right by 4 pixels
    px = np.array([[[0, 0], [8, 0], [0, 8]], [[4, 0], [12, 0], [4, 8]]], float)
    cov = coverage(px, 16)
    face, row, col = rasterize(px, 16)
    assert cov.max() == 2 and (cov > 0).sum() == len(set(zip(row.tolist(), col.tolist())))
    # pixel centres (x+0.5, y+0.5) with x+y+1 <= 8 lie in the first triangle: 36 of them
    assert (face == 0).sum() == 36 and (face == 1).sum() == 36
    assert cov[0, 4] == 2 and cov[0, 0] == 1 and cov[15, 15] == 0
