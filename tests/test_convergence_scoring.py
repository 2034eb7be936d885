"""Minimum Stretch to convergence, and the scoring procedure's explicit choices (issue 11)."""
import numpy as np
import pytest

from artuv_bench.config import load_config, parse_override
from artuv_bench.curate.score import placed, ssim_score, unit_box, unit_tile
from artuv_bench.geometry.shapes import bent_strip, grid
from artuv_bench.solvers import NotConverged, relative_change, schedule, sd_energy, unwrap_chart


def rot(deg):
    t = np.radians(deg)
    return np.array([[np.cos(t), -np.sin(t)], [np.sin(t), np.cos(t)]])


def test_sd_energy_is_four_for_an_isometry_at_any_scale_and_rotation():
    P, F = grid(4, 3)
    V = np.c_[P, np.zeros(len(P))]
    for uv in (P, 7.5 * P @ rot(33).T + 2, 0.01 * P):
        assert sd_energy(V, F, uv) == pytest.approx(4.0, abs=1e-12)


def test_sd_energy_of_a_uniform_stretch_by_hand():
    # u = 2x, v = y on a flat sheet: s1 = 2, s2 = 1.  A = 5, B = 1.25 per unit area, min over the
    # global scale 2 sqrt(A B) = 2 sqrt(6.25) = 5.
    P, F = grid(3, 3)
    V = np.c_[P, np.zeros(len(P))]
    assert sd_energy(V, F, P * [2.0, 1.0]) == pytest.approx(5.0, abs=1e-12)
    collapsed = P.copy()
    collapsed[:, 1] = 0
    assert sd_energy(V, F, collapsed) == np.inf


def test_schedule_doubles_up_to_the_budget():
    assert schedule(10, 0.0) == [10]
    assert schedule(100, 1e-5) == [10, 20, 40, 80, 100]
    assert schedule(640, 1e-5) == [10, 20, 40, 80, 160, 320, 640]
    assert schedule(5, 1e-5, first_round=10) == [5]
    with pytest.raises(ValueError):
        schedule(0, 0.0)
    assert relative_change(4.0, 4.0) == 0.0 and relative_change(np.inf, 4.0) == np.inf


@pytest.mark.parametrize("backend", ["blender", "slim"])
def test_a_fixed_budget_runs_exactly_that_many_iterations(backend):
    m = bent_strip()
    res = unwrap_chart(m.V, m.F, backend, iterations=10)
    assert res.iterations == 10 and not res.converged and np.isnan(res.rel_change)
    assert res.rounds == [(10, res.energy)] and res.energy >= 4.0


@pytest.mark.parametrize("backend", ["blender", "slim"])
def test_convergence_stops_when_the_energy_stops_changing(backend):
    m = bent_strip(bend=2.5)
    res = unwrap_chart(m.V, m.F, backend, iterations=640, tolerance=1e-5)
    assert res.converged and res.rel_change <= 1e-5
    assert res.iterations == res.rounds[-1][0] and res.iterations in schedule(640, 1e-5)
    energies = [e for _, e in res.rounds]
    assert res.energy == energies[-1]
    # more iterations never leave a worse layout than 10 did (SLIM decreases its energy)
    assert energies[-1] <= energies[0] + 1e-12
    fixed = unwrap_chart(m.V, m.F, backend, iterations=res.iterations)
    assert np.allclose(fixed.uv, res.uv, atol=1e-12) if backend == "blender" else fixed.energy == pytest.approx(res.energy, rel=1e-6)


def test_a_budget_too_small_to_converge_is_its_own_reason_and_keeps_its_layout():
    m = bent_strip(bend=2.5)
    with pytest.raises(NotConverged) as info:
        unwrap_chart(m.V, m.F, "blender", iterations=2, tolerance=1e-12, first_round=1)
    assert info.value.reason == "unwrap_not_converged"
    assert info.value.result.iterations == 2 and info.value.result.uv.shape == (len(m.V), 2)


def test_unconverged_islands_are_dropped_visibly_by_the_stage():
    import pandas as pd

    from artuv_bench.curate.split import island_row
    from artuv_bench.curate.unwrap import Unwrap
    from artuv_bench.geometry.islands import split_islands

    m = bent_strip(bend=2.5)
    split = pd.DataFrame([island_row("strip", 0, "", k, isl) for k, isl in enumerate(split_islands(m))])
    filt = pd.DataFrame({"island_id": split["island_id"], "status": "ok"})
    stage = Unwrap()
    hard = load_config(overrides={"unwrap": {"iterations": 2, "tolerance": 1e-15, "first_round": 1}})
    (row,) = stage.process({"split": split, "filter": filt}, hard).rows
    assert (row["status"], row["reason"]) == ("dropped", "unwrap_not_converged")
    assert row["iterations"] == 2 and len(row["uv_unwrap"]) == 2 * len(m.V) and not row["converged"]
    (row,) = stage.process({"split": split, "filter": filt}, load_config()).rows
    assert row["status"] == "ok" and row["converged"] and row["energy"] >= 4.0 and row["iterations"] >= 20


