"""Formats beyond plain glTF/OBJ/PLY/OFF: COLLADA (pycollada), glTF with Draco, meshopt or quantized
attributes.  Tiny meshes built in code with known answers, their hostile variants, and real files of the
shared corpus checked against its manifest's face counts."""
from __future__ import annotations

import base64
import csv
import json
import os
import re
import struct
from pathlib import Path

import numpy as np
import pytest

from artuv_bench.io.loaders import FORMATS, format_of, load_object
from artuv_bench.geometry.mesh import MeshError

JSON_CHUNK, BIN_CHUNK = 0x4E4F534A, 0x004E4942
FLOAT, UINT32, UINT16, INT16 = 5126, 5125, 5123, 5122
MATERIAL = {"pbrMetallicRoughness": {"baseColorFactor": [1, 1, 1, 1]}}  # trimesh reads UVs only with one

# a unit quad in z = 0 (two triangles) with UVs that are not its positions
V = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], dtype=np.float32)
F = np.array([[0, 1, 2], [0, 2, 3]], dtype=np.uint32)
UV = np.array([[0.1, 0.2], [0.9, 0.2], [0.9, 0.7], [0.1, 0.7]], dtype=np.float32)
SHIFT = [10.0, 0.0, 0.0]  # the node's translation: world = V + SHIFT


def reason_of(path: Path, **kw) -> str:
    try:
        load_object(path, **kw)
    except MeshError as exc:
        assert exc.detail, f"{path.name}: reason {exc.reason} without a detail"
        return exc.reason
    return "ok"


def glb(doc: dict, bin_data: bytes) -> bytes:
    js = json.dumps(doc).encode()
    js += b" " * (-len(js) % 4)
    bin_data += b"\0" * (-len(bin_data) % 4)
    body = struct.pack("<II", len(js), JSON_CHUNK) + js + struct.pack("<II", len(bin_data), BIN_CHUNK) + bin_data
    return struct.pack("<4sII", b"glTF", 2, 12 + len(body)) + body


def scene_doc(**parts) -> dict:
    doc = {"asset": {"version": "2.0"}, "scene": 0, "scenes": [{"nodes": [0]}],
           "nodes": [{"mesh": 0, "translation": SHIFT}], "materials": [MATERIAL]}
    doc.update(parts)
    return doc


def check_quad(prims, atol=1e-6):
    assert len(prims) == 1
    p = prims[0]
    assert p.F.tolist() == F.tolist()
    np.testing.assert_allclose(p.V, V + SHIFT, atol=atol)
    assert p.has_uv
    np.testing.assert_allclose(p.UV, np.column_stack([UV[:, 0], 1 - UV[:, 1]]), atol=atol)  # trimesh flips v


def test_formats_table_names_dae_in_both_cases():
    assert FORMATS[".dae"] == "dae"
    assert format_of("x/Model.DAE") == format_of("m.dae") == "dae"


# --- Draco ----------------------------------------------------------------------------------------------

def draco_quad(points=V, faces=F, uv=UV) -> tuple[bytes, dict]:
    """A Draco blob of the quad (order preserved) and the extension's attributes (glTF name -> unique id)."""
    import DracoPy

    blob = DracoPy.encode(points, faces, tex_coord=np.asarray(uv, np.float64), preserve_order=True,
                          quantization_bits=20,
                          tex_coord_quantization_bits=20)
    mesh = DracoPy.decode(blob)
    ids = {a["attribute_type"]: a["unique_id"] for a in mesh.attributes}
    return blob, {"POSITION": ids[0], "TEXCOORD_0": ids[3]}  # DracoPy.AttributeType POSITION, TEX_COORD


