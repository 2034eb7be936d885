import numpy as np
import pytest

from artuv_bench.geometry import signed_areas_2d, triangle_areas_3d
from artuv_bench.shapes import bent_strip, grid
from artuv_bench.unwrap import UnwrapError, check_uv, unwrap_chart


def area_ratio_spread(V, F, uv):
    r = np.abs(signed_areas_2d(uv, F)) / triangle_areas_3d(V, F)
    return r.max() / r.min()


@pytest.mark.parametrize("backend", ["blender", "slim"])
def test_a_flat_sheet_unwraps_without_stretch(backend):
    P, F = grid(6, 3)
    V = np.c_[P * [2.0, 1.0], np.zeros(len(P))]
    res = unwrap_chart(V, F, backend)
    assert res.uv.shape == (len(V), 2) and res.call_seconds > 0
    # an isometric sheet: every face keeps the same area ratio, no face flips
    assert area_ratio_spread(V, F, res.uv) == pytest.approx(1.0, abs=0.02)
    s = signed_areas_2d(res.uv, F)
    assert (s > 0).all() or (s < 0).all()


@pytest.mark.parametrize("backend", ["blender", "slim"])
def test_a_curved_strip_unwraps_injectively(backend):
    m = bent_strip()
    res = unwrap_chart(m.V, m.F, backend)
    s = signed_areas_2d(res.uv, m.F)
    assert (np.sign(s) == np.sign(s.sum())).all()


def test_blender_is_deterministic():
    m = bent_strip()
    a, b = unwrap_chart(m.V, m.F).uv, unwrap_chart(m.V, m.F).uv
    assert np.array_equal(a, b)


def test_silent_failures_are_caught():
    P, F = grid(2)
    with pytest.raises(UnwrapError, match="collapsed"):
        check_uv(np.zeros((len(P), 2)), F, "blender")  # what Blender leaves when its unwrap fails
    with pytest.raises(UnwrapError, match="NaN"):
        check_uv(np.full((len(P), 2), np.nan), F, "slim")
    bad = P.copy()
    bad[:, 1] = bad[:, 0] * 2  # every UV on one line
    with pytest.raises(UnwrapError):
        check_uv(bad, F, "blender")


def test_unknown_backend_is_refused():
    P, F = grid(2)
    with pytest.raises(ValueError, match="unknown unwrap backend"):
        unwrap_chart(np.c_[P, np.zeros(len(P))], F, "nope")