def test_placements():
    uv = np.array([[3.2, 5.1], [3.6, 5.1], [3.2, 5.3]])
    t = unit_tile(uv)
    assert np.allclose(t, uv - [3, 5])                   # whole tiles only
    b = unit_box(uv)
    assert b[:, 0].min() == pytest.approx(0) and b[:, 0].max() == pytest.approx(1)
    assert b[:, 1].max() - b[:, 1].min() == pytest.approx(0.5)  # aspect kept, centred
    with pytest.raises(ValueError, match="alignment"):
        placed(uv, uv, np.array([[0, 1, 2]]), "sideways", True)


def test_alignment_decides_whether_orientation_counts():
    m = bent_strip()
    V, F, UV = m.V, m.F, m.UV
    turned = UV @ rot(90).T * 3.0 + [4, -2]
    scores = {a: ssim_score(V, F, UV, turned, resolution=64, alignment=a)["ssim"]
              for a in ("none", "box", "translate_scale", "axis", "rotate")}
    assert scores["rotate"] == pytest.approx(1.0, abs=1e-6)   # Horn removes the quarter turn
    assert scores["axis"] == pytest.approx(1.0, abs=1e-6)     # so does a box-aligned quarter turn
    assert scores["translate_scale"] < 0.8 and scores["box"] < 0.8  # the others see it
    # shift and scale alone: every alignment but "none" sees identical layouts
    moved = UV * 0.5 + [7, 7]
    assert ssim_score(V, F, UV, moved, resolution=64, alignment="translate_scale")["ssim"] == pytest.approx(1.0)
    assert ssim_score(V, F, UV, moved, resolution=64, alignment="box")["ssim"] == pytest.approx(1.0)
    # the Horn fit is reported whatever the alignment
    s = ssim_score(V, F, UV, turned, resolution=64, alignment="none")
    assert abs(abs(s["rotation_deg"]) - 90) < 1e-6


def test_axis_alignment_grants_box_turns_but_not_other_angles():
    from artuv_bench.curate.score import box_angle

    P, F = grid(6, 2)
    P = P * [4.0, 1.0]                      # a long rectangle, axis-aligned
    assert abs(np.sin(2 * box_angle(P))) < 1e-9
    assert abs(np.sin(2 * (box_angle(P @ rot(30).T) + np.radians(30)))) < 1e-9
    V = np.c_[P, np.zeros(len(P))]
    tilted = P @ rot(30).T                 # the artist tilted the strip by 30 degrees
    s_axis = ssim_score(V, F, tilted, P, resolution=64, alignment="axis")["ssim"]
    s_rot = ssim_score(V, F, tilted, P, resolution=64, alignment="rotate")["ssim"]
    assert s_rot == pytest.approx(1.0, abs=1e-6) and s_axis < 0.8
    # an unwrap in any orientation matches an axis-aligned artist strip
    assert ssim_score(V, F, P, P @ rot(17).T, resolution=64, alignment="axis")["ssim"] == pytest.approx(1.0, abs=1e-6)


def test_style_both_is_the_mean_of_silhouette_and_normals():
    m = bent_strip()
    other = bent_strip(straightened=False)
    kw = dict(resolution=64)
    sil = ssim_score(m.V, m.F, m.UV, other.UV, style="silhouette", **kw)["ssim"]
    nor = ssim_score(m.V, m.F, m.UV, other.UV, style="normals", **kw)["ssim"]
    both = ssim_score(m.V, m.F, m.UV, other.UV, style="both", **kw)["ssim"]
    assert both == pytest.approx((sil + nor) / 2)
    with pytest.raises(ValueError, match="style"):
        ssim_score(m.V, m.F, m.UV, other.UV, style="wire", **kw)


def test_config_overrides_parse_toml_values():
    assert parse_override("unwrap.iterations=100") == ("unwrap", "iterations", 100)
    assert parse_override("score.alignment=none") == ("score", "alignment", "none")
    assert parse_override('score.style="both"') == ("score", "style", "both")
    assert parse_override("filter.drop_cross_island_overlap=true") == ("filter", "drop_cross_island_overlap", True)
    with pytest.raises(ValueError):
        parse_override("iterations=3")