def draco_doc(blob: bytes, ids: dict, n_points: int = 4, n_indices: int = 6) -> dict:
    return scene_doc(
        extensionsUsed=["KHR_draco_mesh_compression"], extensionsRequired=["KHR_draco_mesh_compression"],
        buffers=[{"byteLength": len(blob) + (-len(blob) % 4)}],
        bufferViews=[{"buffer": 0, "byteOffset": 0, "byteLength": len(blob)}],
        accessors=[{"componentType": UINT32, "type": "SCALAR", "count": n_indices},
                   {"componentType": FLOAT, "type": "VEC3", "count": n_points, "min": [0, 0, 0], "max": [1, 1, 0]},
                   {"componentType": FLOAT, "type": "VEC2", "count": n_points}],
        meshes=[{"primitives": [{"attributes": {"POSITION": 1, "TEXCOORD_0": 2}, "indices": 0, "material": 0,
                                 "extensions": {"KHR_draco_mesh_compression": {"bufferView": 0, "attributes": ids}}}]}])


def test_a_draco_quad_decodes_to_its_positions_uvs_and_faces(tmp_path):
    blob, ids = draco_quad()
    path = tmp_path / "quad.glb"
    path.write_bytes(glb(draco_doc(blob, ids), blob))
    check_quad(load_object(path, clean=False), atol=1e-5)  # 20-bit quantization


def test_a_draco_gltf_with_an_external_buffer_decodes_too(tmp_path):
    blob, ids = draco_quad()
    doc = draco_doc(blob, ids)
    doc["buffers"] = [{"byteLength": len(blob), "uri": "quad.bin"}]
    (tmp_path / "quad.bin").write_bytes(blob)
    (tmp_path / "quad.gltf").write_text(json.dumps(doc))
    check_quad(load_object(tmp_path / "quad.gltf", clean=False), atol=1e-5)


