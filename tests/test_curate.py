"""End-to-end curation on a corpus built in code: bad inputs, resume, determinism, backends."""
import copy
import shutil
from pathlib import Path

import pandas as pd
import pyarrow.parquet as pq
import pytest

from artuv_bench.curate import runner
from artuv_bench.curate.card import write_card
from artuv_bench.curate.unwrap import Unwrap
from artuv_bench.geometry.shapes import bent_strip, cube_six_islands, cylinder_three_islands, mirrored_pair
from artuv_bench.io.writers import save

BAD = {
    "bad/truncated.glb": "load_error",
    "bad/missing_bin/cyl.gltf": "missing_dependency",
    "bad/no_uv.off": "no_uv",
    "bad/nan.obj": "non_finite_vertices",
    "bad/empty.obj": "empty",
    "bad/out_of_range.obj": "index_out_of_range",
    "bad/zero_bytes.glb": "empty_file",
}


def make_corpus(root: Path) -> Path:
    save(bent_strip(), root / "strip.glb")
    save(bent_strip(24, 6, 2.5), root / "strip_wide.ply")
    save(cylinder_three_islands(), root / "cyl.obj")
    save(cylinder_three_islands(16), root / "cyl16.gltf")
    save(mirrored_pair(), root / "mirrored.glb")
    save(cube_six_islands(), root / "cube6.glb")
    bad = root / "bad"
    glb = (root / "strip.glb").read_bytes()
    bad.mkdir()
    (bad / "truncated.glb").write_bytes(glb[: len(glb) // 2])
    (bad / "zero_bytes.glb").write_bytes(b"")
    save(cylinder_three_islands(), bad / "missing_bin" / "cyl.gltf")
    next((bad / "missing_bin").glob("*.bin")).unlink()
    save(cylinder_three_islands(), bad / "no_uv.off")
    tri = "v 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nvt 1 0\nvt 0 1\n"
    (bad / "nan.obj").write_text(tri.replace("v 0 0 0", "v nan 0 0") + "f 1/1 2/2 3/3\n")
    (bad / "empty.obj").write_text("v 0 0 0\nv 1 0 0\n")
    (bad / "out_of_range.obj").write_text(tri + "f 1/1 2/2 99/3\n")
    return root


# fixtures ``corpus`` (make_corpus), ``small_cfg`` and ``reference`` (its one-job curation): conftest.py,
# shared with test_backends.py so the reference curation runs once per session


def tables(out: Path) -> dict[str, bytes]:
    """Every row-table part, by relative path, as bytes."""
    return {str(p.relative_to(out)): p.read_bytes() for p in sorted(out.glob("*/part-*.parquet"))}


def test_bad_inputs_get_rows_with_reasons_and_the_run_goes_on(reference, corpus):
    out, summary = reference
    ingest = pd.read_parquet(out / "ingest").set_index("object_id")
    for oid, reason in BAD.items():
        assert ingest.loc[oid, "reason"] == reason, oid
        assert ingest.loc[oid, "status"] in ("error", "dropped")
    assert ingest.loc["bad/no_uv.off", "status"] == "dropped"
    assert ingest.loc["bad/truncated.glb", "error"]
    # every file has a row: the glTF buffers, the OBJ's .mtl and texture are dropped as companions
    companions = ingest[ingest.reason == "companion_file"]
    assert set(companions["format"]) == {"bin", "mtl", "png"} and (companions.status == "dropped").all()
    assert len(ingest) == sum(1 for p in corpus.rglob("*") if p.is_file())
    good = ingest[~ingest.index.str.startswith("bad/") & (ingest.reason != "companion_file")]
    assert (good["status"] == "ok").all() and len(good) == 6
    assert set(good["format"]) == {"glb", "ply", "obj", "gltf"}
    assert "import_seconds" not in ingest  # Blender import times live in ingest/_timings/
    assert summary["ingest"]["status"] == {"ok": 6, "error": 6, "dropped": 1 + len(companions)}
    assert sum(summary["ingest"]["reasons"].values()) == len(BAD) + len(companions)
    # every good object reached the dataset tables; islands are accounted for at every stage
    split = pd.read_parquet(out / "split")
    assert split.groupby("object_id").size().to_dict() == {
        "cube6.glb": 6, "cyl.obj": 3, "cyl16.gltf": 3, "mirrored.glb": 2, "strip.glb": 1, "strip_wide.ply": 1}
    filt = pd.read_parquet(out / "filter")
    assert len(filt) == len(split)
    assert (filt.set_index("island_id").loc[split[split.object_id == "cube6.glb"].island_id, "reason"]
            == "fragment").all()
    unwrap = pd.read_parquet(out / "unwrap")
    assert set(unwrap.island_id) == set(filt[filt.status == "ok"].island_id)
    assert (unwrap.status == "ok").all()
    score = pd.read_parquet(out / "score")
    sel = pd.read_parquet(out / "select")
    assert len(score) == len(sel) == len(unwrap)
    assert score.ssim.between(-1, 1).all()
    data = pd.read_parquet(out / "dataset")
    assert set(data.island_id) == set(sel[sel.status == "ok"].island_id)
    assert data.ssim.between(0.5, 0.8).all()


def test_dataset_card_counts_every_stage(reference, small_cfg):
    out, summary = reference
    card = write_card(out, summary, small_cfg, "corpus")
    assert card["stages"]["ingest"]["dropped_by_reason"]["no_uv"] == 1
    assert card["stages"]["filter"]["dropped_by_reason"]["fragment"] == 6
    assert (out / "island_vertex_histogram.png").stat().st_size > 1000
    md = (out / "dataset_card.md").read_text()
    assert "| filter | islands |" in md and "fragment: 6" in md


def test_rerun_resumes_without_redoing_anything(reference, corpus, small_cfg, tmp_path):
    out = tmp_path / "copy"
    shutil.copytree(reference[0], out)
    before = {p: p.stat().st_mtime_ns for p in out.glob("*/part-*.parquet")}
    summary = runner.curate(corpus, out, small_cfg, progress=False)
    assert all(s["shards_run"] == 0 for s in summary.values())
    assert {p: p.stat().st_mtime_ns for p in out.glob("*/part-*.parquet")} == before


def test_interrupted_run_resumes_to_the_same_tables(reference, corpus, small_cfg, tmp_path, monkeypatch):
    out = tmp_path / "interrupted"
    real = Unwrap.process
    calls = {"n": 0}

    def dying(self, inputs, cfg):
        calls["n"] += 1
        if calls["n"] == 2:
            raise KeyboardInterrupt("simulated interruption in the middle of the unwrap stage")
        return real(self, inputs, cfg)

    monkeypatch.setattr(Unwrap, "process", dying)
    with pytest.raises(KeyboardInterrupt):
        runner.curate(corpus, out, small_cfg, progress=False)
    monkeypatch.setattr(Unwrap, "process", real)
    assert not (out / "score").exists()
    (out / "unwrap" / ".part-00002.parquet.x.tmp").write_bytes(b"half-written")  # a crash leftover
    summary = runner.curate(corpus, out, small_cfg, progress=False)
    assert summary["ingest"]["shards_run"] == 0 and summary["unwrap"]["shards_run"] == summary["unwrap"]["shards"] - 1
    assert tables(out) == tables(reference[0])
    assert not list((out / "unwrap").glob("*.tmp"))


def test_a_changed_config_redoes_only_downstream_stages(reference, corpus, small_cfg, tmp_path):
    out = tmp_path / "changed"
    shutil.copytree(reference[0], out)
    cfg = copy.deepcopy(small_cfg)
    cfg["select"]["ssim_max"] = 0.99
    summary = runner.curate(corpus, out, cfg, progress=False)
    assert [summary[s]["shards_run"] for s in ("ingest", "split", "filter", "unwrap", "score")] == [0] * 5
    assert summary["select"]["shards_run"] == summary["select"]["shards"]


def test_two_jobs_give_byte_identical_tables(reference, corpus, small_cfg, tmp_path):
    out = tmp_path / "jobs2"
    runner.curate(corpus, out, small_cfg, jobs=2, progress=False)
    assert tables(out) == tables(reference[0])


def test_force_redoes_everything_with_the_same_result(reference, corpus, small_cfg, tmp_path):
    out = tmp_path / "force"
    shutil.copytree(reference[0], out)
    summary = runner.curate(corpus, out, small_cfg, force=True, progress=False)
    assert all(s["shards_run"] == s["shards"] for s in summary.values())
    assert tables(out) == tables(reference[0])


def test_slim_backend_runs_the_same_pipeline(corpus, small_cfg, tmp_path):
    cfg = copy.deepcopy(small_cfg)
    cfg["unwrap"]["backend"] = "slim"
    out = tmp_path / "slim"
    runner.curate(corpus, out, cfg, progress=False)
    unwrap = pd.read_parquet(out / "unwrap")
    assert (unwrap.backend == "slim").all() and (unwrap.status == "ok").all()
    timing = pq.read_table(next((out / "unwrap" / "_timings").glob("*.parquet"))).to_pandas()
    assert (timing.call_seconds > 0).all() and (timing.seconds >= timing.call_seconds).all()


def test_batched_unwrap_redoes_only_the_unwrap_and_after(reference, corpus, small_cfg, tmp_path):
    out = tmp_path / "batched"
    shutil.copytree(reference[0], out)
    cfg = copy.deepcopy(small_cfg)
    cfg["unwrap"]["batch"] = True
    summary = runner.curate(corpus, out, cfg, progress=False)
    assert [summary[s]["shards_run"] for s in ("ingest", "split", "filter")] == [0, 0, 0]
    assert summary["unwrap"]["shards_run"] == summary["unwrap"]["shards"]
    ref = pd.read_parquet(reference[0] / "unwrap").set_index("island_id")
    got = pd.read_parquet(out / "unwrap").set_index("island_id")
    assert list(got.index) == list(ref.index)
    assert (got[["status", "reason", "iterations", "converged"]] == ref[["status", "reason", "iterations",
                                                                         "converged"]]).all().all()
    batches = pd.read_parquet(out / "unwrap" / "_batches")
    timing = pd.read_parquet(out / "unwrap" / "_timings")
    assert len(batches) and (batches.islands >= 1).all() and set(batches.iterations) <= {10, 20, 40, 80, 160, 320, 640}
    # per-island times are shares of the calls: they add up to the calls' time
    assert timing.call_seconds.sum() == pytest.approx(batches.call_seconds.sum())
    assert set(timing.row_id) == set(got.index)


def test_the_batch_key_at_false_leaves_old_fingerprints_alone(small_cfg):
    cfg = copy.deepcopy(small_cfg)
    old = copy.deepcopy(cfg)
    del old["unwrap"]["batch"]  # a config from before the key existed
    assert runner._plan(cfg, ["s0"]) == runner._plan(old, ["s0"])
    cfg["unwrap"]["batch"] = True
    assert runner._plan(cfg, ["s0"])["unwrap"] != runner._plan(old, ["s0"])["unwrap"]
    assert runner._plan(cfg, ["s0"])["filter"] == runner._plan(old, ["s0"])["filter"]
