"""Hostile inputs (tests/hostile.py): each is refused with its reason, quickly, and nothing else breaks.

No file outside a mesh's folder is opened, no socket is connected, and a curation or an evaluation
over them finishes with one row per file saying why.
"""
import os
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from artuv_bench.evaluation.benchmarks import load_mesh
from artuv_bench.io.loaders import FORMATS, load_object
from artuv_bench.geometry.mesh import MeshError
from artuv_bench.geometry.shapes import bent_strip
from artuv_bench.io.writers import save

from tests import hostile
from tests.hostile import MAX_FACES, MAX_FILE_BYTES

LIMITS = {"max_faces": MAX_FACES, "max_file_bytes": MAX_FILE_BYTES}
GOOD = "good/strip.glb"
#: reasons that must be given before trimesh parses anything
BEFORE_PARSING = {"buffer_size_mismatch", "memory_bomb", "uri_escape", "uri_scheme", "bad_data_uri",
                  "missing_dependency", "too_many_faces", "file_too_large"}


@pytest.fixture(scope="module")
def corpus(tmp_path_factory):
    root = tmp_path_factory.mktemp("hostile") / "corpus"
    cases = hostile.write_corpus(root)
    save(bent_strip(), root / GOOD)
    return root, cases


def reason_of(path: Path, **limits) -> str:
    try:
        load_object(path, **limits)
    except MeshError as exc:
        assert exc.detail, f"{path.name}: reason {exc.reason} without a detail"
        return exc.reason
    return "ok"


def sentinels(root: Path) -> set[str]:
    return {os.path.realpath(p) for p in (root.parent / "etc" / "passwd", root.parent / "secret.png")}


def test_every_hostile_file_is_refused_with_its_reason(corpus):
    root, cases = corpus
    got = {c.path: reason_of(root / c.path, **LIMITS) for c in cases}
    want = {c.path: (c.reason if c.stage == "ingest" else "ok") for c in cases}
    assert got == want
    assert reason_of(root / GOOD, **LIMITS) == "ok"


def test_the_benchmark_loader_gives_the_same_reasons(corpus):
    root, cases = corpus
    for c in cases:
        if c.stage == "ingest" and c.reason not in ("too_many_faces", "file_too_large"):  # limits set here
            with pytest.raises(MeshError) as exc:
                load_mesh(root / c.path)
            assert exc.value.reason == c.reason, c.path


def test_refusals_before_parsing_never_reach_trimesh(corpus, monkeypatch):
    import trimesh

    def no_parse(*a, **k):
        raise AssertionError("trimesh.load was called")

    monkeypatch.setattr(trimesh, "load", no_parse)
    root, cases = corpus
    early = [c for c in cases if c.reason in BEFORE_PARSING or c.path.startswith("obj/negative")
             or c.path == "obj/zero_index.obj" or (c.path.startswith("glb/") and c.reason == "load_error")]
    assert len(early) > 25
    assert {c.path: reason_of(root / c.path, **LIMITS) for c in early} == {c.path: c.reason for c in early}


def test_uris_outside_the_folder_are_never_opened_and_schemes_never_followed(corpus, guarded):
    opened, network = guarded
    root, cases = corpus
    for c in cases:
        if c.path.startswith("gltf/"):
            assert reason_of(root / c.path, **LIMITS) == c.reason, c.path
    assert opened and not sentinels(root) & set(opened)  # the recorder sees the .gltf files themselves
    decoys = {os.path.realpath(root / "gltf" / n) for n in ("passwd", "secret.png")}
    assert not decoys & set(opened)  # trimesh's fall-back to the bare file name is not reached either
    assert not network


def test_a_symlink_out_of_the_folder_is_an_escape(tmp_path):
    doc, data = hostile.gltf_doc(*hostile.grid_mesh(2), buffer={"uri": "link.bin"})
    (tmp_path / "outside.bin").write_bytes(data)
    (tmp_path / "in").mkdir()
    (tmp_path / "in" / "link.bin").symlink_to(tmp_path / "outside.bin")
    (tmp_path / "in" / "m.gltf").write_text(hostile.json.dumps(doc))
    assert reason_of(tmp_path / "in" / "m.gltf") == "uri_escape"
    (tmp_path / "ok.bin").write_bytes(data)  # the same buffer inside the folder loads
    doc["buffers"][0]["uri"] = "ok.bin"
    (tmp_path / "ok.gltf").write_text(hostile.json.dumps(doc))
    assert reason_of(tmp_path / "ok.gltf") == "ok"