@pytest.mark.parametrize("case, reason", [
    ("truncated", "draco_decode_error"),
    ("random_after_header", "draco_decode_error"),
    ("no_magic", "draco_decode_error"),
    ("points_count_disagrees", "draco_decode_error"),
    ("indices_count_disagrees", "draco_decode_error"),
    ("unknown_attribute_id", "draco_decode_error"),
    ("point_cloud", "draco_decode_error"),
    ("not_triangles", "draco_decode_error"),
])
def test_a_malformed_draco_primitive_is_refused(tmp_path, case, reason):
    import DracoPy

    blob, ids = draco_quad()
    n_points, n_indices = 4, 6
    rng = np.random.default_rng(0)
    if case == "truncated":
        blob = blob[: len(blob) // 2]
    elif case == "random_after_header":
        blob = blob[:8] + rng.bytes(len(blob) - 8)
    elif case == "no_magic":
        blob = rng.bytes(len(blob))
    elif case == "points_count_disagrees":
        n_points = 5
    elif case == "indices_count_disagrees":
        n_indices = 9
    elif case == "unknown_attribute_id":
        ids = {**ids, "TEXCOORD_0": 77}
    elif case == "point_cloud":
        blob = DracoPy.encode(V)
    doc = draco_doc(blob, ids, n_points, n_indices)
    if case == "not_triangles":
        doc["meshes"][0]["primitives"][0]["mode"] = 1
    path = tmp_path / f"{case}.glb"
    path.write_bytes(glb(doc, blob))
    assert reason_of(path) == reason


def test_draco_decoding_survives_many_corrupted_buffers(tmp_path):
    """Bytes flipped anywhere in a real-sized blob: a reason every time, never a crash (DracoPy raised on
    every malformed buffer tried by hand: 1,500 bit-flipped copies of a real one and 600 truncated or random)."""
    V2, F2, UV2 = grid(12)
    blob, ids = draco_quad(V2.astype(np.float32), F2.astype(np.uint32), UV2.astype(np.float32))
    rng = np.random.default_rng(1)
    seen = set()
    for k in range(40):
        b = bytearray(blob)
        for _ in range(int(rng.integers(1, 8))):
            b[int(rng.integers(8, len(b)))] = int(rng.integers(0, 256))
        doc = draco_doc(bytes(b), ids, len(V2), 3 * len(F2))
        path = tmp_path / f"flip{k}.glb"
        path.write_bytes(glb(doc, bytes(b)))
        seen.add(reason_of(path))
    assert seen <= {"ok", "draco_decode_error", "non_finite_vertices", "non_finite_uv", "empty"}, seen


def grid(n: int):
    u, v = np.meshgrid(np.linspace(0, 1, n + 1), np.linspace(0, 1, n + 1), indexing="xy")
    uv = np.column_stack([u.ravel(), v.ravel()])
    idx = np.arange((n + 1) ** 2).reshape(n + 1, n + 1)
    a, b, c, d = idx[:-1, :-1].ravel(), idx[:-1, 1:].ravel(), idx[1:, 1:].ravel(), idx[1:, :-1].ravel()
    faces = np.concatenate([np.column_stack([a, b, c]), np.column_stack([a, c, d])])
    return np.column_stack([uv, 0.1 * uv[:, 0] * uv[:, 1]]), faces, uv


# --- meshopt --------------------------------------------------------------------------------------------

def meshopt_doc(filter_uv: bool = False, required: bool = True, ext: str = "EXT_meshopt_compression"):
    """The quad with its three buffer views meshopt-compressed into buffer 0 and a fallback buffer 1 without
    data, as gltfpack writes it; ``filter_uv``: UVs as normalized uint16 under KHR_mesh_quantization."""
    import meshopt

    uv_rows = np.round(UV * 65535).astype(np.uint16) if filter_uv else UV
    streams = [(meshopt.encode_gltf_buffer(V, "ATTRIBUTES"), 12, 4, "ATTRIBUTES"),
               (meshopt.encode_gltf_buffer(uv_rows, "ATTRIBUTES"), uv_rows.itemsize * 2, 4, "ATTRIBUTES"),
               (meshopt.encode_gltf_buffer(F.reshape(-1), "TRIANGLES"), 4, 6, "TRIANGLES")]
    bin_data, views, offset, fallback_at = b"", [], 0, 0
    for data, stride, count, mode in streams:
        bin_data += data + b"\0" * (-len(data) % 4)
        view = {"buffer": 1, "byteOffset": fallback_at, "byteLength": stride * count,
                "extensions": {ext: {"buffer": 0, "byteOffset": offset, "byteLength": len(data),
                                     "byteStride": stride, "count": count, "mode": mode}}}
        if mode == "ATTRIBUTES":
            view["byteStride"] = stride
        views.append(view)
        offset, fallback_at = len(bin_data), fallback_at + stride * count
    used = [ext] + (["KHR_mesh_quantization"] if filter_uv else [])
    doc = scene_doc(
        extensionsUsed=used, extensionsRequired=used if required else [],
        buffers=[{"byteLength": len(bin_data)},
                 {"byteLength": fallback_at, "extensions": {ext: {"fallback": True}}}],
        bufferViews=views,
        accessors=[{"bufferView": 0, "componentType": FLOAT, "type": "VEC3", "count": 4,
                    "min": [0, 0, 0], "max": [1, 1, 0]},
                   {"bufferView": 1, "componentType": UINT16 if filter_uv else FLOAT, "type": "VEC2", "count": 4,
                    **({"normalized": True} if filter_uv else {})},
                   {"bufferView": 2, "componentType": UINT32, "type": "SCALAR", "count": 6}],
        meshes=[{"primitives": [{"attributes": {"POSITION": 0, "TEXCOORD_0": 1}, "indices": 2, "material": 0}]}])
    return doc, bin_data


@pytest.mark.parametrize("ext", ["EXT_meshopt_compression", "KHR_meshopt_compression"])
def test_a_meshopt_quad_decodes(tmp_path, ext):
    doc, bin_data = meshopt_doc(ext=ext)
    path = tmp_path / "quad.glb"
    path.write_bytes(glb(doc, bin_data))
    check_quad(load_object(path, clean=False))


def test_a_meshopt_gltf_with_its_streams_in_an_external_file(tmp_path):
    doc, bin_data = meshopt_doc()
    doc["buffers"][0]["uri"] = "streams.bin"
    (tmp_path / "streams.bin").write_bytes(bin_data)
    (tmp_path / "quad.gltf").write_text(json.dumps(doc))
    check_quad(load_object(tmp_path / "quad.gltf", clean=False))


def test_meshopt_with_quantized_normalized_uvs(tmp_path):
    doc, bin_data = meshopt_doc(filter_uv=True)
    path = tmp_path / "quad.glb"
    path.write_bytes(glb(doc, bin_data))
    check_quad(load_object(path, clean=False), atol=1e-4)


def test_normalized_integer_uvs_are_read_as_glTF_defines_them(tmp_path):
    """A plain glTF (no extension) may store TEXCOORD_0 as normalized uint16: trimesh alone reads the raw
    integers (and its 1 - v wraps around); the loader hands it floats."""
    uv16 = np.round(UV * 65535).astype(np.uint16)
    bin_data = V.tobytes() + uv16.tobytes() + F.tobytes()
    doc = scene_doc(
        buffers=[{"byteLength": len(bin_data)}],
        bufferViews=[{"buffer": 0, "byteOffset": 0, "byteLength": 48},
                     {"buffer": 0, "byteOffset": 48, "byteLength": 16},
                     {"buffer": 0, "byteOffset": 64, "byteLength": 24}],
        accessors=[{"bufferView": 0, "componentType": FLOAT, "type": "VEC3", "count": 4},
                   {"bufferView": 1, "componentType": UINT16, "normalized": True, "type": "VEC2", "count": 4},
                   {"bufferView": 2, "componentType": UINT32, "type": "SCALAR", "count": 6}],
        meshes=[{"primitives": [{"attributes": {"POSITION": 0, "TEXCOORD_0": 1}, "indices": 2, "material": 0}]}])
    path = tmp_path / "quad.glb"
    path.write_bytes(glb(doc, bin_data))
    check_quad(load_object(path, clean=False), atol=1e-4)


def test_a_sparse_position_accessor_is_refused(tmp_path):
    """trimesh reads a sparse accessor's base values and ignores its substitutions: refused, not read wrong."""
    bin_data = V.tobytes() + UV.tobytes() + F.tobytes() + np.uint32([1]).tobytes() + V[:1].tobytes()
    doc = scene_doc(
        buffers=[{"byteLength": len(bin_data)}],
        bufferViews=[{"buffer": 0, "byteOffset": o, "byteLength": n}
                     for o, n in [(0, 48), (48, 32), (80, 24), (104, 4), (108, 12)]],
        accessors=[{"bufferView": 0, "componentType": FLOAT, "type": "VEC3", "count": 4,
                    "sparse": {"count": 1, "indices": {"bufferView": 3, "componentType": UINT32},
                               "values": {"bufferView": 4}}},
                   {"bufferView": 1, "componentType": FLOAT, "type": "VEC2", "count": 4},
                   {"bufferView": 2, "componentType": UINT32, "type": "SCALAR", "count": 6}],
        meshes=[{"primitives": [{"attributes": {"POSITION": 0, "TEXCOORD_0": 1}, "indices": 2, "material": 0}]}])
    path = tmp_path / "sparse.glb"
    path.write_bytes(glb(doc, bin_data))
    assert reason_of(path) == "unsupported_feature"


def test_quantized_int16_positions_with_a_dequantizing_node(tmp_path):
    """KHR_mesh_quantization: int16 positions (not normalized), the node's scale turns them into metres."""
    q = (V * 1000).astype(np.int16)
    pos = np.zeros((4, 4), np.int16)
    pos[:, :3] = q  # rows padded to 4-byte alignment with byteStride 8
    bin_data = pos.tobytes() + UV.tobytes() + F.tobytes()
    doc = scene_doc(
        extensionsUsed=["KHR_mesh_quantization"], extensionsRequired=["KHR_mesh_quantization"],
        buffers=[{"byteLength": len(bin_data)}],
        bufferViews=[{"buffer": 0, "byteOffset": 0, "byteLength": 32, "byteStride": 8},
                     {"buffer": 0, "byteOffset": 32, "byteLength": 32},
                     {"buffer": 0, "byteOffset": 64, "byteLength": 24}],
        accessors=[{"bufferView": 0, "componentType": INT16, "type": "VEC3", "count": 4},
                   {"bufferView": 1, "componentType": FLOAT, "type": "VEC2", "count": 4},
                   {"bufferView": 2, "componentType": UINT32, "type": "SCALAR", "count": 6}],
        meshes=[{"primitives": [{"attributes": {"POSITION": 0, "TEXCOORD_0": 1}, "indices": 2, "material": 0}]}])
    doc["nodes"][0]["scale"] = [0.001] * 3
    path = tmp_path / "quad.glb"
    path.write_bytes(glb(doc, bin_data))
    check_quad(load_object(path, clean=False), atol=1e-6)


def meshopt_case(case: str):
    doc, bin_data = meshopt_doc()
    ext = doc["bufferViews"][0]["extensions"]["EXT_meshopt_compression"]
    if case == "truncated_stream":
        ext["byteLength"] //= 2
    elif case == "random_stream":
        n = ext["byteLength"]
        bin_data = bytes([0xA0]) + np.random.default_rng(3).bytes(n - 1) + bin_data[n:]
    elif case == "count_disagrees":
        ext["count"] = 5
    elif case == "bad_mode":
        ext["mode"] = "VOXELS"
    elif case == "bad_stride":
        ext["byteStride"] = 6
        doc["bufferViews"][0]["byteLength"] = 24
    elif case == "stream_past_buffer":
        ext["byteLength"] = len(bin_data) + 100
    elif case == "huge_count":
        ext["count"] = 10 ** 9
        doc["bufferViews"][0]["byteLength"] = 12 * 10 ** 9
        doc["buffers"][1]["byteLength"] = 12 * 10 ** 9 + 200
    elif case == "plain_view_of_fallback":
        del doc["bufferViews"][2]["extensions"]
    elif case == "indices_corrupt":
        e2 = doc["bufferViews"][2]["extensions"]["EXT_meshopt_compression"]
        start = e2["byteOffset"]
        bin_data = bin_data[:start] + b"\xe1" + bytes(e2["byteLength"] - 1) + bin_data[start + e2["byteLength"]:]
    elif case == "unknown_required":
        doc["extensionsRequired"].append("EXT_mesh_gpu_instancing")
    return doc, bin_data


@pytest.mark.parametrize("case, reason", [
    ("truncated_stream", "meshopt_decode_error"),
    ("random_stream", "meshopt_decode_error"),
    ("count_disagrees", "meshopt_decode_error"),
    ("bad_mode", "meshopt_decode_error"),
    ("bad_stride", "meshopt_decode_error"),
    ("stream_past_buffer", "buffer_size_mismatch"),
    ("huge_count", "memory_bomb"),
    ("plain_view_of_fallback", "buffer_size_mismatch"),
    ("indices_corrupt", "index_out_of_range"),  # decodes, to indices past the 4 vertices
    ("unknown_required", "unsupported_extension"),
])
def test_a_malformed_meshopt_file_is_refused(tmp_path, case, reason):
    doc, bin_data = meshopt_case(case)
    path = tmp_path / f"{case}.glb"
    path.write_bytes(glb(doc, bin_data))
    assert reason_of(path, max_faces=1000) == reason


def test_a_required_extension_not_honoured_is_named(tmp_path):
    doc, bin_data = meshopt_doc()
    doc["extensionsRequired"] = ["KHR_texture_transform", "EXT_mesh_gpu_instancing", "KHR_gaussian_splatting"]
    path = tmp_path / "m.glb"
    path.write_bytes(glb(doc, bin_data))
    with pytest.raises(MeshError) as exc:
        load_object(path)
    assert exc.value.reason == "unsupported_extension"
    assert "EXT_mesh_gpu_instancing" in exc.value.detail and "KHR_gaussian_splatting" in exc.value.detail
    assert "KHR_texture_transform" not in exc.value.detail  # UVs are read as stored: honoured


# --- COLLADA --------------------------------------------------------------------------------------------

EFFECTS = ('<library_materials><material id="m"><instance_effect url="#fx"/></material></library_materials>'
           '<library_effects><effect id="fx"><profile_COMMON><technique sid="c"><lambert><diffuse>'
           '<color>1 1 1 1</color></diffuse></lambert></technique></profile_COMMON></effect></library_effects>')


def dae_geometry(prim: str = "triangles", p: str = "0 0 1 1 2 2 0 0 2 2 3 3", positions: str = "",
                 gid: str = "g") -> str:
    pos = positions or " ".join(f"{x:g}" for x in V.ravel())
    uv = " ".join(f"{x:g}" for x in UV.ravel())
    inputs = ('<input semantic="VERTEX" source="#v" offset="0"/>'
              '<input semantic="TEXCOORD" source="#t" offset="1" set="0"/>')
    body = {"triangles": f'<triangles count="2" material="mat">{inputs}<p>{p}</p></triangles>',
            "polylist": f'<polylist count="1" material="mat">{inputs}<vcount>4</vcount>'
                        f'<p>0 0 1 1 2 2 3 3</p></polylist>'}[prim]
    return (f'<geometry id="{gid}"><mesh>'
            f'<source id="p"><float_array id="pa" count="12">{pos}</float_array><technique_common>'
            '<accessor source="#pa" count="4" stride="3"><param name="X" type="float"/><param name="Y" '
            'type="float"/><param name="Z" type="float"/></accessor></technique_common></source>'
            f'<source id="t"><float_array id="ta" count="8">{uv}</float_array><technique_common>'
            '<accessor source="#ta" count="4" stride="2"><param name="S" type="float"/><param name="T" '
            'type="float"/></accessor></technique_common></source>'
            '<vertices id="v"><input semantic="POSITION" source="#p"/></vertices>'
            f'{body}</mesh></geometry>')


def dae_node(nid: str = "n", gid: str = "g", matrix: str = "1 0 0 10 0 1 0 0 0 0 1 0 0 0 0 1") -> str:
    return (f'<node id="{nid}"><matrix>{matrix}</matrix><instance_geometry url="#{gid}"><bind_material>'
            '<technique_common><instance_material symbol="mat" target="#m"/></technique_common></bind_material>'
            '</instance_geometry></node>')


def dae(geometry: str | None = None, nodes: str | None = None, extra: str = "",
        head: str = '<?xml version="1.0" encoding="utf-8"?>\n') -> str:
    return (f'{head}<COLLADA xmlns="http://www.collada.org/2005/11/COLLADASchema" version="1.4.1">{extra}{EFFECTS}'
            f'<library_geometries>{geometry or dae_geometry()}</library_geometries>'
            f'<library_visual_scenes><visual_scene id="s">{nodes or dae_node()}</visual_scene>'
            '</library_visual_scenes><scene><instance_visual_scene url="#s"/></scene></COLLADA>')


@pytest.mark.parametrize("prim", ["triangles", "polylist"])
def test_a_collada_quad_loads_with_its_transform_and_uvs(tmp_path, prim):
    path = tmp_path / "quad.DAE"
    path.write_text(dae(dae_geometry(prim)))
    prims = load_object(path, clean=False)
    assert len(prims) == 1 and len(prims[0].F) == 2
    p = prims[0]
    corners = p.V[p.F].reshape(-1, 3)  # trimesh unshares COLLADA corners: compare triangle by triangle
    want = (V + SHIFT)[F].reshape(-1, 3)
    np.testing.assert_allclose(corners, want, atol=1e-6)
    np.testing.assert_allclose(p.UV[p.FUV].reshape(-1, 2), UV[F].reshape(-1, 2), atol=1e-6)  # v not flipped


def test_collada_instances_are_counted_over_the_scene(tmp_path):
    """A library node instanced twice (two transforms): two primitives, each the quad, moved."""
    library = f'<library_nodes>{dae_node("lib", matrix="1 0 0 0 0 1 0 0 0 0 1 0 0 0 0 1")}</library_nodes>'
    nodes = ('<node id="a"><translate>0 0 1</translate><instance_node url="#lib"/></node>'
             '<node id="b"><translate>0 0 2</translate><instance_node url="#lib"/></node>')
    path = tmp_path / "twice.dae"
    path.write_text(dae(nodes=nodes, extra=library))
    prims = load_object(path, clean=False)
    assert sorted(p.V[:, 2].max() for p in prims) == [1, 2]
    assert sum(len(p.F) for p in prims) == 4


SECRET = "secret.txt"


def hostile_dae(case: str, secret: Path) -> bytes:
    good = dae()
    body = good.split("\n", 1)[1]  # without the XML declaration
    nested = "".join(f'<node id="l{i}">' + f'<instance_node url="#l{i - 1}"/>' * 10 + "</node>" for i in range(1, 9))
    return {
        "truncated": good[: len(good) // 2].encode(),
        "not_xml": b"solid cube\nfacet normal 0 0 1\n",
        "binary_garbage": np.random.default_rng(5).bytes(3000),
        "zip_archive": b"PK\x03\x04" + bytes(200),
        "not_collada": b'<?xml version="1.0"?><svg xmlns="http://www.w3.org/2000/svg"/>',
        "billion_laughs": ('<?xml version="1.0"?><!DOCTYPE COLLADA [<!ENTITY a "aaaaaaaaaa">'
                           + "".join(f'<!ENTITY {c} "{("&" + p + ";") * 10}">' for p, c in zip("abcdefgh", "bcdefghi"))
                           + ']>' + body.replace('<node id="n">', '<node id="n" name="&i;">')).encode(),
        "xxe_local_file": (f'<?xml version="1.0"?><!DOCTYPE COLLADA [<!ENTITY x SYSTEM "file://{secret}">]>'
                           + body.replace('<node id="n">', '<node id="n" name="&x;">')).encode(),
        "xxe_parameter_entity": (f'<?xml version="1.0"?><!DOCTYPE COLLADA [<!ENTITY % p SYSTEM "{secret}"> %p;]>'
                                 + body).encode(),
        "external_dtd": (f'<?xml version="1.0"?><!DOCTYPE COLLADA SYSTEM "{secret}">' + body).encode(),
        "entities_in_utf16": ('<?xml version="1.0" encoding="utf-16"?><!DOCTYPE COLLADA [<!ENTITY a "b">]>'
                              + body).encode("utf-16"),
        "negative_index": dae(dae_geometry(p="0 0 -1 1 2 2 0 0 2 2 3 3")).encode(),
        "index_past_the_end": dae(dae_geometry(p="0 0 9 1 2 2 0 0 2 2 3 3")).encode(),
        "nan_position": dae(dae_geometry(positions="nan 0 0 1 0 0 1 1 0 0 1 0")).encode(),
        "no_scene": good.replace('<scene><instance_visual_scene url="#s"/></scene>', "").encode(),
        "node_cycle": dae(nodes='<node id="a"><instance_node url="#b"/></node>',
                          extra='<library_nodes><node id="b"><instance_node url="#a"/></node>'
                                '</library_nodes>').encode(),
        "instance_bomb": dae(nodes='<node id="top"><instance_node url="#l8"/></node>',
                             extra=f'<library_nodes>{dae_node("l0")}{nested}</library_nodes>').encode(),
    }[case]


DAE_HOSTILE = {
    "truncated": "bad_xml", "not_xml": "bad_xml", "binary_garbage": "bad_xml", "zip_archive": "bad_xml",
    "not_collada": "bad_xml", "billion_laughs": "xml_entities", "xxe_local_file": "xml_entities",
    "xxe_parameter_entity": "xml_entities", "external_dtd": "xml_entities", "entities_in_utf16": "xml_entities",
    "negative_index": "index_out_of_range", "index_past_the_end": "load_error",
    "nan_position": "non_finite_vertices", "no_scene": "empty", "node_cycle": "load_error",
    "instance_bomb": "too_many_faces",
}


@pytest.fixture
def opened(guarded):
    """Every file path opened through Python while the test runs (conftest's ``guarded``: the network
    is refused too)."""
    return guarded[0]


@pytest.mark.parametrize("case", sorted(DAE_HOSTILE))
def test_a_hostile_collada_file_is_refused_with_its_reason(tmp_path, case, opened):
    secret = tmp_path / SECRET
    secret.write_text("do not read")
    (tmp_path / "in").mkdir()
    path = tmp_path / "in" / f"{case}.dae"
    path.write_bytes(hostile_dae(case, secret))
    opened.clear()
    assert reason_of(path, max_faces=1000) == DAE_HOSTILE[case]
    assert os.path.realpath(secret) not in opened


def test_collada_image_uris_are_never_read(tmp_path, opened):
    """Images named by <init_from> (escaping the folder, absolute, a URL) are not opened: textures are
    not needed for UVs, and the file loads."""
    secret = tmp_path / SECRET
    secret.write_text("do not read")
    images = ('<library_images><image id="i"><init_from>../secret.txt</init_from></image>'
              f'<image id="j"><init_from>{secret}</init_from></image>'
              '<image id="k"><init_from>http://127.0.0.1:9/x.png</init_from></image></library_images>')
    effect = ('<library_effects><effect id="fx"><profile_COMMON><newparam sid="s"><surface type="2D"><init_from>i'
              '</init_from></surface></newparam><newparam sid="smp"><sampler2D><source>s</source></sampler2D>'
              '</newparam><technique sid="c"><lambert><diffuse><texture texture="smp" texcoord="UV"/></diffuse>'
              '</lambert></technique></profile_COMMON></effect></library_effects>')
    (tmp_path / "in").mkdir()
    path = tmp_path / "in" / "textured.dae"
    path.write_text(dae(extra=images).replace(EFFECTS, EFFECTS.split("<library_effects>")[0] + effect))
    opened.clear()
    prims = load_object(path)
    assert len(prims) == 1 and prims[0].has_uv
    assert os.path.realpath(secret) not in opened
    assert not [p for p in opened if p.startswith(os.path.realpath(tmp_path)) and p != os.path.realpath(path)]


# --- real files -----------------------------------------------------------------------------------------

REAL_DAE = [  # an uppercase .DAE, instance_node, polylist, a name with a space, the largest few
    "aws-robotics+aws-robomaker-bookstore-world/models/aws_robomaker_retail_BookD_01/meshes/aws_BookD_01_visual.DAE",
    "osrf+gazebo_models/drc_practice_valve_wall/meshes/five_dice_wall.dae",
    "osrf+gazebo_models/nist_maze_wall_120/meshes/nist_maze_wall_120.dae",
    "Field-Robotics-Lab+dave/models/dave_robot_models/models/glider_wave/mesh/Wave Glider-Umbilical.dae",
    "aws-robotics+aws-robomaker-hospital-world/models/aws_robomaker_residential_Sofa_01/meshes/aws_Sofa_01.DAE",
    "Field-Robotics-Lab+dave/models/dave_object_models/models/electrical_panel/meshes/Electrical-Socket.dae",
]
DRACO_FILE = "playcanvas+engine/examples/assets/models/chess-board.glb"


def manifest(data: Path) -> dict[str, dict]:
    with open(data / "artist" / "realistic" / "MANIFEST.csv", newline="") as fh:
        return {r["file"]: r for r in csv.DictReader(fh)}


def manifest_faces(row: dict) -> int:
    m = re.search(r"instanced: (\d+) faces", row["notes"])
    return int(m.group(1)) if m else int(row["faces"])


@pytest.mark.parametrize("name", REAL_DAE)
def test_real_collada_files_have_the_manifests_face_count(data, name):
    file = f"artist/realistic/{name}"
    row = manifest(data)[file]
    prims = load_object(data / file, clean=False)
    assert sum(len(p.F) for p in prims) == manifest_faces(row)
    assert all(p.has_uv for p in prims) == (row["uv_loaded"] == "all")
    assert all(np.isfinite(p.V).all() for p in prims)


def test_the_real_draco_file_decodes_with_real_data(data):
    file = f"artist/realistic/{DRACO_FILE}"
    raw = (data / file).read_bytes()
    assert b"KHR_draco_mesh_compression" in raw[:20 + struct.unpack("<I", raw[12:16])[0]]
    prims = load_object(data / file, clean=False)
    assert sum(len(p.F) for p in prims) == manifest_faces(manifest(data)[file])
    for p in prims:
        assert p.has_uv
        assert np.ptp(p.V, axis=0).min() > 0 and np.abs(p.V).max() > 0  # not zeros, not constant
        assert np.ptp(p.UV, axis=0).min() > 0
    clean = load_object(data / file)
    assert sum(len(p.F) for p in clean) > 0.9 * sum(len(p.F) for p in prims)
