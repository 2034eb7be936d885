"""The canonical frame of the ArtUV network's input, the target kept in the artist's orientation
(up to a quarter turn), the quarter-turn augmentation, and the orientation-aware artist proxy."""
import math

import numpy as np
import pytest

from artuv_bench.geometry.align import canonical_angle, quarter_turn_nearest, rotation
from artuv_bench.curate.score import ssim_score
from artuv_bench.models.artuv.features import aligned_target, canonical_input, canonical_uv


def grid(nx=6, ny=3, w=3.0, h=1.0):
    xs, ys = np.meshgrid(np.linspace(0, w, nx), np.linspace(0, h, ny))
    V = np.column_stack([xs.ravel(), ys.ravel(), np.zeros(nx * ny)])
    F = []
    for i in range(ny - 1):
        for j in range(nx - 1):
            a, b, c, d = i * nx + j, i * nx + j + 1, (i + 1) * nx + j, (i + 1) * nx + j + 1
            F += [[a, b, d], [a, d, c]]
    return V, np.array(F), V[:, :2].copy()


def angle_between(a, b):
    """The rotation (degrees) taking centred ``a`` onto centred ``b`` (least squares)."""
    a, b = a - a.mean(axis=0), b - b.mean(axis=0)
    return math.degrees(math.atan2((a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]).sum(), (a * b).sum()))


def test_canonical_frame_is_the_same_whatever_the_input_turn():
    rng = np.random.default_rng(1)
    P = rng.normal(size=(40, 2)) * [2.0, 0.7]
    P[:, 0] += 0.2 * P[:, 0] ** 2                         # skewed: no symmetric tie
    P -= P.mean(axis=0)
    ref = P @ rotation(canonical_angle(P)).T
    for t in (0.2, 1.0, math.pi / 2, 2.9, -1.3):
        Q = P @ rotation(t).T
        assert np.allclose(Q @ rotation(canonical_angle(Q)).T, ref, atol=1e-9)
    w, h = np.ptp(ref, axis=0)
    assert w >= h                                         # long side along u
    assert (ref[:, 0] ** 3).mean() >= 0                   # heavier tail to the right


def test_canonical_frame_of_an_axis_aligned_rectangle_is_itself_or_a_half_turn():
    _, F, uv = grid()
    c = uv - uv.mean(axis=0)
    t = canonical_angle(c @ rotation(math.radians(90)).T)
    out = (c @ rotation(math.radians(90)).T) @ rotation(t).T
    assert np.allclose(np.abs(out), np.abs(c), atol=1e-9)  # back to width along u (a symmetric tie: + or -)


def test_target_keeps_the_artists_angle_but_not_the_quarter_turn():
    V, F, uv = grid()
    blender = uv @ rotation(0.7).T * 4 + [3, 1]           # Minimum Stretch: same shape, its own angle
    for artist_deg in (0.0, 15.0, 90.0 + 15.0):
        artist = uv @ rotation(math.radians(artist_deg)).T * 0.1
        y = aligned_target(blender, artist, F, frame="canonical")
        q, *_ = canonical_input(blender, F, frame="canonical")
        # the canonical input is the rectangle axis-aligned; the target is the artist's layout,
        # which differs from it by the artist's angle modulo a quarter turn
        d = angle_between(q, y)
        assert abs(((d - (15.0 if artist_deg else 0.0)) + 45) % 90 - 45) < 1e-6
    # the input frame (Horn) throws the angle away
    y_in = aligned_target(blender, uv @ rotation(math.radians(15)).T, F, frame="input")
    q_in, *_ = canonical_uv(blender, F)
    assert abs(angle_between(q_in, y_in)) < 1e-6


def test_quarter_turn_nearest_picks_the_closest_of_four():
    _, _, uv = grid()
    P = uv - uv.mean(axis=0)
    for k in range(4):
        Q = P @ rotation(k * math.pi / 2).T
        assert np.allclose(quarter_turn_nearest(Q, P), P, atol=1e-12)


def test_oriented_proxy_sees_a_turn_the_rotation_free_proxy_forgives():
    V, F, uv = grid(8, 4, 2.0, 1.0)
    turned30 = uv @ rotation(math.radians(30)).T * 2 + 5
    turned90 = uv @ rotation(math.radians(90)).T * 2 + 5
    free = ssim_score(V, F, uv, turned30, resolution=64)["ssim"]
    oriented30 = ssim_score(V, F, uv, turned30, resolution=64, alignment="quarter")["ssim"]
    oriented90 = ssim_score(V, F, uv, turned90, resolution=64, alignment="quarter")["ssim"]
    assert free == pytest.approx(1.0, abs=1e-6) and oriented90 == pytest.approx(1.0, abs=1e-6)
    assert oriented30 < 0.8
    # the strict variant grants no turn at all: a quarter turn of a 2:1 layout scores low too
    placed90 = ssim_score(V, F, uv, turned90, resolution=64, alignment="translate_scale")["ssim"]
    placed0 = ssim_score(V, F, uv, uv * 2 + 5, resolution=64, alignment="translate_scale")["ssim"]
    assert placed90 < 0.8 and placed0 == pytest.approx(1.0, abs=1e-6)


def test_quarter_turn_augmentation_turns_input_and_target_together():
    import torch

    from artuv_bench.models.artuv.data import rotate, to_graph

    V, F, uv = grid()
    g, _ = to_graph(V, F, uv @ rotation(0.4).T, uv @ rotation(0.1).T, frame="canonical")
    h = rotate(g, math.pi / 2)
    R = torch.tensor([[0.0, -1.0], [1.0, 0.0]], dtype=g.uv0.dtype)
    assert torch.allclose(h.uv0, g.uv0 @ R.T, atol=1e-6) and torch.allclose(h.y, g.y @ R.T, atol=1e-6)
    assert torch.allclose((h.y - h.uv0).abs().sum(), (g.y - g.uv0).abs().sum(), atol=1e-4)
