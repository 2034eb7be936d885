import csv
import gzip
import json
from pathlib import Path

import pandas as pd
import pytest

from artuv_bench.io.sources import detect_kind, discover
from artuv_bench.geometry.shapes import bent_strip, cylinder_three_islands
from artuv_bench.io.writers import save
from artuv_bench.curate.ingest import sha256_file


@pytest.fixture
def meshes(tmp_path):
    root = tmp_path / "folder"
    save(cylinder_three_islands(), root / "a" / "cyl.glb")
    save(bent_strip(), root / "strip.obj")
    save(cylinder_three_islands(), root / "b" / "cyl.gltf")
    (root / "notes.txt").write_text("not a mesh")
    return root


def test_folder_source_lists_every_file_with_relative_ids(meshes):
    recs = discover(meshes)
    files = sorted(p.relative_to(meshes).as_posix() for p in meshes.rglob("*") if p.is_file())
    assert [r.object_id for r in recs] == files  # nothing left out, sorted by path
    models = [r for r in recs if r.format in ("glb", "gltf", "obj")]
    assert [(r.object_id, r.format) for r in models] == [("a/cyl.glb", "glb"), ("b/cyl.gltf", "gltf"),
                                                         ("strip.obj", "obj")]
    by_id = {r.object_id: r for r in recs}
    assert by_id["notes.txt"].format == "txt" and by_id["notes.txt"].extra == "{}"
    # the glTF's buffers, the OBJ's material library and its texture name their model
    owners = {r.object_id: json.loads(r.extra).get("companion_of") for r in recs if r not in models}
    assert owners.pop("notes.txt") is None
    assert owners == {k: ["b/cyl.gltf"] if k.startswith("b/") else ["strip.obj"] for k in owners}
    assert {Path(k).suffix for k in owners} == {".bin", ".mtl", ".png"}
    assert detect_kind(meshes) == "folder"


def test_folder_manifest_supplies_hash_and_license(meshes, tmp_path):
    man = tmp_path / "MANIFEST.csv"
    with open(man, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["file", "license", "sha256"])
        w.writerow(["folder/a/cyl.glb", "CC0-1.0", sha256_file(meshes / "a" / "cyl.glb")])
    recs = {r.object_id: r for r in discover(meshes, manifest=man)}
    assert recs["a/cyl.glb"].license == "CC0-1.0" and len(recs["a/cyl.glb"].sha256_expected) == 64
    assert recs["strip.obj"].sha256_expected == ""


def test_objaverse_tree(tmp_path):
    root = tmp_path / "objaverse"
    uids = ["b" * 32, "a" * 32]
    paths = {u: f"glbs/000-00{k}/{u}.glb" for k, u in enumerate(uids)}
    for u, rel in paths.items():
        save(bent_strip(), root / rel)
    with gzip.open(root / "object-paths.json.gz", "wt") as fh:
        json.dump(paths, fh)
    (root / "annotations.json").write_text(json.dumps({uids[0]: {"license": "by"}}))
    assert detect_kind(root) == "objaverse"
    recs = discover(root)
    assert [r.object_id for r in recs] == sorted(uids)
    assert {r.object_id: r.license for r in recs}[uids[0]] == "by"
    assert all(r.path.endswith(".glb") and r.source == "objaverse" for r in recs)


@pytest.mark.parametrize("fmt", ["csv", "parquet"])
def test_objaverse_xl_table_resolves_local_files(tmp_path, fmt):
    root = tmp_path / "xl"
    p = save(bent_strip(), root / "github" / "tmp.glb")
    sha = sha256_file(p)
    p.rename(root / "github" / f"{sha}.glb")
    save(cylinder_three_islands(), root / "sketchfab" / "model.obj")
    df = pd.DataFrame([
        {"fileIdentifier": "https://github.com/x/y/blob/main/strip.glb", "source": "github",
         "license": "MIT", "fileType": "glb", "sha256": sha},
        {"fileIdentifier": "https://sketchfab.com/3d-models/model.obj", "source": "sketchfab",
         "license": "by", "fileType": "obj", "sha256": "f" * 64},
        {"fileIdentifier": "https://example.org/gone.glb", "source": "smithsonian",
         "license": "cc0", "fileType": "glb", "sha256": "0" * 64},
    ])
    table = root / f"annotations.{fmt}"
    df.to_csv(table, index=False) if fmt == "csv" else df.to_parquet(table)
    assert detect_kind(table) == "objaverse-xl"
    recs = {r.object_id: r for r in discover(table)}
    assert recs[sha].path.endswith(f"{sha}.glb") and recs[sha].license == "MIT"
    assert recs["f" * 64].path.endswith("model.obj")  # by basename of the identifier
    assert recs["0" * 64].path == ""  # unresolved: ingest records it as missing_file
    assert recs[sha].source == "objaverse-xl:github"


def test_3d_future_tree(tmp_path):
    root = tmp_path / "future"
    for mid in ("m2", "m1"):
        save(bent_strip(), root / mid / "normalized_model.obj")
    (root / "model_info.json").write_text(json.dumps(
        [{"model_id": "m2", "super-category": "Chair", "category": "Armchair"}, {"model_id": "m1"}]))
    assert detect_kind(root) == "3d-future"
    recs = discover(root)
    assert [r.object_id for r in recs] == ["m1", "m2"]
    assert json.loads(recs[1].extra)["category"] == "Armchair"
    assert recs[0].path.endswith("m1/normalized_model.obj") and recs[0].format == "obj"


def test_symlinked_folders_are_followed_once_by_the_folder_source_and_the_custom_benchmark(tmp_path):
    from artuv_bench.evaluation.benchmarks import custom
    from artuv_bench.io.sources import from_folder, walk_files

    real = tmp_path / "real"
    real.mkdir()
    (real / "cube.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nvt 1 0\nvt 0 1\nf 1/1 2/2 3/3\n")
    root = tmp_path / "root"
    (root / "sub").mkdir(parents=True)
    (root / "sub" / "linked").symlink_to(real, target_is_directory=True)
    (root / "sub" / "loop").symlink_to(root, target_is_directory=True)   # a link back to an ancestor
    files = walk_files(root)
    assert [p.relative_to(root).as_posix() for p in files] == ["sub/linked/cube.obj"]
    assert [r.object_id for r in from_folder(root)] == ["sub/linked/cube.obj"]
    bench = custom(root)
    assert [m.name for m in bench.meshes] == ["sub__linked__cube"]
