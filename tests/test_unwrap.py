import numpy as np
import pytest

from artuv_bench.geometry import signed_areas_2d, triangle_areas_3d
from artuv_bench.geometry.shapes import bent_strip, grid
from artuv_bench.solvers import (ChartUV, NotConverged, UnwrapError, check_uv, relative_change, schedule, sd_energy,
                                unwrap_chart, unwrap_charts)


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


def _through_bpy_ops(idname, **props):
    """The operator as ``bpy.ops`` calls it: with the view-layer updates before and after."""
    import bpy
    module, name = idname.split(".")
    return getattr(getattr(bpy.ops, module), name)(**props)


def _bits(a):
    a = np.ascontiguousarray(a, dtype=np.float64)
    return a.shape, a.view(np.uint64).tobytes()


def _real_islands(data) -> list:
    """``(V, F)`` of every UV island of three base meshes (abacus, shuriken, twist)."""
    from artuv_bench.geometry.islands import split_islands
    from artuv_bench.io.loaders import load_object

    charts = []
    for name in ["abacus.glb", "3_point_shuriken.glb", "360_twist.glb"]:
        path = data / "artist" / "base-meshes" / name
        if not path.is_file():
            pytest.skip(f"{path} is not in the data root")
        charts += [(isl.V, isl.F) for prim in load_object(path, "glb") if prim.has_uv
                   for isl in split_islands(prim, 0.0, 1e-6)]
    return charts


def test_operators_without_view_layer_updates_give_the_bpy_ops_layouts_bit_for_bit(data, monkeypatch):
    # solvers.blender.operator skips bpy.ops' depsgraph evaluations (nothing reads evaluated data);
    # the islands of real objects, Minimum Stretch, the Blender methods and the concave packer: the
    # same bits as through bpy.ops
    from artuv_bench.evaluation.packer import PackSettings, pack_blender
    from artuv_bench.geometry.charts import uv_seams
    from artuv_bench.methods import blender_methods, get_method
    from artuv_bench.solvers import blender

    charts = [(V, F) for V, F in _real_islands(data) if len(F) >= 3]
    fam_mesh = data / "fam" / "spot.obj"
    if not fam_mesh.is_file():
        pytest.skip(f"{fam_mesh} is not in the data root")
    from artuv_bench.evaluation.benchmarks import load_mesh
    mesh = load_mesh(fam_mesh)

    def run():
        out = []
        for V, F in charts:
            try:
                out.append(_bits(blender.minimum_stretch(V, F, 10)[0]))
            except UnwrapError as exc:
                out.append(exc.reason)
        smart = get_method("blender-smart").unwrap(mesh, None)
        seams = uv_seams(smart, uv_tol=0)
        angle = get_method("blender-angle").unwrap(mesh, seams)
        packed = pack_blender(smart, PackSettings(packer="blender"))
        return out + [_bits(smart.UV), _bits(angle.UV), _bits(packed.UV)]

    direct = run()
    monkeypatch.setattr(blender, "operator", _through_bpy_ops)
    monkeypatch.setattr(blender_methods, "operator", _through_bpy_ops)
    # (the packer imports operator from solvers.blender when it runs)
    assert len(charts) > 10
    assert run() == direct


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


# --- batched Blender calls (unwrap_charts) --------------------------------------------------------

def sheet(n=6, m=3, sx=2.0, sy=1.0, lift=0.0):
    P, F = grid(n, m)
    return np.c_[P * [sx, sy], lift * P[:, 0] ** 2], F


def tetrahedron():
    """A closed chart: not a disk, Blender gives a vertex two UVs (``blender_split_vertex``)."""
    V = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]])
    return V, np.array([[0, 2, 1], [0, 1, 3], [1, 2, 3], [0, 3, 2]])


