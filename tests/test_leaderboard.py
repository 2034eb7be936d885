"""Leaderboard generation from a tiny synthetic results folder with known values."""
import json
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow as pa
import pytest

from artuv_bench.evaluation.evaluate import RESULT_SCHEMA
from artuv_bench.publish.leaderboard import MISSING, aggregate, build, load_results, per_mesh


def write_results(root: Path, method: str, values: dict, failed: dict | None = None, bench="fam", version="1"):
    """values: mesh -> {metric: value}; failed: mesh -> reason."""
    cfg = f"cfg{method}"
    folder = root / bench / method / cfg
    folder.mkdir(parents=True)
    base = dict(method=method, method_version="v1", benchmark=bench, benchmark_version=version,
                seam_provider="", packer="xatlas", config=cfg, detail="")
    for mesh, metrics in values.items():
        rows = [{**base, "mesh": mesh, "metric": k, "value": float(v), "status": "ok", "reason": ""}
                for k, v in metrics.items()]
        pa.parquet.write_table(pa.Table.from_pylist(rows, schema=RESULT_SCHEMA), folder / f"{mesh}.parquet")
    for mesh, reason in (failed or {}).items():
        rows = [{**base, "mesh": mesh, "metric": "failed", "value": float("nan"), "status": "failed", "reason": reason}]
        pa.parquet.write_table(pa.Table.from_pylist(rows, schema=RESULT_SCHEMA), folder / f"{mesh}.parquet")
    rec = {"benchmark": {"name": bench, "version": version, "protocol": "full",
                         "mesh_sha256": {m: "ab" * 32 for m in list(values) + list(failed or {})}},
           "method": {"name": method, "version": "v1"}, "config_fingerprint": cfg, "git_commit": "deadbeef" * 5,
           "started": "2026-12-13T00:00:00Z", "packer": {"packer": "xatlas"},
           "machine": {"processor": "cpu", "cpus": 2}}
    (folder / "_run.json").write_text(json.dumps(rec))


import pyarrow.parquet  # noqa: E402  (pa.parquet above)


@pytest.fixture
def results(tmp_path):
    root = tmp_path / "results"
    write_results(root, "a", {"bunny": {"distortion": 1.0, "runtime_s": 2.0, "fragments": 3},
                              "cow": {"distortion": 3.0, "runtime_s": 4.0, "fragments": 5},
                              "spot": {"distortion": 8.0, "runtime_s": 6.0, "fragments": 1}})
    write_results(root, "b", {"bunny": {"distortion": 2.0, "runtime_s": 1.0},
                              "cow": {"distortion": 2.0, "runtime_s": 1.0}}, failed={"spot": "timeout"})
    write_results(root, "c", {"bunny": {"distortion": 0.5, "runtime_s": 9.0, "fragments": 7},
                              "cow": {"distortion": 0.5, "runtime_s": 9.0, "fragments": 7},
                              "spot": {"distortion": 0.5, "runtime_s": 9.0, "fragments": 7}})
    return root


def test_aggregates_ranks_means_medians_and_missing(results):
    df = load_results(results)
    agg = aggregate(df, "fam", ["distortion", "runtime_s", "fragments"]).set_index("entry")
    assert agg.loc["a", "distortion_mean"] == pytest.approx(4.0) and agg.loc["a", "distortion_median"] == 3.0
    assert agg.loc["b", "distortion_mean"] == 2.0 and agg.loc["b", "n_failed"] == 1 and agg.loc["b", "n_ok"] == 2
    assert agg.loc["c", "distortion_mean"] == 0.5
    # lower distortion is better: c, b, a
    assert agg["rank"].to_dict() == {"c": 1.0, "b": 2.0, "a": 3.0}
    # b never reported fragments: missing, not zero
    assert np.isnan(agg.loc["b", "fragments_mean"]) and agg.loc["b", "fragments_n"] == 0


def test_main_metric_comes_from_the_benchmark_and_the_registry(results):
    from artuv_bench.publish.leaderboard import main_metric
    assert main_metric("fam") == "distortion" and main_metric("artuv") == "distortion_scale_free"
    runs = {("custom", "m", "c"): {"benchmark": {"main_metric": "utilization"}}}
    assert main_metric("custom", runs) == "utilization"
    with pytest.raises(ValueError, match="not in the metric registry"):
        main_metric("custom", {("custom", "m", "c"): {"benchmark": {"main_metric": "prettiness"}}})


