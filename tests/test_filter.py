import copy

import numpy as np
import pandas as pd

from artuv_bench.curate.filter import Filter
from artuv_bench.curate.split import island_row
from artuv_bench.geometry.islands import Island, split_islands
from artuv_bench.geometry.shapes import cube_six_islands, grid, mirrored_pair


def sheet(n=4, uv=None):
    P, F = grid(n)
    return Island(np.c_[P, 0.1 * P[:, 0] ** 2], F, P if uv is None else uv, np.arange(len(F)))


def run_filter(islands, cfg, object_id="obj"):
    rows = [island_row(object_id, 0, "prim", k, isl) for k, isl in enumerate(islands)]
    out = Filter().process({"split": pd.DataFrame(rows)}, cfg).rows
    return {r["island"]: r for r in out}


def test_every_filter_reason(cfg):
    P, F = grid(4)
    folded = P.copy()
    folded[5] = [1.2, 1.2]  # a fold: an interior vertex pushed past its neighbours
    annulus_keep = [i for i, f in enumerate(F) if not np.allclose(P[f].mean(0), [0.5, 0.5], atol=0.2)]
    nan_sheet = sheet()
    nan_sheet.V = nan_sheet.V.copy()
    nan_sheet.V[3, 0] = np.nan
    V5 = np.array([[0, 0, 0], [1, 0, 0], [0.5, 1, 0], [0.5, -1, 0], [0.5, 0, 1]], float)
    fan = Island(V5, np.array([[0, 1, 2], [1, 0, 3], [0, 1, 4]]), V5[:, :2] + V5[:, 2:] * [0.3, 0.7],
                 np.arange(3))
    big = sheet(25)
    islands = [
        sheet(),                                                            # 0 ok
        Island(sheet().V, F, np.zeros_like(P), np.arange(len(F))),          # 1 zero UV area
        nan_sheet,                                                          # 2 NaN
        split_islands(cube_six_islands())[0],                               # 3 fragment
        big,                                                                # 4 too large
        fan,                                                                # 5 non-manifold
        Island(sheet().V, F[annulus_keep], P, np.arange(len(annulus_keep))),  # 6 annulus
        sheet(uv=folded),                                                   # 7 folded
    ]
    for k, isl in enumerate(islands):  # place islands apart in UV: no cross-island overlap here
        isl.UV = isl.UV + [3.0 * k, 0.0]
    got = run_filter(islands, cfg)
    reasons = [got[k]["reason"] for k in range(len(islands))]
    assert reasons == ["", "degenerate", "degenerate", "fragment", "too_large", "non_manifold", "not_disk",
                       "uv_overlap"]
    assert got[1]["error"] == "zero UV area" and got[2]["error"] == "non-finite position or UV"
    assert got[0]["status"] == "ok" and all(got[k]["status"] == "dropped" for k in range(1, 8))
    assert got[7]["n_folded"] > 0 and got[7]["overlap_pairs"] > 0
    assert got[0]["n_folded"] == 0 and got[0]["overlap_pairs"] == 0 and got[0]["cross_overlap_islands"] == 0


def test_thresholds_come_from_config(cfg):
    c = copy.deepcopy(cfg)
    c["filter"]["min_vertices"] = 30
    assert run_filter([sheet()], c)[0]["reason"] == "fragment"  # 25 vertices
    c["filter"]["min_vertices"], c["filter"]["max_vertices"] = 5, 25
    assert run_filter([sheet()], c)[0]["reason"] == "too_large"


def test_mirrored_island_overlap_is_flagged_and_optionally_dropped(cfg):
    islands = split_islands(mirrored_pair(4))
    got = run_filter(islands, cfg)
    assert [got[k]["status"] for k in (0, 1)] == ["ok", "ok"]  # a mirrored island is not a fold
    assert got[0]["cross_overlap_islands"] == got[1]["cross_overlap_islands"] == 1
    assert np.isclose(got[0]["cross_overlap_area"], 1.0)
    c = copy.deepcopy(cfg)
    c["filter"]["drop_cross_island_overlap"] = True
    got = run_filter(islands, c)
    assert [got[k]["reason"] for k in (0, 1)] == ["overlaps_other_island"] * 2


def test_islands_of_different_primitives_do_not_overlap_each_other(cfg):
    a, b = split_islands(mirrored_pair(4))
    rows = [island_row("obj", 0, "p0", 0, a), island_row("obj", 1, "p1", 0, b)]
    out = Filter().process({"split": pd.DataFrame(rows)}, cfg).rows
    assert [r["cross_overlap_islands"] for r in out] == [0, 0]


def test_whole_objects_with_overlapping_islands_are_dropped_when_asked(cfg):
    pair = split_islands(mirrored_pair(4))
    rows = [island_row("overlapping", 0, "p", k, isl) for k, isl in enumerate(pair)]
    # a third island of the same object that overlaps nothing, and a clean object
    rows.append(island_row("overlapping", 1, "q", 0, sheet()))
    rows.append(island_row("clean", 0, "p", 0, sheet()))
    split = pd.DataFrame(rows)
    out = {(r["object_id"], r["primitive"], r["island"]): r for r in Filter().process({"split": split}, cfg).rows}
    assert all(r["status"] == "ok" for r in out.values())  # off by default
    c = copy.deepcopy(cfg)
    c["filter"]["drop_overlapping_objects"] = True
    out = {(r["object_id"], r["primitive"], r["island"]): r for r in Filter().process({"split": split}, c).rows}
    assert {k: r["reason"] for k, r in out.items()} == {
        ("overlapping", 0, 0): "object_overlap", ("overlapping", 0, 1): "object_overlap",
        ("overlapping", 1, 0): "object_overlap", ("clean", 0, 0): ""}


def test_cross_overlap_is_measured_for_candidate_islands_against_every_island(cfg):
    # a candidate sheet, and a one-triangle fragment lying on it: the sheet's overlap with the
    # fragment counts; the fragment itself (dropped anyway) is not measured (-1)
    P, F = grid(4)
    tiny = Island(np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0.0]]), np.array([[0, 1, 2]]),
                  np.array([[0.1, 0.1], [0.5, 0.1], [0.1, 0.5]]), np.arange(1))
    got = run_filter([sheet(), tiny, tiny], cfg)
    assert got[0]["status"] == "ok" and got[0]["cross_overlap_islands"] == 2
    assert np.isclose(got[0]["cross_overlap_area"], 2 * 0.08)
    assert [got[k]["reason"] for k in (1, 2)] == ["fragment", "fragment"]
    assert [got[k]["cross_overlap_islands"] for k in (1, 2)] == [-1, -1]
