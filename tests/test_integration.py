"""Curation on real artist meshes from the data root (../shared/data; skipped when absent)."""
import csv
import shutil
from pathlib import Path

import pandas as pd
import pytest

from artuv_bench.evaluation.benchmarks import artuv_test_objects
from artuv_bench.curate import runner
from artuv_bench.curate.score import Score
from artuv_bench.geometry.islands import split_islands
from artuv_bench.io.loaders import FORMATS, load_object

pytestmark = pytest.mark.integration


def manifest(data):
    with open(data / "MANIFEST.csv", newline="") as fh:
        return [r for r in csv.DictReader(fh) if r["role"] == "mesh" and r["file"].startswith("artist/")]


def _island_count_mismatches(data, cfg, rows):
    tol = cfg["split"]["uv_tolerance"]
    wrong = []
    for r in rows:
        prims = load_object(data / r["file"], clean=False)
        n = sum(len(split_islands(p, 0.0, tol)) for p in prims if p.has_uv)
        if n != int(r["uv_islands"]):
            wrong.append((r["file"], n, r["uv_islands"]))
    return wrong


def test_island_counts_match_the_manifest_on_a_sample_of_artist_meshes(data, cfg):
    """MANIFEST.csv counts islands on the raw file (no face clean-up): so do we here.  Every 16th
    artist mesh (about 50, every format); the whole corpus is ``make test-corpus``."""
    rows = manifest(data)
    assert len(rows) > 800
    assert _island_count_mismatches(data, cfg, rows[::16]) == []


@pytest.mark.corpus
def test_island_counts_match_the_manifest_for_every_artist_mesh(data, cfg):
    rows = manifest(data)
    assert len(rows) > 800
    assert _island_count_mismatches(data, cfg, rows) == []


@pytest.fixture(scope="module")
def corpus(data, tmp_path_factory):
    """~30 base meshes (every 27th) and every misc model, linked (not copied) into one folder."""
    rows = manifest(data)
    base = sorted(r["file"] for r in rows if "/base-meshes/" in r["file"])[::27]
    misc = sorted(r["file"] for r in rows if "/misc/" in r["file"])
    root = tmp_path_factory.mktemp("real")
    for f in base + misc:
        src = data / f
        if f.endswith(".gltf") or f.endswith(".obj"):  # keep buffers and materials beside the file
            dst = root / src.parent.name
            if not dst.exists():
                dst.symlink_to(src.parent, target_is_directory=True)
        else:
            (root / src.name).symlink_to(src)
    return root, {f: r for r in rows for f in [r["file"]] if f in base + misc}


@pytest.fixture(scope="module")
def fast_cfg():
    """The pipeline with Minimum Stretch at a fixed 10 iterations (the default before it ran to convergence).

    Converged unwrapping (640-iteration budget, tolerance 1e-5) made the two curations below take
    ~75 s and ~80 s instead of ~15 s and ~10 s on two loaded cores (and dropped ~95 islands as
    unwrap_not_converged); these tests check the stages' plumbing on real files, not the solver's
    convergence (tests/test_convergence_scoring.py does that).
    """
    from artuv_bench.config import PIPELINES, load_config
    return load_config(PIPELINES / "artuv200k.toml", {"unwrap": {"iterations": 10, "tolerance": 0}})


@pytest.fixture(scope="module")
def curated(corpus, data, fast_cfg, tmp_path_factory):
    root, _ = corpus
    out = tmp_path_factory.mktemp("curated")
    summary = runner.curate(root, out, fast_cfg, jobs=2, manifest=data / "MANIFEST.csv", progress=False)
    return out, summary


