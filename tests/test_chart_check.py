"""Broken charts of a Blender unwrap are found (hand-built cases for each reason), retried once, and
what stays broken is recorded; a clean unwrap is left exactly as Blender returned it."""
import numpy as np
import pytest

from artuv_bench.methods.chart_check import chart_failures

# two unit squares side by side in 3D, each split into two triangles: chart 0 and chart 1
V = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0],
              [2, 0, 0], [3, 0, 0], [3, 1, 0], [2, 1, 0]], float)
F = np.array([[0, 1, 2], [0, 2, 3], [4, 5, 6], [4, 6, 7]])
LABELS = np.array([0, 0, 1, 1])


def corners(uv):
    return np.asarray(uv, float)[F]


def test_a_clean_layout_has_no_broken_chart():
    assert list(chart_failures(V, F, LABELS, corners(V[:, :2]))) == ["", ""]


def test_nan_collapsed_folded_and_split_are_told_apart():
    uv = V[:, :2].copy()
    uv[5] = np.nan
    assert list(chart_failures(V, F, LABELS, corners(uv))) == ["", "nan"]
    uv = V[:, :2].copy()
    uv[4:] = [2.0, 0.0]                               # chart 1 flattened onto a point
    assert list(chart_failures(V, F, LABELS, corners(uv))) == ["", "collapsed"]
    uv = V[:, :2].copy()
    uv[7] = [3.2, 0.6]    # vertex 7 across the diagonal: triangle (4, 6, 7) turned over, 3/8 of the area
    assert list(chart_failures(V, F, LABELS, corners(uv))) == ["", "folded"]
    c = corners(V[:, :2])
    c[3, 1] += 0.25                                   # vertex 6 given a second UV by one of its two faces
    assert list(chart_failures(V, F, LABELS, c)) == ["", "split_vertex"]


bpy = pytest.importorskip("bpy")


def test_a_chart_blender_cannot_flatten_whole_is_recorded_not_hidden():
    """A closed cube given no seams is one chart Blender must cut itself: every solver gives one of its
    vertices two UVs, the retry cannot help, and the run says so (the layout is still returned)."""
    from artuv_bench.methods.blender_methods import AngleBased, MinStretch
    from artuv_bench.geometry.shapes import cube_six_islands

    cube = cube_six_islands()
    for method in (MinStretch(), AngleBased()):
        out = method.unwrap(cube, np.zeros((0, 2), np.int64))
        assert out.FUV.shape == cube.F.shape
        assert method.stats == {"blender_charts": 1.0, "blender_charts_retried": 1.0, "blender_charts_failed": 1.0}
        assert list(method.per_chart["failed"]) == ["split_vertex"]


def test_a_broken_chart_is_unwrapped_again_alone_and_kept_when_the_retry_is_clean(monkeypatch):
    """The first (whole-mesh) call returns one chart collapsed; the retry of that chart alone is clean:
    it replaces the broken one at the layout's scale, and only the retry count says it happened."""
    import artuv_bench.methods.blender_methods as bm
    from artuv_bench.geometry.charts import split_charts
    from artuv_bench.geometry.shapes import cylinder_three_islands

    mesh = cylinder_three_islands(12)
    seams = _seams_of(mesh)
    clean = bm.MinStretch()
    want = clean.unwrap(mesh, seams)
    assert clean.stats["blender_charts_retried"] == 0.0 and clean.stats["blender_charts"] == 3.0
    calls = []
    real = bm.uv_operator

    def flaky(V, F, operate, seams=None):
        out = real(V, F, operate, seams=seams)
        calls.append(len(F))
        if len(calls) == 1:                           # whole mesh: collapse the cap chart
            cap = split_charts(mesh, seams)[0].faces
            loops = (3 * cap[:, None] + np.arange(3)).reshape(-1)
            out[loops] = out[loops[0]]
        return out

    monkeypatch.setattr(bm, "uv_operator", flaky)
    method = bm.MinStretch()
    got = method.unwrap(mesh, seams)
    assert method.stats == {"blender_charts": 3.0, "blender_charts_retried": 1.0, "blender_charts_failed": 0.0}
    assert list(method.per_chart["check"]).count("collapsed") == 1 and list(method.per_chart["failed"]) == ["", "", ""]
    assert len(calls) == 2 and calls[1] == len(split_charts(mesh, seams)[0].faces)
    # the retried chart has the layout's scale: UV area per 3D area like the clean run's
    from artuv_bench.geometry import signed_areas_2d
    a_got = np.abs(signed_areas_2d(got.UV, got.FUV)).sum()
    a_want = np.abs(signed_areas_2d(want.UV, want.FUV)).sum()
    assert a_got == pytest.approx(a_want, rel=0.05)


def _seams_of(mesh):
    from artuv_bench.geometry.charts import uv_seams
    return uv_seams(mesh)


def test_the_leaderboard_counts_failed_charts_per_method():
    import pandas as pd

    from artuv_bench.publish.leaderboard import _broken_charts_markdown, broken_charts

    rows = []
    for mesh, (charts, retried, failed) in {"a": (10, 1, 0), "b": (5, 3, 3)}.items():
        for metric, v in (("blender_charts", charts), ("blender_charts_retried", retried),
                          ("blender_charts_failed", failed), ("distortion", 1.0)):
            rows.append(dict(benchmark="artuv", method="blender-angle", mesh=mesh, metric=metric, value=float(v),
                             status="ok", seam_provider="artist"))
    rows.append(dict(benchmark="artuv", method="xatlas", mesh="a", metric="distortion", value=1.0, status="ok",
                     seam_provider=""))
    t = broken_charts(pd.DataFrame(rows), "artuv")
    assert t.to_dict("records") == [{"entry": "blender-angle", "seam_provider": "artist", "meshes": 2, "charts": 15,
                                     "retried": 4, "failed": 3, "rate_pct": 20.0, "meshes_failed": "b"}]
    md = "\n".join(_broken_charts_markdown(pd.DataFrame(rows), "artuv"))
    assert "| blender-angle | artist | 2 | 15 | 4 | 3 | 20 | b |" in md