def test_negative_obj_indices_count_back_from_the_vertices_so_far(tmp_path):
    (tmp_path / "neg.obj").write_text(hostile.NEGATIVE_OK)
    (p,) = load_object(tmp_path / "neg.obj")
    assert p.name == "neg.obj"
    assert p.V[p.F].tolist() == [[[0, 0, 0], [1, 0, 0], [0, 1, 0]], [[5, 0, 0], [6, 0, 0], [5, 1, 0]]]
    assert p.corner_uv.tolist() == [[[0, 0], [1, 0], [0, 1]], [[0.5, 0], [1, 0], [0.5, 1]]]


def test_good_files_built_by_hand_load(tmp_path):
    (tmp_path / "g.glb").write_bytes(hostile.good_glb())
    (tmp_path / "g.obj").write_text(hostile.good_obj())
    for name in ("g.glb", "g.obj"):
        (p,) = load_object(tmp_path / name)
        assert len(p.F) == 18 and p.has_uv and np.isfinite(p.V).all()


def test_a_curation_run_over_the_corpus_gives_each_file_its_reason(corpus, tmp_path, guarded):
    from artuv_bench.config import PIPELINES, load_config
    from artuv_bench.curate import runner

    opened, network = guarded
    root, cases = corpus
    cfg = load_config(PIPELINES / "artuv200k.toml",
                      {"run": {"shard_size": 16}, "score": {"resolution": 64}, "ingest": LIMITS})
    summary = runner.curate(root, tmp_path / "out", cfg, jobs=1, progress=False)
    ingest = pd.read_parquet(tmp_path / "out" / "ingest")
    # the folder source lists every file: the corpus's non-model files get rows too, dropped with why
    models = ingest[ingest.format.isin(set(FORMATS.values()))]
    assert sorted(models.object_id) == sorted([c.path for c in cases] + [GOOD])  # exactly one row each
    others = ingest[~ingest.object_id.isin(models.object_id)].set_index("object_id")
    assert sorted(others.index) == ["gltf/buffer.bin", "gltf/passwd", "gltf/secret.png", "gltf/small.bin"]
    assert (others.status == "dropped").all()
    # the buffers the glTF cases name are their companions; the decoys named like the escape targets
    # (../../etc/passwd, ../secret.png) are not: an escaping URI never resolves to a file of the folder
    assert others.reason.to_dict() == {"gltf/buffer.bin": "companion_file", "gltf/small.bin": "companion_file",
                                       "gltf/passwd": "unsupported_format", "gltf/secret.png": "unsupported_format"}
    assert "external_too_short.gltf" in others.loc["gltf/small.bin", "error"]
    assert (others.sha256.str.len() == 64).all()  # hashed like any other row
    ingest = ingest.set_index("object_id")
    filt = pd.read_parquet(tmp_path / "out" / "filter")
    for c in cases:
        row = ingest.loc[c.path]
        if c.stage == "ingest":
            assert (row.status, row.reason) == ("dropped" if c.reason in ("too_many_faces", "file_too_large")
                                                else "error", c.reason), c.path
            assert len(row.error) > 10, c.path
        else:  # loads; the filter names what is wrong with its islands
            assert row.status == "ok", c.path
            islands = filt[filt.object_id == c.path]
            assert len(islands) and (islands.status == "dropped").all() and (islands.reason == c.reason).all()
    assert "Euler characteristic 0" in filt[filt.object_id == "topology/moebius.obj"].error.iloc[0]
    assert ingest.loc[GOOD, "status"] == "ok"
    for stage in ("filter", "unwrap", "score"):
        t = pd.read_parquet(tmp_path / "out" / stage)
        assert (t[t.object_id == GOOD].status == "ok").all() and (t.object_id == GOOD).any(), stage
    assert summary["ingest"]["status"]["ok"] == 3
    assert not sentinels(root) & set(opened) and not network


def test_an_evaluation_of_a_hostile_mesh_is_a_failure_row_with_its_reason(corpus, tmp_path):
    from artuv_bench.evaluation.benchmarks import custom
    from artuv_bench.evaluation.evaluate import EvalConfig, evaluate

    root, _ = corpus
    folder = tmp_path / "bench"
    folder.mkdir()
    (folder / "bomb.glb").write_bytes((root / "glb/memory_bomb_buffer.glb").read_bytes())
    rec = evaluate(EvalConfig("xatlas", custom(folder), None, out=tmp_path / "results", timeout=120), progress=False)
    assert rec["counts"] == {"ok": 0, "failed": 1, "skipped": 0}
    (row,) = pd.read_parquet(rec["results"]).itertuples()
    assert row.status == "failed" and row.mesh == "bomb"
    # the worker reports the loader's own reason, as curation does (it used to be "exception")
    assert row.reason == "buffer_size_mismatch", row