def test_real_corpus_end_to_end(curated, corpus, data):
    out, summary = curated
    _, rows = corpus
    everything = pd.read_parquet(out / "ingest")
    assert everything.sha256_verified.all()  # every file (models and the rest) checked against the manifest's sha256
    assert everything.object_id.is_unique
    # one row per model file; the artuv benchmark's test objects among them are dropped, the rest load
    models = everything[everything.format.isin(set(FORMATS.values()))]
    assert len(models) == len(rows) and set(models.format) == {"glb", "gltf", "obj"}
    test_objects = {f.split("/")[-1] for f, r in rows.items() if r["sha256"] in artuv_test_objects()}
    assert test_objects  # the corpus holds some (checkmark.glb, painting_frame_10.glb), so the rule is exercised
    held_out = models[models.reason == "benchmark_test_object"]
    assert set(held_out.object_id.str.split("/").str[-1]) == test_objects
    assert (held_out.status == "dropped").all() and held_out.sha256.isin(artuv_test_objects()).all()
    ingest = models[~models.object_id.isin(held_out.object_id)]
    assert (ingest.status == "ok").all()
    # the linked folders' other files (READMEs, .mtl, .bin) each get a row, dropped with why
    with open(data / "MANIFEST.csv", newline="") as fh:
        role_of = {r["file"]: r["role"] for r in csv.DictReader(fh)}
    others = everything[~everything.object_id.isin(models.object_id)]
    assert len(others) >= 5
    for obj in others.itertuples():
        role = role_of[Path(obj.path).resolve().relative_to(data.resolve()).as_posix()]
        assert obj.status == "dropped", obj.object_id
        assert obj.reason == ("unsupported_format" if role == "doc" else "companion_file"), (obj.object_id, role)
    assert {"unsupported_format", "companion_file"} == set(others.reason)
    split = pd.read_parquet(out / "split")
    assert set(split.object_id) == set(ingest.object_id)  # nothing dropped at ingest goes further
    islands = split[split.island >= 0].groupby("object_id").size()
    by_name = {f.split("/")[-1]: r for f, r in rows.items()}
    checked = 0
    for obj in ingest.itertuples():
        expected = int(by_name[obj.object_id.split("/")[-1]]["uv_islands"])
        if obj.removed_degenerate_faces == 0 and obj.removed_duplicate_faces == 0:
            assert islands[obj.object_id] == expected, obj.object_id
            checked += 1
    assert checked >= len(ingest) - 3
    for stage in ("filter", "unwrap", "score", "select", "validate"):
        assert summary[stage]["status"].get("error", 0) == 0, summary[stage]
    filt = pd.read_parquet(out / "filter")
    assert len(filt) == (split.island >= 0).sum()
    assert {"fragment", "not_disk"} <= set(filt.reason)
    unwrap = pd.read_parquet(out / "unwrap")
    assert len(unwrap) == (filt.status == "ok").sum() > 100
    data_ = pd.read_parquet(out / "dataset")
    assert len(data_) > 0 and data_.ssim.between(0.5, 0.8).all()
    assert (data_.n_vertices < 500).all() and (data_.n_vertices >= 5).all()


def test_real_corpus_resumes_after_an_interruption(curated, corpus, data, fast_cfg, tmp_path, monkeypatch):
    root, _ = corpus
    out = tmp_path / "again"
    real = Score.process
    calls = {"n": 0}

    def dying(self, inputs, c):
        calls["n"] += 1
        if calls["n"] == 2:
            raise KeyboardInterrupt("interrupted during score")
        return real(self, inputs, c)

    monkeypatch.setattr(Score, "process", dying)
    with pytest.raises(KeyboardInterrupt):
        runner.curate(root, out, fast_cfg, jobs=1, manifest=data / "MANIFEST.csv", progress=False)
    monkeypatch.setattr(Score, "process", real)
    runner.curate(root, out, fast_cfg, jobs=1, manifest=data / "MANIFEST.csv", progress=False)
    ref = curated[0]
    for stage in ("ingest", "split", "filter", "unwrap", "score", "select", "validate", "dataset"):
        a, b = pd.read_parquet(out / stage), pd.read_parquet(ref / stage)
        key = "object_id" if stage == "ingest" else "island_id"
        assert a[key].is_unique and len(a) == len(b)
        pd.testing.assert_frame_equal(a, b)
    shutil.rmtree(out)
