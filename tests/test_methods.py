"""Every built-in method on small meshes built in code."""
import numpy as np
import pytest

from artuv_bench.geometry import signed_areas_2d
from artuv_bench.metrics import compute_metrics
from artuv_bench.evaluation.catalog import method_infos
from artuv_bench.methods import BUILTIN, MethodError, get_method
from artuv_bench.geometry.charts import uv_seams
from artuv_bench.methods.external import read_obj_uv, write_obj
from artuv_bench.geometry.mesh import Mesh
from artuv_bench.geometry.shapes import bent_strip, cylinder_three_islands


def closed_cylinder():
    m = cylinder_three_islands(16)
    return m, uv_seams(m)


def check_layout(mesh, out):
    assert out.FUV.shape == mesh.F.shape and np.isfinite(out.UV).all()
    assert np.abs(signed_areas_2d(out.UV, out.FUV)).sum() > 0


@pytest.mark.parametrize("name", ["xatlas", "blender-smart", "meshlab-voronoi"])
def test_full_methods_unwrap_a_closed_mesh(name):
    mesh, _ = closed_cylinder()
    out = get_method(name).unwrap(Mesh(mesh.V, mesh.F))
    check_layout(mesh, out)


@pytest.mark.parametrize("name", ["blender-angle", "blender-conformal", "blender-minstretch", "igl-lscm", "igl-slim"])
def test_seam_methods_keep_the_given_charts(name):
    mesh, charts = closed_cylinder()
    out = get_method(name).unwrap(Mesh(mesh.V, mesh.F), charts)
    check_layout(mesh, out)
    assert compute_metrics(out, names=["fragments"])["fragments"] == 3
    assert compute_metrics(out, names=["flipped_pct"])["flipped_pct"] == 0.0
    with pytest.raises(MethodError, match="needs_seams"):
        get_method(name).unwrap(Mesh(mesh.V, mesh.F))


def test_igl_slim_is_near_isometric_on_a_developable_chart():
    m = bent_strip(straightened=False)  # the strip's isometric development exists
    out = get_method("igl-slim").unwrap(Mesh(m.V, m.F), np.zeros((0, 2), dtype=np.int64))
    assert compute_metrics(out, names=["conformal"])["conformal"] < 1.05


def test_artist_returns_the_input_uvs_and_refuses_a_mesh_without():
    mesh, _ = closed_cylinder()
    out = get_method("artist").unwrap(mesh)
    assert np.array_equal(out.UV[out.FUV], mesh.UV[mesh.FUV])
    with pytest.raises(MethodError, match="no_artist_uv"):
        get_method("artist").unwrap(Mesh(mesh.V, mesh.F))


def test_registry_lists_every_builtin_once_with_metadata():
    infos = [m for m in method_infos() if m.name in BUILTIN]
    assert sorted(m.name for m in infos) == sorted(BUILTIN)
    assert {m.name for m in infos if m.needs_seams} == {
        "blender-angle", "blender-conformal", "blender-minstretch", "igl-lscm", "igl-slim", "artist", "artuv"}
    with pytest.raises(ValueError, match="unknown method"):
        get_method("no-such-method")
    assert get_method("tests.plugins:Planar").info.name == "planar"


def test_obj_exchange_round_trip(tmp_path):
    mesh, charts = closed_cylinder()
    write_obj(tmp_path / "a.obj", mesh, charts)
    text = (tmp_path / "a.obj").read_text()
    assert text.count("\ng chart_") == 3 and text.count("\nf ") == len(mesh.F)
    lines = text.splitlines()
    uv = mesh.UV
    out = [ln for ln in lines if ln.startswith("v ")]
    out += [f"vt {u} {v}" for u, v in uv]
    out += [f"f {a + 1}/{x + 1} {b + 1}/{y + 1} {c + 1}/{z + 1}" for (a, b, c), (x, y, z) in zip(mesh.F, mesh.FUV)]
    (tmp_path / "b.obj").write_text("\n".join(out))
    V, F, UV, FUV = read_obj_uv(tmp_path / "b.obj")
    assert np.array_equal(F, mesh.F) and np.allclose(UV[FUV], mesh.UV[mesh.FUV])


def test_cutting_along_uv_seams_recovers_the_artist_charts():
    from artuv_bench.geometry.islands import split_islands
    from artuv_bench.geometry.charts import split_charts
    from artuv_bench.geometry.shapes import cube_six_islands, mirrored_pair
    for m in (cylinder_three_islands(16), cube_six_islands(), mirrored_pair()):
        charts = split_charts(m, uv_seams(m))
        islands = split_islands(m)
        assert sorted((len(c.V), len(c.F)) for c in charts) == sorted((len(i.V), len(i.F)) for i in islands)
        assert all(c.is_disk for c in charts)
    m = cylinder_three_islands(16)
    assert len(uv_seams(m)) == 16 + 16 + 1  # two cap rims and the side's cut line


def test_a_method_registered_twice_is_an_error():
    from artuv_bench.methods import _m, _registry
    a = _m("x", "1", False, "", "", "", "mod:f")
    with pytest.raises(ValueError, match="registered twice"):
        _registry([a, a])
    assert list(_registry([a])) == ["x"]


def test_module_attribute_specs_load_or_say_what_is_wrong():
    from artuv_bench.registry import load_spec
    import os.path
    assert load_spec("os.path:join") is os.path.join
    with pytest.raises(ValueError, match="'module:attribute'"):
        load_spec("no_colon_here", "a hook")
    with pytest.raises(ModuleNotFoundError):
        load_spec("no_such_module_anywhere:f")


def test_a_libigl_lscm_that_raises_is_the_reason_lscm_failed(monkeypatch):
    """libigl raised RuntimeError("igl::lscm failed") on a realistic chart: that is the method's stable
    reason ``lscm_failed``, not the generic ``exception`` (the rows said ``exception`` before)."""
    import igl

    from artuv_bench.geometry.charts import split_charts, uv_seams

    def broken(*a, **k):
        raise RuntimeError("igl::lscm failed")

    monkeypatch.setattr(igl, "lscm", broken)
    m = cylinder_three_islands(12)
    with pytest.raises(MethodError) as err:
        get_method("igl-lscm").unwrap(m, uv_seams(m))
    assert err.value.reason == "lscm_failed" and "igl::lscm failed" in err.value.detail
    assert split_charts(m, uv_seams(m))