def test_given_seams_benchmark_ranks_own_chart_methods_apart(tmp_path):
    root = tmp_path / "results"
    write_results(root, "given1", {"x": {"distortion_scale_free": 0.2}, "y": {"distortion_scale_free": 0.3}}, bench="artuv")
    write_results(root, "given2", {"x": {"distortion_scale_free": 0.1}, "y": {"distortion_scale_free": 0.2}}, bench="artuv")
    write_results(root, "full", {"x": {"distortion_scale_free": 0.01}, "y": {"distortion_scale_free": 0.02}}, bench="artuv")
    for m in ("given1", "given2"):                   # these took the artist's seams
        for p in (root / "artuv" / m).rglob("*.parquet"):
            t = pd.read_parquet(p)
            t["seam_provider"] = "artist"
            pa.parquet.write_table(pa.Table.from_pandas(t, schema=RESULT_SCHEMA, preserve_index=False), p)
    agg = aggregate(load_results(root), "artuv", ["distortion_scale_free"]).set_index("entry")
    assert agg.loc["full", "protocol"] == "own charts" and agg.loc["full", "rank"] == 1
    assert agg.loc["given2", "rank"] == 1 and agg.loc["given1", "rank"] == 2   # ranked within their protocol
    md = build(root, tmp_path / "lb", report=False)["artuv"].read_text()
    assert "### Medians, own charts" in md and "### Medians, given seams" in md


def test_per_mesh_table_shows_failures(results):
    t = per_mesh(load_results(results), "fam", "distortion")
    assert t.loc["spot", "b"] == "failed: timeout"
    assert t.loc["cow", "a"] == 3.0 and list(t.index) == ["bunny", "cow", "spot"]


def test_markdown_csv_parquet_and_reported_rows_kept_apart(results, tmp_path):
    out = tmp_path / "lb"
    written = build(results, out, report=False)
    md = written["fam"].read_text()
    # columns: distortion (the main metric), distortion_scale_free, runtime_s, runtime_total_s, fragments, ...:
    # the median [95% bootstrap interval], then the same with means; ranked by the median
    M = MISSING
    assert f"| 1 | c | v1 | - | 3 / 0 | 0.5 [0.5, 0.5] | {M} | 9 [9, 9] | {M} | 7 [7, 7] | {M} |" in md
    assert f"| 2 | b | v1 | - | 2 / 1 | 2 [2, 2] | {M} | 1 [1, 1] | {M} | {M} | {M} |" in md
    # a's median interval over (1, 3, 8) reaches b's 2: the rank says the two are not separated
    assert f"| 3 ≈ | a | v1 | - | 3 / 0 | 3 [1, 8] |" in md
    assert "### Means" in md and f"| 3 ≈ | a | v1 | - | 3 / 0 | 4 [1, 8] |" in md
    assert "own charts" not in md                # one protocol (full): no split
    # pairwise on the main metric: c (0.5 everywhere) against a (1, 3, 8): better on all 3 meshes,
    # effect +1, exact two-sided p = 2/8
    assert "## Pairwise on `distortion`" in md
    row_c = next(line for line in md.splitlines() if line.startswith("| c | ·"))
    assert "1 (p 0.25)" in row_c
    assert "failed: timeout" in md
    assert "## Reported in the paper, not run here" in md and "| XAtlas | 9.44 | 80.4 | 1292 |" in md
    assert "| bunny | 1 | 2 | 0.5 | 61.83 | 16.84 | 7.33 | 58.19 |" in md  # per mesh: ours, then reported
    assert "make leaderboards" in md and "deadbeef" in md
    tab = pd.read_parquet(out / "fam.parquet")
    ours, rep = tab[tab.source == "ours"], tab[tab.source != "ours"]
    assert set(rep.source) == {"reported in the paper, not run here"} and set(rep.entry) == {"XAtlas", "Nuvo", "FAM", "ArtUV"}
    assert set(ours.entry) == {"a", "b", "c"}  # the paper's rows never enter our aggregates
    assert ours[(ours.entry == "a") & (ours.metric == "distortion")]["mean"].item() == pytest.approx(4.0)
    assert pd.read_csv(out / "fam.csv").shape == tab.shape


CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")


@pytest.mark.skipif(CHROMIUM is None, reason="Debian's chromium is not installed (apt-get install chromium)")
def test_report_loads_in_headless_chromium(tmp_path, monkeypatch):
    from artuv_bench.evaluation.benchmarks import custom
    from artuv_bench.evaluation.evaluate import EvalConfig, evaluate
    from artuv_bench.geometry.shapes import bent_strip, cylinder_three_islands
    from artuv_bench.io.writers import save

    folder = tmp_path / "meshes"
    save(cylinder_three_islands(16), folder / "cyl.obj")
    save(bent_strip(), folder / "strip.glb")
    res = tmp_path / "results"
    for m in ("xatlas", "tests.plugins:Crash"):
        evaluate(EvalConfig(m, custom(folder), None, out=res, timeout=60), progress=False)
    out = tmp_path / "lb"
    (tmp_path / "gal").mkdir()
    (tmp_path / "gal" / "index.html").write_text("<html></html>")
    build(res, out, gallery=tmp_path / "gal" / "index.html")
    index = out / "report" / "index.html"
    assert "custom.html" in index.read_text() and "../../gal/index.html" in index.read_text()
    page = out / "report" / "custom.html"
    text = page.read_text()
    thumbs = [s.split("'")[0] for s in text.split("src='")[1:] if "_thumb.png" in s.split("'")[0]]
    assert len(thumbs) == 2 * 3  # 2 meshes x 3 views for xatlas (the crash has none)
    fulls = [s.split("'")[0] for s in text.split("data-full='")[1:]]
    assert len(fulls) == 6 and all((page.parent / p).is_file() for p in thumbs + fulls)
    from PIL import Image
    assert Image.open(page.parent / fulls[0]).size == (1024, 1024)
    assert "failed: crashed" in text and "<tr data-mesh='cyl'>" in text and "data-utilization=" in text
    zoom_id = text.split("<img class='t v layout' id='")[1].split("'")[0]

    def shot(url, name):
        png = tmp_path / name
        cmd = [CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
               "--disable-background-networking", "--disable-component-update", "--disable-sync",
               f"--user-data-dir={tmp_path / 'profile'}", f"--screenshot={png}", "--window-size=1200,1200",
               "--virtual-time-budget=3000", url]
        subprocess.run(cmd, capture_output=True, timeout=120)
        return np.asarray(Image.open(png).convert("L"), dtype=float)

    grid = shot(page.as_uri(), "grid.png")
    assert grid.std() > 5 and (grid < 128).mean() > 0.001  # not blank: text and pictures were drawn
    # the enlarged view, opened from the address: a dark backdrop with the 1024 px picture on it
    big = shot(page.as_uri() + f"#view=layout&zoom={zoom_id}", "zoom.png")
    assert (big < 40).mean() > 0.2 and (big > 200).mean() > 0.2 and (grid < 40).mean() < 0.1


def test_a_rebuilt_report_drops_pictures_no_page_refers_to(tmp_path):
    """Pictures of a configuration that is gone from the results are deleted when the report is built
    again; the pictures the pages show, and files outside the benchmarks' folders, stay."""
    from artuv_bench.evaluation.benchmarks import custom
    from artuv_bench.evaluation.evaluate import EvalConfig, evaluate
    from artuv_bench.geometry.shapes import cylinder_three_islands
    from artuv_bench.io.writers import save

    folder = tmp_path / "meshes"
    save(cylinder_three_islands(16), folder / "cyl.obj")
    res = tmp_path / "results"
    evaluate(EvalConfig("xatlas", custom(folder), None, out=res, timeout=60), progress=False)
    out = tmp_path / "lb"
    build(res, out)
    report = out / "report"
    shown = sorted(p.relative_to(report) for p in report.rglob("*.png"))
    assert len(shown) == 1 + 3 * 2  # the summary plot, 3 views x (thumbnail, full size)
    stale = report / "custom" / "cyl" / "xatlas__seams__-__000000_layout_full.png"
    stale.write_bytes((report / shown[-1]).read_bytes())
    (report / "custom" / "old-mesh").mkdir()
    (report / "custom" / "old-mesh" / "x_thumb.png").write_bytes(b"png")
    (report / "notes.png").write_bytes(b"mine")
    build(res, out)
    assert not stale.exists() and not (report / "custom" / "old-mesh").exists()
    assert (report / "notes.png").exists()
    assert sorted(p.relative_to(report) for p in (report / "custom").rglob("*.png")) == \
        [p for p in shown if p.parts[0] == "custom"]
    page = (report / "custom.html").read_text()
    assert all((report / src).is_file() for src in
               [s.split("'")[0] for s in page.split("src='")[1:]] + [s.split("'")[0] for s in page.split("data-full='")[1:]])


