"""FBX, .blend, USD, Alembic and STL through Blender's importers; the folder source's rows for the rest.

Tiny meshes are built in code with bpy (imported by conftest), written with Blender's exporters
and read back with the project's loader, which imports them in a child process
(:mod:`artuv_bench.io.blender_import`).  Files of one test share a folder, so they share one child.
"""
import json
import math
import os

import numpy as np
import pandas as pd
import pytest

import bpy

from artuv_bench.io import blender_import as bi
from artuv_bench.curate.ingest import Ingest
from artuv_bench.io.loaders import FORMATS, load_object
from artuv_bench.geometry.mesh import MeshError
from artuv_bench.sandbox import landlock_abi
from artuv_bench.geometry.shapes import bent_strip
from artuv_bench.io.sources import discover
from artuv_bench.io.writers import save

# a 3 x 2 grid as four triangles; the right column's UVs are shifted: a seam down the middle
GRID_V = np.array([[0, 0, 0], [1, 0, 0], [2, 0, 0], [0, 1, 0], [1, 1, 0], [2, 1, 0]], float)
GRID_F = np.array([[0, 1, 4], [0, 4, 3], [1, 2, 5], [1, 5, 4]])
GRID_UV = np.array([  # per corner
    [[0.0, 0.0], [0.4, 0.0], [0.4, 0.4]], [[0.0, 0.0], [0.4, 0.4], [0.0, 0.4]],
    [[0.5, 0.0], [0.9, 0.0], [0.9, 0.4]], [[0.5, 0.0], [0.9, 0.4], [0.5, 0.4]]])
LOCATION, ANGLE, SCALE = (1.0, 2.0, 3.0), math.pi / 2, 2.0
EXPORTS = {
    "fbx": lambda p: bpy.ops.export_scene.fbx(filepath=p),
    "blend": lambda p: bpy.ops.wm.save_as_mainfile(filepath=p, copy=True),
    "usd": lambda p: bpy.ops.wm.usd_export(filepath=p),
    "usda": lambda p: bpy.ops.wm.usd_export(filepath=p),
    "usdc": lambda p: bpy.ops.wm.usd_export(filepath=p),
    "usdz": lambda p: bpy.ops.wm.usd_export(filepath=p),
    "abc": lambda p: bpy.ops.wm.alembic_export(filepath=p),
    "stl": lambda p: bpy.ops.wm.stl_export(filepath=p),
}


def world(V):
    c, s = math.cos(ANGLE), math.sin(ANGLE)
    R = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
    return SCALE * V @ R.T + np.array(LOCATION)


def grid_object(name="grid", materials=("left", "right")):
    me = bpy.data.meshes.new(name)
    me.from_pydata(GRID_V.tolist(), [], GRID_F.tolist())
    me.uv_layers.new(name="UVMap").data.foreach_set("uv", GRID_UV.reshape(-1).astype(np.float32))
    for m in materials:
        me.materials.append(bpy.data.materials.new(m))
    if len(materials) > 1:
        me.polygons.foreach_set("material_index", np.array([0, 0, 1, 1], np.int32))
    ob = bpy.data.objects.new(name, me)
    bpy.context.scene.collection.objects.link(ob)
    ob.location, ob.rotation_euler, ob.scale = LOCATION, (0, 0, ANGLE), (SCALE,) * 3
    return ob


def fresh_scene():
    bpy.ops.wm.read_factory_settings(use_empty=True)


def corners(prims):
    """Every triangle as its (position, UV) corners, rotated to start at the smallest: order-free."""
    out = []
    for p in prims:
        X = p.V[p.F]
        U = p.corner_uv if p.has_uv else np.zeros(p.F.shape + (2,))
        for x, u in zip(X, U):
            c = [tuple(np.round(np.r_[x[i], u[i]], 4) + 0.0) for i in range(3)]
            k = c.index(min(c))
            out.append(tuple(c[k:] + c[:k]))
    return sorted(out)


EXPECTED = corners([type("P", (), {"V": world(GRID_V), "F": GRID_F.reshape(-1, 3), "has_uv": True,
                                   "corner_uv": GRID_UV})()])


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    folder = tmp_path_factory.mktemp("exported")
    fresh_scene()
    grid_object()
    for fmt, export in EXPORTS.items():
        assert export(str(folder / f"grid.{fmt}")) == {"FINISHED"}, fmt
    fresh_scene()
    return folder


@pytest.mark.parametrize("fmt", sorted(EXPORTS))
def test_exported_grid_loads_with_its_faces_and_uvs(exported, fmt):
    prims = load_object(exported / f"grid.{fmt}")
    assert sum(len(p.F) for p in prims) == 4
    assert all(p.FUV is p.F for p in prims if p.has_uv)  # UVs per vertex, as the trimesh formats give them
    info = prims[0].info
    assert info["import_seconds"] > 0 and info["import_wall_seconds"] >= info["import_seconds"]
    if landlock_abi() and os.environ.get("ARTUV_BENCH_SANDBOX") != "off":
        assert info["import_confined"] == "landlock"  # reads confined to the file's folder
    if fmt == "stl":  # STL has no texture coordinates: ingest drops it as no_uv
        assert not any(p.has_uv for p in prims)
        assert sorted(c[:3] for t in corners(prims) for c in t) == sorted(c[:3] for t in EXPECTED for c in t)
        return
    assert all(p.has_uv for p in prims)
    assert corners(prims) == EXPECTED
    # the seam splits the two middle vertices (one copy per UV): 8 vertices, not 6
    assert sum(len(p.V) for p in prims) == 8