def test_a_batch_of_one_chart_is_the_per_chart_layout():
    # one chart in the call: Blender's own placement, which normalise_like_single must leave alone
    m = bent_strip()
    res, calls = unwrap_charts([(m.V, m.F)], 10)
    one = unwrap_chart(m.V, m.F, "blender", 10)
    assert len(calls) == 1 and calls[0].charts == 1 and calls[0].faces == len(m.F)
    assert np.abs(res[0].uv - one.uv).max() < 1e-6  # float32 UVs, mapped in float64
    assert res[0].energy == pytest.approx(one.energy, rel=1e-6) and res[0].iterations == one.iterations == 10


def test_a_chart_beside_a_single_triangle_keeps_its_per_chart_layout():
    # the packer stands the chart up and shrinks both into the unit square: undone per chart
    m = bent_strip()
    tri = (np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0]]), np.array([[0, 1, 2]]))
    res, _ = unwrap_charts([(m.V, m.F), tri], 10)
    one = unwrap_chart(m.V, m.F, "blender", 10)
    assert np.abs(res[0].uv - one.uv).max() < 1e-5


def test_batched_shapes_match_per_chart_shapes_on_smooth_charts():
    # the same shape (energy) as alone, whatever the other charts of the call; the placement (turn)
    # may differ: the rotation Blender's solver leaves is not a property of the chart alone
    charts = [(bent_strip(*a).V, bent_strip(*a).F) for a in [(16, 4, 1.5), (24, 6, 2.5), (10, 10, 3.0)]]
    res, _ = unwrap_charts(charts + charts, 10)
    for (V, F), r, r2 in zip(charts, res, res[3:]):
        one = unwrap_chart(V, F, "blender", 10)
        assert r.energy == pytest.approx(one.energy, rel=1e-7) and r2.energy == pytest.approx(one.energy, rel=1e-7)


def test_batched_rounds_stop_each_chart_by_its_own_rule():
    charts = [sheet(), sheet(8, 4, 1.0, 1.0, 0.4), (bent_strip().V, bent_strip().F),
              (bent_strip(24, 6, 2.5).V, bent_strip(24, 6, 2.5).F)]
    res, calls = unwrap_charts(charts, 640, 1e-5, 10)
    # every round is one call for the charts still going, and a chart stops at its first small change
    assert [c.iterations for c in calls] == [10, 20, 40, 80, 160, 320, 640][:len(calls)]
    assert [c.charts for c in calls] == sorted([c.charts for c in calls], reverse=True)
    assert calls[0].charts == len(charts)
    for (V, F), r in zip(charts, res):
        assert isinstance(r, ChartUV) and r.converged
        ks = [k for k, _ in r.rounds]
        assert ks == schedule(640, 1e-5, 10)[:len(ks)] and r.iterations == ks[-1]
        changes = [relative_change(a, b) for (_, a), (_, b) in zip(r.rounds, r.rounds[1:])]
        assert all(c > 1e-5 for c in changes[:-1]) and changes[-1] <= 1e-5
        assert r.energy == sd_energy(V, F, r.uv)
        assert r.call_seconds > 0
    # the same rounds as alone (smooth charts: the same shapes, test above), and not all the same round
    alone = [unwrap_chart(V, F, "blender", 640, 1e-5, 10) for V, F in charts]
    assert [r.iterations for r in res] == [a.iterations for a in alone]
    assert len({r.iterations for r in res}) > 1
    assert area_ratio_spread(*charts[0], res[0].uv) == pytest.approx(1.0, abs=0.02)  # the isometric sheet
    # the shares of the calls add up to the calls
    assert sum(r.call_seconds for r in res) == pytest.approx(sum(c.call_seconds for c in calls))


