"""A corpus of hostile mesh files, written in code (no binary fixtures).

:func:`write_corpus` writes every case under a folder and returns them as
:class:`Case` rows: where the file is, which stage names it and with which
reason.  GLB and glTF files are assembled by hand with ``struct`` and ``json``
(:func:`gltf_doc`, :func:`glb`), OBJ, PLY and OFF files are text.  Every file is
a few kilobytes, whatever it declares.
"""
from __future__ import annotations

import base64
import json
import struct
from dataclasses import dataclass
from pathlib import Path

import numpy as np

#: the limits the corpus is meant to be read with (``ingest.max_faces`` / ``max_file_bytes``)
MAX_FACES = 1000
MAX_FILE_BYTES = 200_000

JSON_CHUNK, BIN_CHUNK = 0x4E4F534A, 0x004E4942
FLOAT, UINT32 = 5126, 5125
MATERIAL = {"pbrMetallicRoughness": {"baseColorFactor": [1, 1, 1, 1]}}  # trimesh reads UVs only with one


@dataclass(frozen=True)
class Case:
    path: str     # relative to the corpus folder (the curation object id)
    reason: str   # the expected reason code
    stage: str    # "ingest" (load_object refuses the file) or "filter" (loads; its islands are refused)
    what: str     # what is wrong with it