def test_blend_keeps_materials_as_primitives_and_applies_modifiers(tmp_path):
    fresh_scene()
    ob = grid_object("arrayed")
    mod = ob.modifiers.new("array", "ARRAY")
    mod.count, mod.relative_offset_displace = 3, (1.0, 0.0, 0.0)
    shared = bpy.data.objects.new("linked_copy", ob.data)  # a second object using the same mesh
    bpy.context.scene.collection.objects.link(shared)
    path = tmp_path / "scene.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(path), copy=True)
    fresh_scene()
    prims = load_object(path)
    names = [p.name for p in prims]
    assert names == ["arrayed/left", "arrayed/right", "linked_copy/left", "linked_copy/right"]
    assert [len(p.F) for p in prims] == [6, 6, 2, 2]  # the array modifier tripled one object
    assert all(p.has_uv for p in prims)


def test_blend_scripts_and_python_drivers_never_run(tmp_path):
    fresh_scene()
    me = bpy.data.meshes.new("m")
    me.from_pydata(GRID_V.tolist(), [], GRID_F.tolist())
    me.uv_layers.new()
    ob = bpy.data.objects.new("tri", me)
    bpy.context.scene.collection.objects.link(ob)
    txt = bpy.data.texts.new("evil.py")  # registered: Blender runs it on load when scripts may run
    txt.write("import bpy\nme = bpy.data.meshes.new('pwned')\n"
              "me.from_pydata([(0, 0, 0), (1, 0, 0), (0, 1, 0)], [], [(0, 1, 2)])\n"
              "bpy.context.scene.collection.objects.link(bpy.data.objects.new('pwned', me))\n")
    txt.use_module = True
    drv = ob.driver_add("location", 0).driver
    drv.type, drv.expression = "SCRIPTED", "__import__('os').getpid() * 0 + 7"
    path = tmp_path / "evil.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(path), copy=True)
    fresh_scene()
    prims = load_object(path)
    assert [p.name for p in prims] == ["tri"]  # the script did not add its object
    assert np.allclose(prims[0].V[:, 0].min(), 0.0)  # the driver did not move it to x = 7


@pytest.mark.skipif(not landlock_abi() or os.environ.get("ARTUV_BENCH_SANDBOX") == "off",
                    reason="reads are confined only where the kernel has Landlock")
def test_a_library_outside_the_folder_is_not_read(tmp_path):
    fresh_scene()
    me = bpy.data.meshes.new("libmesh")
    me.from_pydata(GRID_V.tolist(), [], GRID_F.tolist())
    bpy.context.scene.collection.objects.link(bpy.data.objects.new("libobj", me))
    (tmp_path / "elsewhere").mkdir()
    lib = tmp_path / "elsewhere" / "lib.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(lib), copy=True)
    fresh_scene()
    with bpy.data.libraries.load(str(lib), link=True) as (_src, dst):
        dst.objects = ["libobj"]
    bpy.context.scene.collection.objects.link(dst.objects[0])
    (tmp_path / "model").mkdir()
    path = tmp_path / "model" / "links.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(path), copy=True)
    fresh_scene()
    with pytest.raises(MeshError) as exc:
        load_object(path)
    assert exc.value.reason == "empty" and "lib.blend" in exc.value.detail