def test_a_bad_chart_in_a_batch_gets_its_per_chart_reason_and_the_others_go_on():
    good = [sheet(), (bent_strip().V, bent_strip().F)]
    bad = tetrahedron()
    with pytest.raises(UnwrapError) as alone:
        unwrap_chart(*bad, "blender", 10)
    res, _ = unwrap_charts([good[0], bad, good[1]], 10)
    assert isinstance(res[1], UnwrapError) and res[1].reason == alone.value.reason
    assert str(res[1]) == str(alone.value)
    for (V, F), r in zip(good, (res[0], res[2])):
        assert isinstance(r, ChartUV) and r.iterations == 10
        check_uv(r.uv, F, "blender")


def test_a_chart_still_changing_at_the_budget_is_not_converged_in_a_batch():
    m = bent_strip(24, 6, 2.5)
    res, _ = unwrap_charts([(m.V, m.F), sheet()], 20, 1e-12, 10)
    assert isinstance(res[0], NotConverged) and res[0].result.iterations == 20
    assert res[0].reason == "unwrap_not_converged"


def test_batched_and_per_island_agree_on_real_objects(data):
    # a few real objects at Blender's default 10 iterations: the same islands succeed and fail, the
    # same way; the layouts are Blender's for each call (not equal: test_blender_couples_the_charts...)
    from artuv_bench.geometry.islands import split_islands
    from artuv_bench.io.loaders import load_object

    names = ["3_point_shuriken.glb", "abacus.glb", "360_twist.glb"]
    for name in names:
        path = data / "artist" / "base-meshes" / name
        if not path.is_file():
            pytest.skip(f"{path} is not in the data root")
        charts = [(isl.V, isl.F) for prim in load_object(path, "glb") if prim.has_uv
                  for isl in split_islands(prim, 0.0, 1e-6) if len(isl.F) >= 3]
        res, calls = unwrap_charts(charts, 10)
        assert calls[0].charts == len(charts)
        for (V, F), r in zip(charts, res):
            try:
                one = unwrap_chart(V, F, "blender", 10)
            except UnwrapError as exc:
                assert isinstance(r, UnwrapError) and r.reason == exc.reason, name
                continue
            assert isinstance(r, ChartUV), name
            assert r.energy == pytest.approx(one.energy, rel=0.2), name


def test_blender_couples_the_charts_of_one_call(data):
    # why batching is not the default: a real island's layout changes, beyond any similarity, when
    # a two-triangle chart shares its call (if a later Blender stops doing this, revisit the default)
    from artuv_bench.geometry.islands import split_islands
    from artuv_bench.io.loaders import load_object

    path = data / "artist" / "base-meshes" / "abacus.glb"
    if not path.is_file():
        pytest.skip(f"{path} is not in the data root")
    isl = split_islands(load_object(path, "glb")[0], 0.0, 1e-6)[0]
    quad = (np.array([[0.0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]]), np.array([[0, 1, 2], [0, 2, 3]]))
    res, _ = unwrap_charts([(isl.V, isl.F), quad], 10)
    one = unwrap_chart(isl.V, isl.F, "blender", 10)
    assert abs(res[0].energy - one.energy) > 1e-4 * one.energy


def _energy_as_it_was(V, F, uv):
    """sd_energy as f21c14c computed it, one chart at a time (areas from triangle_areas_3d)."""
    from artuv_bench.geometry import triangle_areas_3d
    from artuv_bench.metrics.jacobian import face_jacobians, singular_values

    J, valid = face_jacobians(V[F], uv[F])
    s1, s2, _ = singular_values(J)
    a = triangle_areas_3d(V, F)[valid]
    s1, s2 = s1[valid], s2[valid]
    if not len(a) or a.sum() <= 0:
        return float("nan")
    if (s2 <= 0).any():
        return float("inf")
    return (2.0 * np.sqrt(float((a * (s1 ** 2 + s2 ** 2)).sum()) * float((a * (s1 ** -2.0 + s2 ** -2.0)).sum()))
            / float(a.sum()))


