import numpy as np
import pytest

from artuv_bench.geometry.align import align, horn_rotation, normalise
from artuv_bench.curate.score import ssim_score
from artuv_bench.geometry.render import frame, render_uv
from artuv_bench.geometry.shapes import bent_strip, grid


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
    from artuv_bench.geometry.render import coverage, rasterize
    # two 8x8-pixel right triangles; the second shifted right by 4 pixels
    px = np.array([[[0, 0], [8, 0], [0, 8]], [[4, 0], [12, 0], [4, 8]]], float)
    cov = coverage(px, 16)
    face, row, col = rasterize(px, 16)
    assert cov.max() == 2 and (cov > 0).sum() == len(set(zip(row.tolist(), col.tolist())))
    # pixel centres (x+0.5, y+0.5) with x+y+1 <= 8 lie in the first triangle: 36 of them
    assert (face == 0).sum() == 36 and (face == 1).sum() == 36
    assert cov[0, 4] == 2 and cov[0, 0] == 1 and cov[15, 15] == 0


# ---- the fast paths give the old results exactly (the curation's tables must not change)

def _pixel_list_silhouette(px, resolution):
    """The silhouette as render_uv drew it before: every covered pixel listed, then written."""
    from artuv_bench.geometry.render import rasterize
    _face, row, col = rasterize(px, resolution)
    img = np.zeros((resolution, resolution))
    img[row, col] = 1.0
    return img