def test_paired_comparison_of_a_method_against_its_initialisation(tmp_path):
    from artuv_bench.publish.leaderboard import paired
    root = tmp_path / "results"
    write_results(root, "artuv", {"m1": {"ssim_artist": 0.9, "distortion": 1.0, "artuv_fallback_charts": 2},
                                  "m2": {"ssim_artist": 0.5, "distortion": 3.0, "artuv_fallback_charts": 1},
                                  "m3": {"ssim_artist": 0.7, "distortion": 2.0, "artuv_fallback_charts": 0}},
                  bench="artuv")
    write_results(root, "blender-minstretch", {"m1": {"ssim_artist": 0.8, "distortion": 2.0},
                                               "m2": {"ssim_artist": 0.6, "distortion": 3.0}},
                  failed={"m3": "timeout"}, bench="artuv")
    df = load_results(root)
    t = paired(df, "artuv", "artuv", "blender-minstretch", ["ssim_artist", "distortion"]).set_index("metric")
    # only m1 and m2 are paired; ssim: +0.1 (better), -0.1 (worse); distortion: -1 (better), 0 (equal)
    assert t.loc["ssim_artist", "n"] == 2 and t.loc["ssim_artist", "mean_difference"] == pytest.approx(0.0)
    assert (t.loc["ssim_artist", "better"], t.loc["ssim_artist", "worse"], t.loc["ssim_artist", "equal"]) == (1, 1, 0)
    assert t.loc["distortion", "mean_difference"] == pytest.approx(-0.5)
    assert (t.loc["distortion", "better"], t.loc["distortion", "worse"], t.loc["distortion", "equal"]) == (1, 0, 1)
    build(root, tmp_path / "lb", report=False)
    md = (tmp_path / "lb" / "artuv.md").read_text()
    assert "`artuv` against its initialisation `blender-minstretch`" in md
    assert "Charts over all meshes: fallback_charts 3." in md
    # by band of the initialisation's ssim_artist: m1 (0.8) is in "0.8 to 0.95", m2 (0.6) "below 0.8"
    from artuv_bench.publish.leaderboard import paired_by_band
    b = paired_by_band(df, "artuv", "artuv", "blender-minstretch", ["ssim_artist"]).set_index("band")
    assert set(b.index) == {"below 0.8", "0.8 to 0.95"}
    assert (b.loc["below 0.8", "n"], b.loc["below 0.8", "worse"]) == (1, 1)
    assert (b.loc["0.8 to 0.95", "n"], b.loc["0.8 to 0.95", "better"]) == (1, 1)
    assert "By how far `blender-minstretch` was from the artist" in md


def test_published_paths_are_relative_to_the_data_root_or_the_repo(tmp_path):
    from artuv_bench.publish.perfdoc import relative_paths

    repo, data = tmp_path / "repo", tmp_path / "shared" / "data"
    (repo / "runs").mkdir(parents=True)
    data.mkdir(parents=True)
    text = (f"Corpus: `{data}/artist` (817 objects); check `{repo}/runs/x` and `{tmp_path}/elsewhere/run`; "
            "units 1/2 and ratio 3/4 and $ARTUV_BENCH_DATA/fam stay as they are.")
    out = relative_paths(text, repo=repo, data_root=str(data))
    assert "Corpus: `$ARTUV_BENCH_DATA/artist`" in out and "check `runs/x`" in out and "`../elsewhere/run`" in out
    assert "units 1/2 and ratio 3/4 and $ARTUV_BENCH_DATA/fam stay" in out and str(tmp_path) not in out