def test_shard_frames_are_each_charts_own_and_give_the_same_energy_bits():
    """The shard's 3D frames in one call, cut per chart: each chart's triangle_frames bit for bit (a
    chart whose corners cannot be gathered gets None), and sd_energy with them is sd_energy without,
    which is the energy from triangle_areas_3d's areas."""
    from artuv_bench.curate.unwrap import shard_frames
    from artuv_bench.metrics.jacobian import triangle_frames
    from artuv_bench.solvers import sd_energy

    rng = np.random.default_rng(5)
    charts = []
    for k in range(12):
        n = int(rng.integers(3, 30))
        V = rng.normal(0, 10.0 ** rng.integers(-3, 3), (n, 3))
        F = rng.integers(0, n, (int(rng.integers(1, 40)), 3))
        if k == 3:
            F[0] = [0, 0, 1]  # a degenerate face
        charts.append((V, F))
    charts.insert(5, (np.zeros((2, 3)), np.array([[0, 1, 7]])))  # an index out of range
    got = shard_frames(charts)
    assert got[5] is None
    for (V, F), fr in zip(charts, got):
        if fr is None:
            continue
        want = triangle_frames(V[F])
        assert all(a.tobytes() == b.tobytes() for a, b in zip(fr, want))
        uv = rng.normal(0, 1, (len(V), 2))
        old = _energy_as_it_was(V, F, uv)
        for e in (sd_energy(V, F, uv, fr), sd_energy(V, F, uv)):
            assert np.float64(e).tobytes() == np.float64(old).tobytes()
    assert shard_frames([]) == []


def test_sd_energies_of_many_charts_are_each_charts_sd_energy_bit_for_bit():
    """Stacked per-face arithmetic, per-chart sums: the same bits as one chart at a time, also for a
    chart with a flat UV face (inf), one whose faces are all 3D-degenerate (nan) and a mirrored one."""
    from artuv_bench.curate.unwrap import shard_frames
    from artuv_bench.solvers import sd_energies

    rng = np.random.default_rng(8)
    charts, uvs = [], []
    for k in range(17):
        n = int(rng.integers(3, 40))
        V = rng.normal(0, 10.0 ** rng.integers(-2, 3), (n, 3))
        # (two charts past numpy's pairwise-sum block of 128 terms, one past two blocks)
        F = rng.integers(0, n, ({15: 700, 16: 3000}.get(k) or int(rng.integers(1, 50)), 3))
        uv = rng.normal(0, 1, (n, 2))
        if k == 2:
            uv[F[0, 1]] = uv[F[0, 0]]  # a flat UV face: inf
        if k == 4:
            V[:] = V[0]  # every face degenerate in 3D: nan
        if k == 6:
            uv = uv * [-1, 1]
        charts.append((V, F))
        uvs.append(uv)
    frames = shard_frames(charts)
    got = sd_energies(charts, uvs, frames)
    want = [_energy_as_it_was(V, F, uv) for (V, F), uv in zip(charts, uvs)]
    assert [np.float64(g).tobytes() for g in got] == [np.float64(w).tobytes() for w in want]
    assert np.isinf(got[2]) and np.isnan(got[4]) and np.isfinite(got[0])
    assert sd_energies([], [], []) == []


def test_the_reused_chart_mesh_keeps_nothing_from_the_chart_before():
    # every chart is built into the holder object's one mesh (clear_geometry, then refilled): a
    # chart unwrapped after another with seams and preloaded UVs gets the bits it gets first, and
    # no mesh is left behind per call
    import bpy

    from artuv_bench.solvers import blender

    m = bent_strip()
    first = _bits(blender.minimum_stretch(m.V, m.F, 10)[0])
    meshes = len(bpy.data.meshes)
    P, F = grid(7, 5)
    V = np.c_[P, np.sin(3 * P[:, 0])]
    seams = np.array([[i, i + 1] for i in range(0, 6)])  # a cut along the first row

    def angle_based(bpy):
        blender.operator("uv.unwrap", method="ANGLE_BASED", margin=0.0)

    other = blender.uv_operator(V, F, angle_based, seams=seams, loop_uv=np.full((F.size, 2), 0.5))
    assert np.isfinite(other).all() and np.ptp(other, axis=0).min() > 0
    again = _bits(blender.minimum_stretch(m.V, m.F, 10)[0])
    assert again == first
    assert len(bpy.data.meshes) == meshes
    me = bpy.data.objects["artuv_chart"].data
    assert len(me.uv_layers) == 1 and len(me.polygons) == len(m.F)
    seam = np.zeros(len(me.edges), dtype=bool)
    me.edges.foreach_get("use_seam", seam)
    assert not seam.any()