def grid_mesh(n: int = 3, m: int | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(V, F, UV)`` of a planar ``n x m`` grid with per-vertex UVs (``2nm`` triangles)."""
    m = n if m is None else m
    u, v = np.meshgrid(np.linspace(0, 1, n + 1), np.linspace(0, 1, m + 1), indexing="xy")
    UV = np.column_stack([u.ravel(), v.ravel()])
    V = np.column_stack([UV, 0.1 * UV[:, 0] * UV[:, 1]])
    idx = np.arange((n + 1) * (m + 1)).reshape(m + 1, n + 1)
    a, b, c, d = idx[:-1, :-1].ravel(), idx[:-1, 1:].ravel(), idx[1:, 1:].ravel(), idx[1:, :-1].ravel()
    F = np.concatenate([np.column_stack([a, b, c]), np.column_stack([a, c, d])])
    return V, F, UV


def moebius(n: int = 12, radius: float = 1.0, width: float = 0.3) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A Moebius strip (one half twist, ``2n`` vertices and triangles) with per-vertex UVs: the
    top view, so every shared edge agrees in UV and the whole non-orientable strip is one island."""
    t = 2 * np.pi * np.arange(n) / n
    radial = np.column_stack([np.cos(t), np.sin(t), np.zeros(n)])
    d = np.cos(t / 2)[:, None] * radial + np.sin(t / 2)[:, None] * [0.0, 0.0, 1.0]
    V = np.concatenate([radius * radial + width * d, radius * radial - width * d])  # top i, bottom n + i
    F = []
    for i in range(n):
        a, b = i, n + i
        c, e = (i + 1, n + i + 1) if i + 1 < n else (n, 0)  # the twist swaps top and bottom
        F += [[a, b, e], [a, e, c]]
    return V, np.array(F), V[:, :2].copy()


def nonmanifold() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A 2 x 2 grid plus a fin on an interior edge: that edge is in three faces, UVs agree on it."""
    V, F, UV = grid_mesh(2)
    a, b = F[0][0], F[0][2]  # the diagonal of the first quad: an interior edge
    fin = 0.5 * (V[a] + V[b]) + [0.0, 0.0, 0.5]
    V = np.concatenate([V, [fin]])
    UV = np.concatenate([UV, [[0.9, 0.1]]])
    return V, np.concatenate([F, [[a, b, len(V) - 1]]]), UV


# ---------------------------------------------------------------------------------------------- glTF

def gltf_doc(V, F, UV, *, buffer: dict | None = None, images: list | None = None) -> tuple[dict, bytes]:
    """A one-mesh glTF document and its binary buffer: positions, UVs, uint32 indices."""
    pos = np.asarray(V, "<f4").tobytes()
    tex = np.asarray(UV, "<f4").tobytes()
    idx = np.asarray(F, "<u4").tobytes()
    data = pos + tex + idx
    doc = {
        "asset": {"version": "2.0"}, "scene": 0, "scenes": [{"nodes": [0]}], "nodes": [{"mesh": 0, "name": "m"}],
        "meshes": [{"name": "m", "primitives": [
            {"attributes": {"POSITION": 0, "TEXCOORD_0": 1}, "indices": 2, "material": 0}]}],
        "materials": [dict(MATERIAL)],
        "buffers": [{"byteLength": len(data), **(buffer or {})}],
        "bufferViews": [{"buffer": 0, "byteOffset": 0, "byteLength": len(pos)},
                        {"buffer": 0, "byteOffset": len(pos), "byteLength": len(tex)},
                        {"buffer": 0, "byteOffset": len(pos) + len(tex), "byteLength": len(idx)}],
        "accessors": [
            {"bufferView": 0, "componentType": FLOAT, "count": len(V), "type": "VEC3",
             "min": np.min(V, 0).tolist(), "max": np.max(V, 0).tolist()},
            {"bufferView": 1, "componentType": FLOAT, "count": len(V), "type": "VEC2"},
            {"bufferView": 2, "componentType": UINT32, "count": 3 * len(F), "type": "SCALAR"}],
    }
    if images is not None:
        doc["images"] = images
        doc["textures"] = [{"source": 0}]
        doc["materials"][0] = {"pbrMetallicRoughness": {"baseColorTexture": {"index": 0}}}
    return doc, data


def _pad(b: bytes, fill: bytes) -> bytes:
    return b + fill * (-len(b) % 4)


def glb(doc: dict | bytes, data: bytes = b"", *, magic: bytes = b"glTF", version: int = 2,
        length: int | None = None, extra_chunks: tuple[tuple[int, bytes], ...] = ()) -> bytes:
    """Assemble a GLB: 12-byte header, JSON chunk, BIN chunk (when ``data``), then ``extra_chunks``."""
    js = _pad(doc if isinstance(doc, bytes) else json.dumps(doc).encode(), b" ")
    body = struct.pack("<II", len(js), JSON_CHUNK) + js
    if data:
        data = _pad(data, b"\0")
        body += struct.pack("<II", len(data), BIN_CHUNK) + data
    for kind, payload in extra_chunks:
        body += struct.pack("<II", len(payload), kind) + payload
    return magic + struct.pack("<II", version, 12 + len(body) if length is None else length) + body


def good_glb() -> bytes:
    return glb(*gltf_doc(*grid_mesh(3)))


# ----------------------------------------------------------------------------------------------- OBJ

def obj_text(V, F, UV=None) -> str:
    lines = [f"v {x!r} {y!r} {z!r}" for x, y, z in np.asarray(V, float).tolist()]
    if UV is not None:
        lines += [f"vt {u!r} {v!r}" for u, v in np.asarray(UV, float).tolist()]
        lines += ["f " + " ".join(f"{i + 1}/{i + 1}" for i in f) for f in np.asarray(F).tolist()]
    else:
        lines += ["f " + " ".join(str(i + 1) for i in f) for f in np.asarray(F).tolist()]
    return "\n".join(lines) + "\n"


TRI = "v 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nvt 1 0\nvt 0 1\n"

#: legal OBJ: negative indices count back from the last vertex *so far*, vertices and faces interleave
NEGATIVE_OK = ("v 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nvt 1 0\nvt 0 1\nf -3/-3 -2/-2 -1/-1\n"
               "v 5 0 0\nv 6 0 0\nv 5 1 0\nvt 0.5 0\nvt 1 0\nvt 0.5 1\nf -3/-3 -2/-2 -1/-1\n")


def good_obj() -> str:
    return obj_text(*grid_mesh(3))


# -------------------------------------------------------------------------------------------- corpus

def write_corpus(root: Path) -> list[Case]:
    """Write every hostile case under ``root``; returns the cases.

    The glTF path-escape cases point at ``root/../etc/passwd`` and ``root/../secret.png``, outside
    ``root``: sentinels are written there (and decoys named like them inside ``root/gltf``), so a
    loader that followed the URI, or fell back to the file name, would find something to read.
    """
    root = Path(root)
    cases: list[Case] = []

    def put(rel: str, content: bytes | str, reason: str, what: str, stage: str = "ingest") -> None:
        p = root / rel
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_bytes(content.encode() if isinstance(content, str) else content)
        cases.append(Case(rel, reason, stage, what))

    V, F, UV = grid_mesh(3)
    doc, data = gltf_doc(V, F, UV)
    good = glb(doc, data)

    # --- GLB container
    put("glb/truncated.glb", good[: len(good) // 2], "load_error", "cut in half")
    put("glb/header_only.glb", good[:7], "load_error", "shorter than the 12-byte header")
    put("glb/wrong_magic.glb", b"glTG" + good[4:], "load_error", "magic is not glTF")
    put("glb/wrong_version.glb", glb(doc, data, version=1), "load_error", "GLB version 1")
    put("glb/length_mismatch.glb", glb(doc, data, length=len(good) + 4096), "load_error",
        "header declares more bytes than the file has")
    huge_chunk = bytearray(good)
    struct.pack_into("<I", huge_chunk, 12, 0xFFFFFFF0)
    put("glb/huge_json_chunk.glb", bytes(huge_chunk), "load_error", "JSON chunk declares 4 GiB")
    put("glb/bad_json.glb", glb(b"{not json", data), "load_error", "JSON chunk is not JSON")
    put("glb/no_bin_chunk.glb", glb(doc), "buffer_size_mismatch", "buffer 0 declared, no BIN chunk")
    bomb = json.loads(json.dumps(doc))
    bomb["buffers"][0]["byteLength"] = 1 << 40
    put("glb/memory_bomb_buffer.glb", glb(bomb, data), "buffer_size_mismatch", "buffer declares 1 TiB")
    view = json.loads(json.dumps(doc))
    view["bufferViews"][2]["byteLength"] = 1 << 33
    put("glb/memory_bomb_view.glb", glb(view, data), "buffer_size_mismatch", "buffer view declares 8 GiB")
    acc = json.loads(json.dumps(doc))
    acc["accessors"][0]["count"] = (1 << 31) - 1
    put("glb/memory_bomb_accessor.glb", glb(acc, data), "buffer_size_mismatch",
        "accessor declares 2^31 vertices in a small view")
    nobuf = json.loads(json.dumps(doc))
    nobuf["accessors"][0] = {"componentType": FLOAT, "count": 1 << 31, "type": "VEC3"}
    put("glb/memory_bomb_bufferless.glb", glb(nobuf, data), "memory_bomb",
        "accessor of 2^31 zero-filled vertices (no buffer view)")
    cyc = json.loads(json.dumps(doc))
    cyc["nodes"] = [{"mesh": 0, "children": [1]}, {"mesh": 0, "children": [0]}]
    put("glb/node_cycle.glb", glb(cyc, data), "load_error", "node 0 and 1 are each other's child")
    pts = json.loads(json.dumps(doc))
    pts["meshes"][0]["primitives"][0]["mode"] = 0
    put("glb/zero_faces.glb", glb(pts, data), "empty", "a POINTS primitive: no triangles")
    Vn = V.copy()
    Vn[4] = [np.nan, 0, np.inf]
    put("glb/nan.glb", glb(*gltf_doc(Vn, F, UV)), "non_finite_vertices", "NaN and Inf positions")
    put("glb/index_out_of_range.glb", glb(*gltf_doc(V, np.where(F == 5, 999, F), UV)), "index_out_of_range",
        "an index past the last vertex")
    Vb, Fb, UVb = grid_mesh(25, 21)  # 1050 faces
    put("glb/too_many_faces.glb", glb(*gltf_doc(Vb, Fb, UVb)), "too_many_faces", f"{len(Fb)} faces > {MAX_FACES}")
    put("glb/too_large.glb", glb(doc, data, extra_chunks=((0x4B4E554A, b"\0" * MAX_FILE_BYTES),)),
        "file_too_large", f"over {MAX_FILE_BYTES} bytes (padding in an unknown chunk)")

    # --- glTF URIs: nothing outside the file's folder is read, nothing with a scheme is followed
    for sentinel in (root.parent / "etc" / "passwd", root.parent / "secret.png", root / "gltf" / "passwd",
                     root / "gltf" / "secret.png"):
        sentinel.parent.mkdir(parents=True, exist_ok=True)
        sentinel.write_bytes(data)  # a perfectly readable buffer, were it ever opened
    (root / "gltf" / "buffer.bin").write_bytes(data)  # the buffer of the cases whose image is the problem

    def gltf(rel, reason, what, buffer=None, images=None, mesh=(V, F, UV)):
        d, _ = gltf_doc(*mesh, buffer=buffer or {"uri": "buffer.bin"}, images=images)
        put(rel, json.dumps(d), reason, what)

    gltf("gltf/escape.gltf", "uri_escape", "buffer ../../etc/passwd", {"uri": "../../etc/passwd"})
    gltf("gltf/escape_absolute.gltf", "uri_escape", "buffer /etc/passwd (absolute)",
         {"uri": str(root.parent / "etc" / "passwd")})
    gltf("gltf/escape_encoded.gltf", "uri_escape", "buffer %2e%2e/%2e%2e/etc/passwd",
         {"uri": "%2e%2e/%2e%2e/etc/passwd"})
    gltf("gltf/escape_image.gltf", "uri_escape", "image ../secret.png", images=[{"uri": "../secret.png"}])
    gltf("gltf/http_buffer.gltf", "uri_scheme", "buffer http://", {"uri": "http://127.0.0.1:9/buffer.bin"})
    gltf("gltf/https_image.gltf", "uri_scheme", "image https://", images=[{"uri": "https://127.0.0.1:9/t.png"}])
    gltf("gltf/file_uri.gltf", "uri_scheme", "buffer file:///etc/passwd", {"uri": "file:///etc/passwd"})
    gltf("gltf/bad_base64.gltf", "bad_data_uri", "data URI with invalid base64",
         {"uri": "data:application/octet-stream;base64,AAAA!!!!" + "A" * 8})
    gltf("gltf/data_not_base64.gltf", "bad_data_uri", "data URI without ;base64",
         {"uri": "data:application/octet-stream,%00%01"})
    short = "data:application/octet-stream;base64," + base64.b64encode(data[:40]).decode()
    gltf("gltf/data_too_short.gltf", "buffer_size_mismatch", "data URI shorter than byteLength", {"uri": short})
    gltf("gltf/missing_buffer.gltf", "missing_dependency", "buffer file is missing", {"uri": "nope.bin"})
    (root / "gltf" / "small.bin").write_bytes(data[:64])
    gltf("gltf/external_too_short.gltf", "buffer_size_mismatch", "external buffer shorter than byteLength",
         {"uri": "small.bin"})

    # --- OBJ
    put("obj/negative_out_of_range.obj", TRI + "f -1/-1 -2/-2 -9/-3\n", "index_out_of_range",
        "index -9 with 3 vertices so far")
    put("obj/negative_before_defined.obj", "v 0 0 0\nf -1 -2 -3\nv 1 0 0\nv 0 1 0\n", "index_out_of_range",
        "negative indices reach back before the first vertex (only 1 defined so far)")
    put("obj/zero_index.obj", TRI + "f 0/1 1/2 2/3\n", "index_out_of_range", "index 0 (OBJ counts from 1)")
    put("obj/out_of_range.obj", TRI + "f 1/1 2/2 99/3\n", "index_out_of_range", "vertex index 99 of 3")
    put("obj/uv_out_of_range.obj", TRI + "f 1/1 2/2 3/99\n", "index_out_of_range", "UV index 99 of 3")
    put("obj/nan.obj", TRI.replace("v 0 0 0", "v nan 0 0") + "f 1/1 2/2 3/3\n", "non_finite_vertices", "NaN")
    put("obj/inf.obj", TRI.replace("v 1 0 0", "v inf 0 -inf") + "f 1/1 2/2 3/3\n", "non_finite_vertices", "Inf")
    put("obj/nan_uv.obj", TRI.replace("vt 1 0", "vt nan 0") + "f 1/1 2/2 3/3\n", "non_finite_uv", "NaN UV")
    put("obj/zero_faces.obj", TRI, "empty", "vertices, no faces")
    put("obj/garbage.obj", bytes(range(256)) * 8, "empty", "binary junk: nothing an OBJ reader can use")
    put("obj/too_many_faces.obj", obj_text(Vb, Fb, UVb), "too_many_faces", f"{len(Fb)} faces > {MAX_FACES}")

    # --- PLY / OFF headers that declare more than the limit (or than the file holds)
    put("ply/too_many_faces.ply", "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
        "property float z\nelement face 4000000000\nproperty list uchar int vertex_indices\nend_header\n"
        "0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n", "too_many_faces", "header declares 4e9 faces")
    put("ply/vertex_bomb.ply", b"ply\nformat binary_little_endian 1.0\nelement vertex 2000000000\n"
        b"property float x\nproperty float y\nproperty float z\nelement face 1\n"
        b"property list uchar int vertex_indices\nend_header\n" + b"\0" * 64, "buffer_size_mismatch",
        "binary header declares 24 GB of vertices in a 64-byte body")
    put("off/too_many_faces.off", "OFF\n3 4000000000 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n", "too_many_faces",
        "header declares 4e9 faces")

    # --- loadable meshes whose islands the filter refuses
    put("topology/moebius.obj", obj_text(*moebius()), "not_disk", "a Moebius strip: one non-orientable island",
        stage="filter")
    put("topology/nonmanifold.obj", obj_text(*nonmanifold()), "non_manifold", "an edge in three faces",
        stage="filter")
    return cases