def _random_triangles(rng, k):
    m = int(rng.integers(0, 40))
    px = rng.normal(rng.uniform(-4, 36), rng.uniform(0.5, 12), (m, 3, 2))
    if k % 3 == 0:
        px = np.round(px)  # axis-aligned edges, corners on pixel boundaries
    if k % 4 == 0 and m:
        px[: m // 3, 2] = px[: m // 3, 1]  # degenerate triangles
    if k % 5 == 0:
        px = px[:, ::-1]  # the other winding
    return px


def test_silhouette_covers_exactly_the_rasterised_pixels():
    from artuv_bench.geometry.render import silhouette
    rng = np.random.default_rng(7)
    for k in range(300):
        r = int(rng.integers(1, 40))
        px = _random_triangles(rng, k)
        assert np.array_equal(silhouette(px, r), _pixel_list_silhouette(px, r)), k
    # a stack of layouts: each image as on its own
    a, b = rng.normal(16, 8, (2, 25, 3, 2))
    both = silhouette(np.stack([a, b]), 32)
    assert both.shape == (2, 32, 32)
    assert np.array_equal(both[0], silhouette(a, 32)) and np.array_equal(both[1], silhouette(b, 32))


def test_render_uv_of_a_stack_is_each_layout_in_one_frame():
    m = bent_strip()
    other = bent_strip(straightened=False)
    stack = np.stack([m.UV, other.UV * 0.7])
    origin, scale = frame(*stack, resolution=48)
    for style in ("silhouette", "normals"):
        imgs = render_uv(stack, m.F, 48, style=style, V=m.V)
        for img, U in zip(imgs, stack):
            assert np.array_equal(img, render_uv(U, m.F, 48, style=style, V=m.V, origin=origin, scale=scale))


def _ssim_cases(rng):
    """Pairs of mostly blank images: silhouettes anywhere (touching the border too), empty, tiny, grey, colour."""
    from artuv_bench.geometry.render import silhouette

    def draw(k, r):
        px = _random_triangles(rng, k)
        if k % 2 and px.size and r > 12:  # inside the image, with a margin (as the score stage draws)
            lo, hi = px.min(axis=(0, 1)), px.max(axis=(0, 1))
            margin = 5 + rng.uniform(0, 0.1) * r
            px = (px - lo) / max((hi - lo).max(), 1e-9) * rng.uniform(0.3, 1) * (r - 2 * margin) + margin
        else:
            px = px * r / 32
        return silhouette(px, r)

    for k in range(160):
        r = int(rng.integers(7, 72))
        a = draw(k, r)
        b = draw(k + 2, r) if k % 7 else a.copy()
        if k % 11 == 0:
            b = np.zeros_like(a)
        if k % 13 == 0:
            a = np.zeros_like(a)
        if k % 6 == 0:  # grey levels, still 0 on the background
            a = a * rng.uniform(0, 1, a.shape)
        yield a, b, None
    for k in range(20):
        r = int(rng.integers(8, 48))
        a, b = (draw(k + j, r)[..., None] * rng.uniform(0, 1, (r, r, 3)) for j in (0, 2))
        yield a, b, -1
    tiny = np.zeros((8, 9))
    tiny[0, 0] = 1  # a box too small for the window: scikit-image itself
    yield tiny, np.zeros((8, 9)), None


def test_fast_ssim_is_scikit_images_value_bit_for_bit():
    from skimage.metrics import structural_similarity as skimage_ssim

    from artuv_bench.curate.score import structural_similarity
    rng = np.random.default_rng(3)
    n = 0
    for a, b, axis in _ssim_cases(rng):
        want = skimage_ssim(a, b, data_range=1.0, channel_axis=axis)
        got = structural_similarity(a, b, data_range=1.0, channel_axis=axis)
        assert np.float64(got).tobytes() == np.float64(want).tobytes(), (n, got, want)
        n += 1
    assert n > 150


def test_ssim_score_is_the_old_pipelines_value_bit_for_bit():
    """Old path: each layout drawn pixel by pixel, scikit-image's SSIM on the full images."""
    from skimage.metrics import structural_similarity as skimage_ssim
    rng = np.random.default_rng(5)
    base, curved = bent_strip(), bent_strip(straightened=False)
    for k in range(12):
        uv_unwrap = (curved.UV + rng.normal(0, 0.02, curved.UV.shape)) @ rot(rng.uniform(0, 360)).T
        if k % 3 == 0:
            uv_unwrap = uv_unwrap * [-1, 1]  # mirrored: aligned by a reflection
        for style, res in (("silhouette", 96), ("normals", 40)):
            got = ssim_score(base.V, base.F, base.UV, uv_unwrap, resolution=res, style=style, margin_px=k % 5)
            al = align(uv_unwrap, base.UV, base.F)
            origin, scale = frame(al.source, al.target, resolution=res, margin_px=k % 5)
            if style == "silhouette":
                imgs = []
                for U in (al.target, al.source):
                    px = (U - origin) * scale
                    px[:, 1] = res - px[:, 1]
                    imgs.append(_pixel_list_silhouette(px[base.F], res))
            else:
                imgs = [render_uv(U, base.F, res, style=style, V=base.V, origin=origin, scale=scale)
                        for U in (al.target, al.source)]
            want = skimage_ssim(*imgs, data_range=1.0, channel_axis=-1 if style == "normals" else None)
            assert np.float64(got["ssim"]).tobytes() == np.float64(want).tobytes()


def _layouts_with_overlaps(rng, k):
    """Two layouts of the same random faces (overlapping, some degenerate, some off the image) and colours."""
    px = _random_triangles(rng, k)
    m = len(px)
    V = rng.normal(0, 1, (3 * m, 3))
    F = np.arange(3 * m).reshape(m, 3)
    UV = np.stack([px.reshape(-1, 2), (px + rng.normal(0, 2, px.shape)).reshape(-1, 2)]) / 40.0
    return V, F, UV


@pytest.mark.parametrize("numba", ["1", "0"])
def test_render_layouts_draws_each_style_as_render_uv_does(numba, monkeypatch):
    """One rasterisation, every style: each image equal to render_uv's of that layout and style
    (overlapping faces too: where they overlap, the later face shows, as render_uv writes them);
    drawn by the compiled kernel and by numpy (``ARTUV_BENCH_NUMBA=0``)."""
    monkeypatch.setenv("ARTUV_BENCH_NUMBA", numba)
    from artuv_bench.geometry.render import render_layouts
    rng = np.random.default_rng(11)
    overlapped = 0
    for k in range(120):
        V, F, UV = _layouts_with_overlaps(rng, k)
        r = int(rng.integers(7, 48))
        origin, scale = np.array([rng.uniform(-0.3, 0.1), rng.uniform(-0.3, 0.1)]), r * rng.uniform(0.6, 1.4)
        got = render_layouts(UV, F, r, V=V, origin=origin, scale=scale)
        assert list(got) == ["silhouette", "normals"]
        for style, imgs in got.items():
            assert imgs.shape[:3] == (2, r, r)
            for img, U in zip(imgs, UV):
                want = render_uv(U, F, r, style=style, V=V, origin=origin, scale=scale)
                assert img.dtype == want.dtype and np.array_equal(img, want), (k, style)
        if len(F):
            px = (UV[0] - origin) * scale
            px[:, 1] = r - px[:, 1]
            from artuv_bench.geometry.render import coverage
            overlapped += bool((coverage(px[F], r) > 1).any())
    assert overlapped > 20  # the write order was exercised
    V, F, UV = _layouts_with_overlaps(rng, 1)
    only = render_layouts(UV, F, 32, ("normals",), V=V, origin=np.zeros(2), scale=32.0)
    assert list(only) == ["normals"]
    with pytest.raises(ValueError, match="needs the 3D vertices"):
        render_layouts(UV, F, 32, ("normals",), origin=np.zeros(2), scale=32.0)
    with pytest.raises(ValueError, match="unknown render style"):
        render_layouts(UV, F, 32, ("checker",), V=V, origin=np.zeros(2), scale=32.0)


def test_structural_similarities_on_one_box_are_each_pairs_value_bit_for_bit():
    """The channels and styles of two renders on the union box: each pair's structural_similarity
    (hence scikit-image's), also for a channel with nothing drawn and for boxes at the border."""
    from skimage.metrics import structural_similarity as skimage_ssim

    from artuv_bench.geometry.render import render_layouts
    from artuv_bench.metrics.similarity import structural_similarities, structural_similarity
    rng = np.random.default_rng(13)
    n = 0
    for k in range(80):
        V, F, UV = _layouts_with_overlaps(rng, k)
        r = int(rng.integers(7, 48))
        imgs = render_layouts(UV, F, r, V=V, origin=np.array([-0.1, -0.1]), scale=r * rng.uniform(0.5, 1.5))
        (sa, sb), (na, nb) = imgs["silhouette"], imgs["normals"]
        if k % 4 == 0:
            na[..., 1] = 0.0  # a channel with nothing drawn in both images
        pairs = [(sa, sb)] + [(na[..., ch], nb[..., ch]) for ch in range(3)]
        if k % 5 == 0:
            pairs.append((sa * rng.uniform(0, 1, sa.shape), sb))  # grey levels
        got = structural_similarities(pairs, data_range=1.0)
        for (a, b), g in zip(pairs, got):
            want = skimage_ssim(a, b, data_range=1.0)
            assert np.float64(g).tobytes() == np.float64(want).tobytes(), (k, g, want)
            assert np.float64(g).tobytes() == np.float64(structural_similarity(a, b, data_range=1.0)).tobytes()
            n += 1
    assert n > 300
    assert structural_similarities([], data_range=1.0) == []
    tiny = np.zeros((8, 9))
    tiny[0, 0] = 1  # a box too small for the window: each pair on its own (scikit-image)
    got = structural_similarities([(tiny, np.zeros((8, 9))), (np.zeros((8, 9)), np.zeros((8, 9)))], data_range=1.0)
    assert [np.float64(g).tobytes() for g in got] == [
        np.float64(skimage_ssim(tiny, np.zeros((8, 9)), data_range=1.0)).tobytes(), np.float64(1.0).tobytes()]


def _straightforward_ssim_score(V, F, uv_artist, uv_unwrap, *, resolution, style, allow_reflection, margin_px,
                                alignment):
    """ssim_score as it was: each style rendered with render_uv, each SSIM with structural_similarity."""
    from artuv_bench.metrics.similarity import placed, structural_similarity
    al = align(uv_unwrap, uv_artist, F, allow_reflection=allow_reflection)
    target, source, unit, _ = placed(uv_unwrap, uv_artist, F, alignment, allow_reflection)
    if unit:
        s = float(resolution - 2 * margin_px)
        origin, scale = np.full(2, -margin_px / s), s
    else:
        origin, scale = frame(source, target, resolution=resolution, margin_px=margin_px)
    values = []
    for st in (("silhouette", "normals") if style == "both" else (style,)):
        a, b = render_uv(np.stack([target, source]), F, resolution, style=st, V=V, origin=origin, scale=scale)
        values.append(structural_similarity(a, b, data_range=1.0, channel_axis=-1 if a.ndim == 3 else None))
    return {"ssim": float(np.mean(values)), "l1_aligned": al.l1, "rotation_deg": al.angle_deg,
            "reflected": al.reflected}


@pytest.mark.parametrize("numba", ["1", "0"])
def test_ssim_score_shared_renders_and_inputs_are_the_straightforward_values_bit_for_bit(numba, monkeypatch):
    """All styles and alignments; a caller's Horn alignment and normals' colours change no bit; with
    the compiled SSIM kernel and without it (``ARTUV_BENCH_NUMBA=0``)."""
    monkeypatch.setenv("ARTUV_BENCH_NUMBA", numba)
    from artuv_bench.geometry import face_normals
    from artuv_bench.metrics.similarity import ALIGNMENTS
    rng = np.random.default_rng(17)
    base, curved = bent_strip(), bent_strip(straightened=False)
    colours = face_normals(base.V, base.F) * 0.5 + 0.5
    for k in range(6):
        uv_unwrap = (curved.UV + rng.normal(0, 0.03, curved.UV.shape)) @ rot(rng.uniform(0, 360)).T + 3.0
        if k % 2:
            uv_unwrap = uv_unwrap * [-1, 1]
        for alignment in ALIGNMENTS:
            for style in ("silhouette", "normals", "both"):
                kw = dict(resolution=int(rng.choice([24, 64])), style=style, allow_reflection=bool(k % 3),
                          margin_px=k % 5, alignment=alignment)
                want = _straightforward_ssim_score(base.V, base.F, base.UV, uv_unwrap, **kw)
                horn = align(uv_unwrap, base.UV, base.F, allow_reflection=kw["allow_reflection"])
                for extra in ({}, {"horn": horn, "colours": colours}):
                    got = ssim_score(base.V, base.F, base.UV, uv_unwrap, **kw, **extra)
                    assert got.keys() == want.keys()
                    for key in want:
                        assert np.float64(got[key]).tobytes() == np.float64(want[key]).tobytes(), (k, kw, key)


def test_ssim_kernel_is_scipy_and_numpys_map_bit_for_bit():
    """The compiled kernel against _ssim_map (scipy's uniform filters, scikit-image's arithmetic) on
    random grey, binary, constant-block and sparse images, lines from the window's length up,
    and on non-contiguous views (the channels of a render)."""
    pytest.importorskip("numba")
    from artuv_bench.metrics.similarity import _ssim_map, ssim_kernel, ssim_maps
    assert ssim_kernel() is not None
    rng = np.random.default_rng(23)
    checked = 0
    for trial in range(160):
        h, w = (int(v) for v in rng.integers(7, 90, 2))
        X, Y = rng.random((3, h, w)), rng.random((3, h, w))
        if trial % 4 == 0:
            X, Y = (X > 0.5) * 1.0, (Y > 0.3) * 1.0
        elif trial % 4 == 1:
            X[:, :, : w // 2] = 0.5
            Y[X > 0.7] = 1.0
        elif trial % 4 == 2:
            X[X < 0.9], Y[Y < 0.95] = 0.0, 0.0
        if trial % 3 == 0:  # channels of a (..., 3) image: strided
            X, Y = np.moveaxis(np.moveaxis(X, 0, -1).copy(), -1, 0), np.moveaxis(np.moveaxis(Y, 0, -1).copy(), -1, 0)
            assert not X[0].flags.c_contiguous
        win = int(rng.choice([3, 5, 7])) if trial % 5 == 0 else 7
        got = ssim_maps(X, Y, win, 1.0)
        for k in range(len(X)):
            want = _ssim_map(np.ascontiguousarray(X[k]), np.ascontiguousarray(Y[k]), win, 1.0)
            assert got[k].tobytes() == want.tobytes(), (trial, k)
            checked += 1
    assert checked == 480


def test_ssim_kernel_can_be_switched_off(monkeypatch):
    from artuv_bench.metrics.similarity import ssim_kernel
    monkeypatch.setenv("ARTUV_BENCH_NUMBA", "0")
    assert ssim_kernel() is None


@pytest.mark.parametrize("numba", ["1", "0"])
def test_draw_spans_in_a_window_is_the_crop_of_the_full_render(numba, monkeypatch):
    """Any window holding every span (not square, not at the origin) draws what the full render has there."""
    monkeypatch.setenv("ARTUV_BENCH_NUMBA", numba)
    from artuv_bench.geometry.render import draw_spans, layout_spans, render_layouts
    rng = np.random.default_rng(29)
    for k in range(60):
        V, F, UV = _layouts_with_overlaps(rng, k)
        r = int(rng.integers(7, 48))
        origin, scale = np.array([rng.uniform(-0.3, 0.1), rng.uniform(-0.3, 0.1)]), r * rng.uniform(0.3, 0.9)
        sp = layout_spans(UV, F, r, origin=origin, scale=scale)
        if not len(sp[2]):
            continue
        y0, y1 = int(rng.integers(0, sp[2].min() + 1)), int(rng.integers(sp[2].max() + 1, r + 1))
        x0, x1 = int(rng.integers(0, sp[3].min() + 1)), int(rng.integers(sp[4].max() + 1, r + 1))
        full = render_layouts(UV, F, r, V=V, origin=origin, scale=scale)
        got = draw_spans(sp, len(UV), F, window=(y0, y1, x0, x1), V=V)
        for style in full:
            assert np.array_equal(got[style], full[style][:, y0:y1, x0:x1]), (k, style)


def test_compiled_spans_are_numpys_bit_for_bit(monkeypatch):
    """The compiled row spans against numpy's on random triangles at every scale: degenerate ones,
    corners on pixel centres, vertical edges, NaN corners, triangles outside the image."""
    pytest.importorskip("numba")
    from artuv_bench.geometry import render
    rng = np.random.default_rng(31)
    kept = 0
    for t in range(600):
        m, r = int(rng.integers(0, 40)), int(rng.integers(1, 64))
        px = rng.normal(r / 2, r * rng.choice([0.05, 0.3, 1.0, 3.0]), (m, 3, 2))
        if t % 7 == 0 and m:
            px[0, 1] = px[0, 0]
        if t % 11 == 0 and m:
            px[-1, :, 1] = np.round(px[-1, :, 1]) + 0.5
        if t % 13 == 0 and m > 2:
            px[1, 2] = np.nan
        if t % 17 == 0 and m > 3:
            px[2, :, 0] = px[2, 0, 0]
        monkeypatch.setenv("ARTUV_BENCH_NUMBA", "1")
        with np.errstate(invalid="ignore"):
            got = render.spans(px, r)
            monkeypatch.setenv("ARTUV_BENCH_NUMBA", "0")
            want = render.spans(px, r)
        assert all(a.dtype == b.dtype and np.array_equal(a, b) for a, b in zip(got, want)), t
        kept += len(got[0])
    assert kept > 10000