# --- one round for a whole shard (unwrap_each): Python's work around the calls done once --------

def _verdict(fn):
    try:
        out = fn()
    except Exception as exc:  # noqa: BLE001
        return type(exc).__name__, getattr(exc, "reason", None), str(exc)
    return "ok", _bits(out) if isinstance(out, np.ndarray) else out


def _check_cases():
    P, F = grid(3)
    good = P * [2.0, 1.0]
    nan, inf = good.copy(), good.copy()
    nan[4, 0], inf[2, 1] = np.nan, np.inf
    flat_v = good.copy()
    flat_v[:, 1] = 0.25                       # collapsed in v only
    line = np.c_[P[:, 0], 2 * P[:, 0]]         # an extent in both axes, every face of zero area
    tiny = good * 1e-30                        # collapsed in both
    return [(good, F), (nan, F), (flat_v, F), (good + 5.0, F), (inf, F), (line, F), (tiny, F),
            (np.zeros((0, 2)), F[:0]), (good, F[:0]), (good[:3], F),          # empty, no faces, out of range
            (good.astype(np.float32), F), (good[::-1] * [1.0, -3.0], F)]


def test_check_uvs_gives_every_chart_check_uv_verdict():
    from artuv_bench.solvers import check_uvs

    cases = _check_cases()
    got = check_uvs([uv for uv, _ in cases], [F for _, F in cases], "blender")
    want = [_verdict(lambda uv=uv, F=F: check_uv(uv, F, "blender")) for uv, F in cases]
    assert [_verdict(lambda e=e: (_ for _ in ()).throw(e)) if e is not None else None for e in got] == \
        [None if w[0] == "ok" else w for w in want]
    assert sum(w[0] == "ok" for w in want) == 4  # (the cases cover both outcomes)


def test_vertex_uvs_gives_every_chart_its_own_gathering():
    from artuv_bench.solvers.blender import _vertex_uv_checked, vertex_uvs

    rng = np.random.default_rng(3)
    charts, loops = [], []
    for n_side in (2, 3, 4):
        P, F = grid(n_side)
        V = np.c_[P, np.zeros(len(P))]
        uv = rng.random((len(P), 2))
        charts.append((V, F))
        loops.append(uv[F.ravel()])
    split = loops[1].copy()
    split[5] += 1e-3                           # one loop away from its vertex's other loops
    nan = loops[2].copy()
    nan[7] = np.nan
    near = loops[0].copy()
    near[3] += 1e-7                            # within the tolerance
    V0, F0 = charts[0]
    cases = charts + [charts[1], charts[2], charts[0], (V0[:2], F0), (V0, F0[:0])]
    cl = loops + [split, nan, near, loops[0], np.zeros((0, 2))]
    got = vertex_uvs(cases, cl)
    want = [_verdict(lambda V=V, F=F, lu=lu: _vertex_uv_checked(len(V), F, lu)) for (V, F), lu in zip(cases, cl)]
    assert [_verdict(lambda g=g: (_ for _ in ()).throw(g)) if isinstance(g, Exception) else ("ok", _bits(g))
            for g in got] == want
    assert [w[0] for w in want] == ["ok"] * 3 + ["UnwrapError", "ok", "ok", "IndexError", "ok"]