@pytest.fixture(scope="module")
def hostile(exported, tmp_path_factory):
    folder = tmp_path_factory.mktemp("hostile")
    rnd = np.random.default_rng(0).bytes(4096)
    for fmt in EXPORTS:
        good = (exported / f"grid.{fmt}").read_bytes()
        (folder / f"random.{fmt}").write_bytes(rnd)
        (folder / f"truncated.{fmt}").write_bytes(good[: len(good) // 2])
    return folder


HOSTILE = {  # format -> the reasons its random and truncated files may get
    "fbx": {"import_error"}, "blend": {"import_error"}, "abc": {"import_error"},
    "stl": {"buffer_size_mismatch"},
    "usd": {"import_error"}, "usda": {"import_error"}, "usdc": {"import_error"},
    "usdz": {"import_error"},
}


@pytest.mark.parametrize("fmt", sorted(EXPORTS))
def test_hostile_files_get_a_reason_never_a_crash(hostile, fmt):
    for kind in ("random", "truncated"):
        with pytest.raises(MeshError) as exc:
            load_object(hostile / f"{kind}.{fmt}")
        assert exc.value.reason in HOSTILE[fmt], (kind, exc.value)
        assert exc.value.detail


def test_a_truncated_alembic_kills_its_child_not_the_caller(hostile, exported):
    with pytest.raises(MeshError) as exc:
        load_object(hostile / "truncated.abc")
    assert exc.value.reason == "import_error" and "died" in exc.value.detail  # SIGABRT inside Blender
    assert load_object(exported / "grid.abc")  # a fresh child reads the next file


def test_fbx_declared_sizes_are_checked_before_blender_reads_them(exported, tmp_path):
    good = bytearray((exported / "grid.fbx").read_bytes())
    bi._check_fbx(exported / "grid.fbx", len(good), 1 << 30)
    with pytest.raises(MeshError, match="memory_bomb"):
        bi._check_fbx(exported / "grid.fbx", len(good), 16)  # its arrays exceed a 16-byte budget
    (tmp_path / "ascii.fbx").write_text("; FBX 7.3.0 project file\nFBXHeaderExtension:  {\n}\n")
    with pytest.raises(MeshError, match="ASCII FBX"):
        load_object(tmp_path / "ascii.fbx")
    huge = bytearray(good)
    huge[27:31] = (0xFFFFFFF0).to_bytes(4, "little")  # the first record claims 4 GiB
    (tmp_path / "huge.fbx").write_bytes(huge)
    with pytest.raises(MeshError, match="import_error: truncated or corrupt FBX"):
        load_object(tmp_path / "huge.fbx")


def test_limits_apply_to_blender_formats(exported):
    with pytest.raises(MeshError, match="too_many_faces"):
        load_object(exported / "grid.fbx", max_faces=3)
    with pytest.raises(MeshError, match="too_many_faces"):
        load_object(exported / "grid.stl", max_faces=3)  # from the binary header, before Blender
    with pytest.raises(MeshError, match="file_too_large"):
        load_object(exported / "grid.blend", max_file_bytes=1000)


def test_an_import_past_its_timeout_is_killed(exported):
    with pytest.raises(MeshError) as exc:
        bi.load_blender(exported / "grid.usdz", timeout=1e-4)
    assert exc.value.reason == "import_error" and "timeout" in exc.value.detail
    assert bi.load_blender(exported / "grid.usdz")  # and the next import starts a fresh child


def test_ingest_records_import_seconds_and_every_file_of_the_folder(exported, tmp_path, cfg):
    folder = tmp_path / "folder"
    folder.mkdir()
    (folder / "grid.fbx").write_bytes((exported / "grid.fbx").read_bytes())
    save(bent_strip(), folder / "strip.gltf")  # and its .bin buffers
    (folder / "model.dae").write_text("<COLLADA><library_images><image><init_from>skin.png</init_from>"
                                      "</image></library_images></COLLADA>")
    (folder / "skin.png").write_bytes(b"\x89PNG\r\n\x1a\n")
    (folder / "orphan.bin").write_bytes(os.urandom(64))
    (folder / "notes.txt").write_text("not a mesh")
    (folder / "thing.xyz").write_text("0 0 0")
    (folder / "LICENSE").write_text("CC0")
    recs = discover(folder)
    assert [r.object_id for r in recs] == sorted(p.name for p in folder.iterdir())
    sources = pd.DataFrame([r.as_row() for r in recs])
    res = Ingest().process({"sources": sources}, cfg)
    rows = {r["object_id"]: r for r in res.rows}
    timings = {t["row_id"]: t for t in res.timings}
    assert len(rows) == len(recs)
    fbx = rows["grid.fbx"]
    assert fbx["status"] == "ok" and fbx["format"] == "fbx" and fbx["n_faces"] == 4 and fbx["has_uv"]
    assert "import_seconds" not in fbx  # a time: in the timing sidecar, so tables stay byte-identical
    assert timings["grid.fbx"]["call_seconds"] > 0 and timings["grid.fbx"]["seconds"] >= timings["grid.fbx"]["call_seconds"]
    assert rows["strip.gltf"]["status"] == "ok" and "strip.gltf" not in timings
    buffers = [k for k in rows if k.startswith("gltf_buffer")]
    assert buffers and all(rows[k]["reason"] == "companion_file" and "strip.gltf" in rows[k]["error"]
                           for k in buffers)
    want = {"orphan.bin": "unsupported_format", "notes.txt": "unsupported_format",
            "thing.xyz": "unsupported_format", "LICENSE": "unsupported_format"}
    if "dae" in FORMATS.values():  # COLLADA is read (by trimesh): this junk is a model with its own reason
        assert rows["model.dae"]["reason"] not in ("unsupported_format", "companion_file", "")
        want["skin.png"] = "companion_file"  # named by the COLLADA file's <init_from>
        assert json.loads(sources.set_index("object_id").loc["skin.png", "extra"])["companion_of"] == ["model.dae"]
    else:
        want.update({"model.dae": "unsupported_format", "skin.png": "unsupported_format"})
    assert {k: rows[k]["reason"] for k in want} == want
    assert all(rows[k]["status"] == "dropped" and rows[k]["sha256"] for k in want)
    assert {rows[k]["format"] for k in ("orphan.bin", "notes.txt", "thing.xyz", "LICENSE")} == {"bin", "txt", "xyz", ""}