def test_validate_names_the_kind_of_difference_and_whether_lscm_reproduces_it():
    import pandas as pd

    from artuv_bench.curate.split import island_row
    from artuv_bench.curate.validate import Validate
    from artuv_bench.geometry.islands import Island

    P, F = grid(8, 3)
    P = P * [3.0, 1.0]
    V = np.c_[P, 0.05 * P[:, 0] ** 2]       # a gently bent strip: LSCM is close to isometric
    ms = P.copy()                            # "Minimum Stretch": the flattened strip
    artists = {"turned": P @ rot(30).T, "stretched": P * [1.0, 2.5],
               "bent": np.c_[P[:, 0], P[:, 1] + 0.6 * np.sin(P[:, 0] * 2.0)]}
    split = pd.DataFrame([island_row(k, 0, "", 0, Island(V, F, uv, np.arange(len(F)))) for k, uv in artists.items()])
    unwrap = pd.DataFrame({"island_id": split["island_id"], "uv_unwrap": [ms.reshape(-1)] * 3})
    select = pd.DataFrame({"island_id": split["island_id"], "object_id": split["object_id"], "ssim": 0.7,
                           "status": "ok", "reason": "", "error": ""})
    cfg = load_config(overrides={"score": {"alignment": "axis", "resolution": 96}})
    rows = {r["object_id"]: r for r in Validate().process({"split": split, "unwrap": unwrap, "select": select}, cfg).rows}
    assert {k: r["difference"] for k, r in rows.items()} == {"turned": "orientation", "stretched": "scale", "bent": "shape"}
    assert abs(rows["turned"]["rotation_deg"]) == pytest.approx(30, abs=1e-6)
    # LSCM lays the strip along u: with the axis alignment it does not reproduce the artist's 30 degree tilt
    assert rows["turned"]["ssim_lscm"] < 0.8 and not rows["turned"]["reproduced_by_lscm"]
    cfg = load_config(overrides={"score": {"alignment": "rotate", "resolution": 96}})
    rows = {r["object_id"]: r for r in Validate().process({"split": split, "unwrap": unwrap, "select": select}, cfg).rows}
    assert rows["turned"]["reproduced_by_lscm"] and rows["turned"]["ssim_lscm"] > 0.95
    assert all(r["status"] == "ok" for r in rows.values())


def test_benchmark_test_objects_never_enter_the_curation(data, tmp_path):
    import shutil

    from artuv_bench.evaluation.benchmarks import artuv, excluded_objects
    from artuv_bench.curate.runner import curate

    test_mesh = artuv().meshes[0]
    other = next(r for r in __import__("artuv_bench.evaluation.benchmarks", fromlist=["x"])._artist_rows()
                 if r["sha256"] not in excluded_objects(["artuv"]))
    src = tmp_path / "src"
    src.mkdir()
    shutil.copy(data / test_mesh.file, src / "renamed_test_object.glb")   # a renamed copy is still caught
    shutil.copy(data / other["file"], src / "other.glb")
    out = tmp_path / "run"
    curate(src, out, load_config(overrides={"unwrap": {"iterations": 10, "tolerance": 0.0}}), progress=False)
    import pandas as pd
    ing = pd.read_parquet(out / "ingest").set_index("object_id")
    assert ing.loc["renamed_test_object.glb", "reason"] == "benchmark_test_object"
    assert ing.loc["renamed_test_object.glb", "status"] == "dropped"
    assert ing.loc["other.glb", "status"] == "ok"
    with pytest.raises(ValueError, match="unknown benchmark"):
        excluded_objects(["nope"])


def test_dataset_card_reports_yield_per_source_procedure_and_what_the_band_holds(tmp_path):
    import json

    from artuv_bench.curate.card import write_card
    from artuv_bench.curate.runner import curate
    from artuv_bench.io.embedded import write_embedded

    src = tmp_path / "src"
    write_embedded(src / "first")
    write_embedded(src / "second")        # the same objects again, as a second source folder
    cfg = load_config(overrides={"unwrap": {"iterations": 40, "tolerance": 1e-5}})
    out = tmp_path / "run"
    summary = curate(src, out, cfg, progress=False)
    card = write_card(out, summary, cfg, str(src))
    ys = {y["source"]: y for y in card["yields_by_source"]}
    assert set(ys) == {"first", "second"}
    strip = lambda y: {k: v for k, v in y.items() if k != "source"}  # noqa: E731
    assert strip(ys["first"]) == strip(ys["second"])                  # the same content, the same yield
    assert sum(y["kept"] for y in ys.values()) == card["final"]["islands"] > 0
    assert sum(y["objects"] for y in ys.values()) == summary["ingest"]["rows"]
    va = card["validation"]
    assert va["islands"] == card["final"]["islands"]
    assert sum(va["difference"].values()) == va["islands"]
    assert card["procedure"]["score"]["alignment"] == cfg["score"]["alignment"]
    uw = card["unwrap"]
    assert uw["converged"] + uw["not_converged"] <= uw["islands"] and sum(uw["iterations_counts"].values()) == uw["islands"]
    md = (out / "dataset_card.md").read_text()
    for heading in ("## Procedure", "## Yield per source", "## What the band holds"):
        assert heading in md
    assert json.loads((out / "dataset_card.json").read_text())["yields_by_source"] == card["yields_by_source"]


def test_island_fingerprint_finds_copies_up_to_translation_and_scale():
    from artuv_bench.curate.card import island_fingerprint

    P, F = grid(4, 3)
    V = np.c_[P, 0.1 * P[:, 0] ** 2]
    uv = P * [1.0, 0.7]
    a = island_fingerprint(V, F, uv)
    assert island_fingerprint(V * 3 + 5, F, uv * 0.25 + [2, 7]) == a       # an instance, another tile
    assert island_fingerprint(V, F, uv @ rot(90).T) != a                    # the artist turned this copy
    assert island_fingerprint(V, F, uv * [1.0, 1.2]) != a                   # or stretched it