def test_one_round_of_a_shard_is_each_charts_unwrap_chart():
    # the one-round Blender path (the calls in order, the checks and energies over the shard) gives
    # every chart unwrap_chart's layout, energy and reason, a failing chart among them
    from artuv_bench.curate.unwrap import shard_frames
    from artuv_bench.solvers import unwrap_each

    m = bent_strip()
    charts = [sheet(), tetrahedron(), (m.V, m.F), sheet(5, 4, lift=0.7),
              (np.zeros((3, 3)), np.array([[0, 1, 2]]))]  # a single point (Blender's solve fails, see below)
    each, seconds = unwrap_each(charts, "blender", 10, 0.0, frames=shard_frames(charts))
    assert len(seconds) == len(charts) and all(s >= 0 for s in seconds)
    kinds = []
    for (V, F), got in zip(charts, each):
        want = _verdict(lambda V=V, F=F: unwrap_chart(V, F, "blender", 10, 0.0))
        if isinstance(got, Exception):
            kinds.append(got.reason)
            assert (type(got).__name__, got.reason, str(got)) == want
            continue
        kinds.append("ok")
        ref = unwrap_chart(V, F, "blender", 10, 0.0)
        assert _bits(got.uv) == _bits(ref.uv) and got.iterations == ref.iterations == 10
        assert np.float64(got.energy).tobytes() == np.float64(sd_energy(V, F, ref.uv)).tobytes()
        assert got.rounds == [(10, got.energy)] and not got.converged and np.isnan(got.rel_change)
    # Blender "fails to solve" the point, and leaves the new layer's default UVs, which are a layout:
    # both paths keep it (its energy is NaN, no face of it counts)
    assert kinds == ["ok", "blender_split_vertex", "ok", "ok", "ok"] and np.isnan(each[4].energy)


# --- a shard's charts unwrapped with edit mode entered once (blender.loop_uvs_each) --------------

def _mesh_arrays(me):
    out = {}
    for coll, prop, k, dt in [("vertices", "co", 3, np.float32), ("loops", "vertex_index", 1, np.int32),
                              ("loops", "edge_index", 1, np.int32), ("polygons", "loop_start", 1, np.int32),
                              ("polygons", "loop_total", 1, np.int32), ("edges", "vertices", 2, np.int32),
                              ("polygons", "select", 1, bool), ("vertices", "select", 1, bool)]:
        a = np.zeros(k * len(getattr(me, coll)), dtype=dt)
        getattr(me, coll).foreach_get(prop, a)
        out[coll, prop] = a.tobytes()
    return out


def test_the_mesh_written_through_its_attributes_is_the_mesh_written_item_by_item():
    # build_mesh writes positions and corner vertices through the attributes and only loop_start of
    # the face offsets: every array is the one the item-by-item writes give, selection included
    import bpy

    from artuv_bench.solvers import blender

    blender._bpy()
    m = bent_strip()
    for V, F in [(m.V, m.F), tetrahedron(), sheet(5, 4, lift=0.7)]:
        got = blender.build_mesh(bpy, V, F, me=blender._scratch(bpy, "artuv_test_mesh"))
        want = bpy.data.meshes.new("artuv_test_ref")
        want.vertices.add(len(V))
        want.vertices.foreach_set("co", np.ascontiguousarray(V, dtype=np.float32).ravel())
        want.loops.add(F.size)
        want.loops.foreach_set("vertex_index", np.ascontiguousarray(F, dtype=np.int32).ravel())
        want.polygons.add(len(F))
        want.polygons.foreach_set("loop_start", np.arange(0, F.size, 3, dtype=np.int32))
        want.polygons.foreach_set("loop_total", np.full(len(F), 3, dtype=np.int32))
        want.update(calc_edges=True)
        try:
            assert _mesh_arrays(got) == _mesh_arrays(want)
            sel = np.zeros(len(F), dtype=bool)
            got.polygons.foreach_get("select", sel)
            assert sel.all()  # (loop_uvs_each relies on it, and checks it on each call's first chart)
        finally:
            bpy.data.meshes.remove(want)
    bpy.data.meshes.remove(bpy.data.meshes["artuv_test_mesh"])


def test_charts_unwrapped_in_one_edit_session_are_each_charts_own_call(data, monkeypatch):
    # loop_uvs_each keeps the holder in edit mode and loads each chart into its BMesh: the loop UVs
    # of real islands are those of uv_operator (edit mode entered and left per chart) bit for bit; a
    # chart Blender cannot build is returned as its exception and the next one is still its own;
    # the holder is back in object mode and only the two scratch meshes are added
    import bpy

    from artuv_bench.solvers import blender

    charts = _real_islands(data)
    assert len(charts) > 20
    charts.insert(3, (np.zeros((3, 3)), np.array([[0, 1, 2]])))        # Blender fails to solve a point
    charts.insert(5, (sheet()[0], np.zeros((0, 3), dtype=np.int64)))   # no faces: unwrap's poll refuses

    def verdict(lu):
        return (type(lu).__name__, str(lu)) if isinstance(lu, Exception) else _bits(lu)

    want = []
    for V, F in charts:
        try:
            want.append(verdict(blender.uv_operator(V, F, blender._timed_minimum_stretch(10, {}))))
        except RuntimeError as exc:
            want.append(verdict(exc))
    assert want[5] == ("RuntimeError", "Operator bpy.ops.uv.unwrap.poll() failed, context is incorrect")
    blender.loop_uvs_each(charts[:1], 10)  # (the scratch meshes exist from here on)
    meshes = len(bpy.data.meshes)
    loops, times = blender.loop_uvs_each(charts, 10)
    assert [verdict(lu) for lu in loops] == want
    assert len(times) == len(charts) and all(0 <= s <= whole for s, whole in times)
    assert bpy.data.objects["artuv_chart"].mode == "OBJECT" and len(bpy.data.meshes) == meshes
    # Blender selects the faces it adds, so no select-all runs; with one per chart, the same bits
    monkeypatch.setattr(blender, "_SELECT_ALL", True)
    assert [verdict(lu) for lu in blender.loop_uvs_each(charts[:8], 10)[0]] == want[:8]
    monkeypatch.setattr(blender, "_SELECT_ALL", None)

    class Refused(RuntimeError):
        pass

    real = blender.build_mesh

    def refuse_third(bpy_, V, F, name="chart", me=None):
        if V is charts[2][0]:
            raise Refused("no mesh")
        return real(bpy_, V, F, name, me)

    blender.build_mesh = refuse_third
    try:
        loops, _ = blender.loop_uvs_each(charts[:6], 10)
    finally:
        blender.build_mesh = real
    assert isinstance(loops[2], Refused)
    assert [verdict(lu) for i, lu in enumerate(loops) if i != 2] == [w for i, w in enumerate(want[:6]) if i != 2]
    assert bpy.data.objects["artuv_chart"].mode == "OBJECT"


def test_a_shard_whose_edit_session_cannot_start_gives_every_chart_the_reason(monkeypatch):
    from artuv_bench.solvers import blender

    real = blender.operator

    def no_edit_mode(idname, **props):
        if idname == "object.mode_set" and props.get("mode") == "EDIT":
            raise RuntimeError("edit mode refused")
        return real(idname, **props)

    monkeypatch.setattr(blender, "operator", no_edit_mode)
    charts = [sheet(), tetrahedron()]
    loops, times = blender.loop_uvs_each(charts, 10)
    assert [str(lu) for lu in loops] == ["edit mode refused"] * 2 and times == [(0.0, 0.0)] * 2
    each = blender.minimum_stretch_each(charts, 10)
    assert all(isinstance(r, RuntimeError) for r in each)
    monkeypatch.setattr(blender, "operator", real)
    assert all(not isinstance(r, Exception) for r in blender.minimum_stretch_each([sheet()], 10))
