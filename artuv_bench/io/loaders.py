"""Read mesh files into flattened primitives (node transforms applied), with clean-up.

Parsing is trimesh's; this module validates, flattens scenes, keeps each
primitive's own UVs and removes duplicate and degenerate faces on the
position-welded mesh (with trimesh's own face tests).
"""
from __future__ import annotations

import base64
import binascii
import io
import json
import logging
import os
import re
import struct
from pathlib import Path
from urllib.parse import unquote

import numpy as np

from .blender_import import BLENDER_FORMATS, is_blender_format, load_blender
from ..geometry import weld  # noqa: F401  (geometry; kept importable from here)
from ..geometry.mesh import Mesh, MeshError
from .checks import checked_size, clean_mesh, validate_arrays

FORMATS = {".glb": "glb", ".gltf": "gltf", ".obj": "obj", ".ply": "ply", ".off": "off", ".dae": "dae"}

FORMATS.update(BLENDER_FORMATS)  # .fbx .blend .usd .usda .usdc .usdz .abc .stl: Blender's importers


def format_of(path: str | Path) -> str:
    return FORMATS.get(Path(path).suffix.lower(), "")


# --- checks before parsing ------------------------------------------------------------------------
# trimesh trusts what a file declares: a GLB chunk or buffer length, an accessor count, a URI.  These
# checks read only headers (and a glTF's JSON) and refuse, with a reason, whatever would make it read
# outside the file's folder, fetch anything, allocate far more than the file holds, or exceed the
# face limit.  See docs/curation.md, "Hostile inputs and limits".

GLB_MAGIC, GLB_JSON, GLB_BIN = b"glTF", 0x4E4F534A, 0x004E4942
_COMPONENT_BYTES = {5120: 1, 5121: 1, 5122: 2, 5123: 2, 5125: 4, 5126: 4}
_TYPE_SIZE = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT2": 4, "MAT3": 9, "MAT4": 16}
#: ``{ [ ,`` characters a glTF JSON may hold: a bound on the Python objects parsing it creates
MAX_JSON_TOKENS = 5_000_000
#: buffer views (and accessors) are copied out of their buffers: their total may exceed the
#: buffers' (views may overlap) by this factor plus ``_SLACK`` bytes
_COPY_FACTOR, _SLACK = 2, 1 << 20
_SCHEME = re.compile(r"^[A-Za-z][A-Za-z0-9+.\-]*:")


def _int(value, what: str, minimum: int = 0) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
        raise MeshError("load_error", f"{what} must be an integer >= {minimum}, not {value!r}"[:300])
    return value


def _index(value, n: int, what: str) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or not 0 <= value < n:
        raise MeshError("load_error", f"{what} = {value!r} does not name one of {n}"[:300])
    return value


def _items(doc: dict, key: str, what: str = "") -> list:
    value = doc.get(key, [])
    if not isinstance(value, list) or not all(isinstance(v, dict) for v in value):
        raise MeshError("load_error", f"{what or key} must be a list of objects")
    return value


def _uri(uri, folder: Path, what: str, required: bool) -> int:
    """Check one glTF ``uri``; returns the bytes it holds (0 for a missing optional file).

    Allowed: base64 ``data:`` URIs (decoded strictly) and relative paths that stay inside
    ``folder`` (the file's own folder, symlinks resolved) as written and percent-decoded.
    Anything with a scheme is refused, never fetched.
    """
    if not isinstance(uri, str):
        raise MeshError("load_error", f"{what}.uri must be a string")
    u = uri.strip()
    if u[:5].lower() == "data:":
        header, comma, payload = u[5:].partition(",")
        if not comma or not header.lower().endswith(";base64"):
            raise MeshError("bad_data_uri", f"{what}: only base64 data URIs are read, not {u[:60]!r}")
        try:
            return len(base64.b64decode(payload, validate=True))
        except (binascii.Error, ValueError) as exc:
            raise MeshError("bad_data_uri", f"{what}: invalid base64 in its data URI ({exc})") from None
    scheme = _SCHEME.match(u)
    if scheme and len(scheme.group(0)) > 2:  # "C:" is a drive letter: an absolute path, below
        raise MeshError("uri_scheme", f"{what}: {uri[:80]!r} has a URI scheme ({scheme.group(0)}); only "
                                      "relative paths inside the file's folder and base64 data URIs are read, "
                                      "nothing is fetched")
    root = folder.resolve()
    for name in dict.fromkeys([u, unquote(u), u.replace("\\", "/"), unquote(u).replace("\\", "/")]):
        target = (root / name).resolve()
        if scheme or name.startswith(("/", "\\")) or not target.is_relative_to(root):
            raise MeshError("uri_escape", f"{what}: {uri[:80]!r} points outside the file's folder {root} "
                                          f"(to {target}); it is not read")
    target = root / u
    if target.is_file():
        return target.stat().st_size
    if required:
        raise MeshError("missing_dependency", f"{what}: {uri[:80]!r} not found in {root}")
    return 0


def _read_glb(path: Path, size: int) -> tuple[bytes, int | None, int]:
    """``(JSON chunk, BIN chunk length or None, BIN chunk offset)`` of a GLB whose header and chunk lengths agree
    with the file."""
    if size < 12:
        raise MeshError("load_error", f"truncated GLB: {size} bytes, shorter than its 12-byte header")
    with open(path, "rb") as fh:
        magic, (version, length) = fh.read(4), struct.unpack("<II", fh.read(8))
        if magic != GLB_MAGIC:
            raise MeshError("load_error", f"not a GLB: magic {magic!r}, expected {GLB_MAGIC!r}")
        if version != 2:
            raise MeshError("load_error", f"GLB version {version}: only glTF 2 is read")
        if length != size:
            raise MeshError("load_error", f"{'truncated' if length > size else 'trailing bytes after the'} GLB: "
                                          f"its header declares {length} bytes, the file has {size}")
        pos, n_chunks, js, bin_len, bin_at = 12, 0, None, None, 0
        while pos < size:
            if size - pos < 8:
                raise MeshError("load_error", f"truncated GLB: {size - pos} stray bytes at offset {pos}")
            clen, ctype = struct.unpack("<II", fh.read(8))
            if clen > size - pos - 8:
                raise MeshError("load_error", f"truncated GLB: chunk {n_chunks} declares {clen} bytes, "
                                              f"{size - pos - 8} remain in the file")
            if n_chunks == 0:
                if ctype != GLB_JSON:
                    raise MeshError("load_error", f"the first GLB chunk is type {ctype:#x}, not JSON")
                js = fh.read(clen)
            else:
                if ctype == GLB_BIN:
                    if bin_len is not None:
                        raise MeshError("load_error", "a GLB with two BIN chunks")
                    bin_len, bin_at = clen, pos + 8
                fh.seek(clen, os.SEEK_CUR)  # unknown chunk types are skipped, as the spec says
            n_chunks, pos = n_chunks + 1, pos + 8 + clen
    if js is None:
        raise MeshError("load_error", "a GLB without its JSON chunk")
    return js, bin_len, bin_at


def _gltf_faces(doc: dict, accessors: list) -> tuple[int, int]:
    """Triangles the meshes declare (from accessor counts): ``(all meshes, as the default scene places them)``."""
    per_mesh = []
    for mi, m in enumerate(_items(doc, "meshes")):
        n = 0
        for pi, p in enumerate(_items(m, "primitives", f"meshes[{mi}].primitives")):
            attributes = p.get("attributes", {})
            if not isinstance(attributes, dict):
                raise MeshError("load_error", f"meshes[{mi}].primitives[{pi}].attributes must be an object")
            source = p["indices"] if "indices" in p else attributes.get("POSITION")
            if p.get("mode", 4) in (4, 5) and source is not None:  # triangles, triangle strip
                k = accessors[_index(source, len(accessors), f"meshes[{mi}].primitives[{pi}] indices")]["count"]
                n += k // 3 if p.get("mode", 4) == 4 else max(k - 2, 0)
        per_mesh.append(n)
    nodes, scenes = _items(doc, "nodes"), _items(doc, "scenes")
    placed = 0
    if scenes:
        scene = scenes[_index(doc.get("scene", 0), len(scenes), "scene")]
        state = [0] * len(nodes)  # 0 unseen, 1 on the path, 2 done
        stack = [(_index(r, len(nodes), "scene root"), False) for r in scene.get("nodes", [])]
        while stack:
            k, leaving = stack.pop()
            if leaving:
                state[k] = 2
                continue
            if state[k] == 1:
                raise MeshError("load_error", f"the node hierarchy has a cycle through node {k}")
            if state[k] == 2:
                continue
            state[k] = 1
            node = nodes[k]
            if "mesh" in node:
                placed += per_mesh[_index(node["mesh"], len(per_mesh), f"nodes[{k}].mesh")]
            stack.append((k, True))
            children = node.get("children", [])
            if not isinstance(children, list):
                raise MeshError("load_error", f"nodes[{k}].children must be a list")
            stack.extend((_index(c, len(nodes), f"nodes[{k}].children"), False) for c in children)
    return sum(per_mesh), placed


def _check_gltf(js: bytes, folder: Path, bin_len: int | None, size: int, *, glb: bool, max_faces: int,
                max_file_bytes: int) -> dict:
    """Validate a glTF document's URIs, declared sizes and face count against what exists; returns it."""
    tokens = js.count(b"{") + js.count(b"[") + js.count(b",")
    if tokens > MAX_JSON_TOKENS:
        raise MeshError("memory_bomb", f"its JSON has {tokens} objects, lists and items > {MAX_JSON_TOKENS}")
    try:
        doc = json.loads(js.decode("utf-8-sig"))
    except (ValueError, RecursionError) as exc:
        raise MeshError("load_error", f"the glTF JSON does not parse: {type(exc).__name__}: {exc}"[:300]) from None
    if not isinstance(doc, dict):
        raise MeshError("load_error", "the glTF JSON is not an object")
    _check_extensions(doc)
    buffers, views, accessors = _items(doc, "buffers"), _items(doc, "bufferViews"), _items(doc, "accessors")
    total = size
    buffer_len, fallback = [], set()
    for i, b in enumerate(buffers):
        declared = _int(b.get("byteLength"), f"buffers[{i}].byteLength", 1)
        if "uri" in b:
            have = _uri(b["uri"], folder, f"buffers[{i}]", required=True)
            where = "its data URI" if b["uri"].strip()[:5].lower() == "data:" else "its file"
            total += have if where == "its file" else 0
        elif glb and i == 0:
            if bin_len is None:
                raise MeshError("buffer_size_mismatch", "buffers[0] lives in the GLB's BIN chunk, which is missing")
            have, where = bin_len, "the BIN chunk"
        elif _is_fallback(b):  # EXT_meshopt_compression: no data, every view of it is compressed elsewhere
            have, where = declared, "(a meshopt fallback buffer)"
            fallback.add(i)
        else:
            raise MeshError("load_error", f"buffers[{i}] has no uri (only a GLB's buffer 0 may omit it)")
        if declared > have:
            raise MeshError("buffer_size_mismatch", f"buffers[{i}] declares {declared} bytes, {where} holds {have}")
        buffer_len.append(declared)
    for i, img in enumerate(_items(doc, "images")):
        if "uri" in img:
            total += _uri(img["uri"], folder, f"images[{i}]", required=False)
    if total > max_file_bytes:
        raise MeshError("file_too_large", f"{total} bytes with its external buffers and images > {max_file_bytes}")
    view_bytes = 0
    for i, v in enumerate(views):
        b = _index(v.get("buffer"), len(buffers), f"bufferViews[{i}].buffer")
        start = _int(v.get("byteOffset", 0), f"bufferViews[{i}].byteOffset")
        length = _int(v.get("byteLength"), f"bufferViews[{i}].byteLength", 1)
        _int(v.get("byteStride", 1), f"bufferViews[{i}].byteStride", 1)
        if start + length > buffer_len[b]:
            raise MeshError("buffer_size_mismatch", f"bufferViews[{i}] spans bytes {start}..{start + length} of "
                                                    f"buffers[{b}], which declares {buffer_len[b]}")
        view_bytes += length
    decoded = _check_meshopt(doc, buffer_len, fallback, max_faces, max_file_bytes)
    have = sum(n for i, n in enumerate(buffer_len) if i not in fallback) + decoded
    if view_bytes > _COPY_FACTOR * have + _SLACK:
        raise MeshError("memory_bomb", f"buffer views total {view_bytes} bytes over {have} bytes of buffers")
    accessor_bytes = 0
    for i, a in enumerate(accessors):
        what = f"accessors[{i}]"
        if a.get("componentType") not in _COMPONENT_BYTES or a.get("type") not in _TYPE_SIZE:
            raise MeshError("load_error", f"{what}: unknown componentType {a.get('componentType')!r} "
                                          f"or type {a.get('type')!r}"[:300])
        n = _int(a.get("count"), f"{what}.count")
        item = _COMPONENT_BYTES[a["componentType"]] * _TYPE_SIZE[a["type"]]
        if "bufferView" in a:
            vi = _index(a["bufferView"], len(views), f"{what}.bufferView")
            stride = views[vi].get("byteStride") or item
            need = _int(a.get("byteOffset", 0), f"{what}.byteOffset") + ((n - 1) * stride + item if n else 0)
            if need > views[vi]["byteLength"]:
                raise MeshError("buffer_size_mismatch", f"{what} declares {n} items: {need} bytes of "
                                                        f"bufferViews[{vi}], which holds {views[vi]['byteLength']}")
            accessor_bytes += n * item
        elif n > 3 * max_faces:
            raise MeshError("memory_bomb", f"{what} declares {n} zero-filled items with no buffer view "
                                           f"(> 3 x max_faces = {3 * max_faces})")
    if accessor_bytes > _COPY_FACTOR * view_bytes + _SLACK:
        raise MeshError("memory_bomb", f"accessors total {accessor_bytes} bytes over {view_bytes} bytes of views")
    faces, placed = _gltf_faces(doc, accessors)
    if max(faces, placed) > max_faces:
        raise MeshError("too_many_faces", f"{max(faces, placed)} faces declared > {max_faces}")
    return doc


_OBJ_FACE = re.compile(rb"\nf[ \t]([^\n]*)")  # face lines, as trimesh finds them: at the start of a line
_OBJ_ZERO = tuple(a + b"0" + b for a in (b" ", b"\t", b"/") for b in (b" ", b"\t", b"/", b"\r"))
_OBJ_KINDS = ("vertex", "UV", "normal")


def _obj_indices(data: bytes) -> bytes | None:
    """Check every OBJ face index; returns the text with negative indices made absolute (None if none were).

    Negative indices are legal OBJ: ``-1`` is the last vertex (UV, normal) defined *so far*.  trimesh
    counts them from the end of the file instead, and takes index 0 for the first vertex.
    """
    counts, top, out, changed = [0, 0, 0], [(0, 0), (0, 0), (0, 0)], [], False
    for lineno, line in enumerate(data.split(b"\n"), 1):
        words = line.split(None, 1) if line[:1] not in (b" ", b"\t") else []  # trimesh reads column 0 only
        key = words[0] if words else b""
        if key in (b"v", b"vt", b"vn") and line[len(key):len(key) + 1] == b" ":
            counts[(b"v", b"vt", b"vn").index(key)] += 1
        elif key == b"f":
            tokens = line.split()[1:]
            for t, tok in enumerate(tokens):
                parts = tok.split(b"/")
                for k, c in enumerate(parts[:3]):
                    try:
                        i = int(c)
                    except ValueError:
                        continue  # empty (v//vn) or not a number: trimesh's to judge
                    if i == 0:
                        raise MeshError("index_out_of_range", f"line {lineno}: {_OBJ_KINDS[k]} index 0 "
                                                              "(OBJ indices count from 1)")
                    if i < 0:
                        if counts[k] + i < 0:
                            raise MeshError("index_out_of_range",
                                            f"line {lineno}: {_OBJ_KINDS[k]} index {i} reaches before the "
                                            f"first one ({counts[k]} defined so far)")
                        parts[k], changed = b"%d" % (counts[k] + i + 1), True
                    elif i > top[k][0]:
                        top[k] = (i, lineno)
                tokens[t] = b"/".join(parts)
            line = b"f " + b" ".join(tokens)
        out.append(line)
    for k, (i, lineno) in enumerate(top):
        if i > counts[k]:
            raise MeshError("index_out_of_range",
                            f"line {lineno}: {_OBJ_KINDS[k]} index {i}, the file has {counts[k]}")
    return b"\n".join(out) if changed else None


def _check_obj(data: bytes, max_faces: int) -> bytes | None:
    faces = data.count(b"\nf ") + data.count(b"\nf\t") + data.startswith((b"f ", b"f\t"))
    if faces > max_faces:
        raise MeshError("too_many_faces", f"at least {faces} faces (f lines) > {max_faces}")
    lines = _OBJ_FACE.findall(data) + ([data.split(b"\n", 1)[0]] if data[:1] == b"f" else [])
    text = b" " + b" \n ".join(lines) + b" "
    if b"-" in text or any(z in text for z in _OBJ_ZERO):  # a negative or a zero index: resolve or refuse
        return _obj_indices(data)
    return None


_PLY_BYTES = {"char": 1, "uchar": 1, "int8": 1, "uint8": 1, "short": 2, "ushort": 2, "int16": 2, "uint16": 2,
              "int": 4, "uint": 4, "int32": 4, "uint32": 4, "float": 4, "float32": 4, "double": 8, "float64": 8}


def _check_ply(path: Path, size: int, max_faces: int) -> None:
    """Face count and, for binary PLY, the body size the header declares."""
    with open(path, "rb") as fh:
        head = fh.read(1 << 16)
    end = head.find(b"end_header")
    if not head.startswith(b"ply") or end < 0:
        return  # trimesh's to refuse
    newline = head.find(b"\n", end)
    body = size - newline - 1 if newline >= 0 else 0
    binary, elements = False, []
    for line in head[:end].decode("latin-1").splitlines():
        w = line.split()
        if w[:1] == ["format"]:
            binary = len(w) > 1 and w[1].startswith("binary")
        elif w[:1] == ["element"] and len(w) >= 3 and w[2].isdigit():
            elements.append([w[1], int(w[2]), 0])
        elif w[:1] == ["property"] and elements and len(w) >= 3:
            # a list's smallest item is its count alone; ascii items take a digit and a separator
            t = w[2] if w[1] == "list" else w[1]
            elements[-1][2] += _PLY_BYTES.get(t, 1) if binary else 2
    for name, n, _ in elements:
        if name == "face" and n > max_faces:
            raise MeshError("too_many_faces", f"its header declares {n} faces > {max_faces}")
    need = sum(n * per for _, n, per in elements)
    if need > body + (0 if binary else 1):
        raise MeshError("buffer_size_mismatch", f"its header declares at least {need} bytes of data, "
                                                f"the file has {body} after the header")


def _check_off(path: Path, max_faces: int) -> None:
    with open(path, "rb") as fh:
        head = fh.read(1 << 12).decode("latin-1")
    words = " ".join(line.split("#", 1)[0] for line in head.splitlines()).split()
    if words and words[0].endswith("OFF") and len(words) >= 3 and words[2].isdigit() and int(words[2]) > max_faces:
        raise MeshError("too_many_faces", f"its header declares {int(words[2])} faces > {max_faces}")


# --- glTF compression and quantization ----------------------------------------------------------------
# trimesh 5.2.4 reads neither EXT_meshopt_compression nor normalized integer UVs, and its Draco handler
# logs a warning and leaves zeros when DracoPy fails.  So a glTF that needs any of these is decoded here
# (the meshopt buffer views, the Draco primitives, integer POSITION/TEXCOORD_0 made float32) and written
# out as a plain GLB that trimesh reads like any other: the same node transforms, the same primitives.
# Decoded data is checked against what the accessors declare before anything is kept.

DRACO = "KHR_draco_mesh_compression"
MESHOPT = ("EXT_meshopt_compression", "KHR_meshopt_compression")
#: required extensions that are honoured: the geometry ones are decoded here; the others change only
#: materials, textures or lights, which are not read (UVs are read as stored)
HONOURED_EXTENSIONS = frozenset({DRACO, *MESHOPT, "KHR_mesh_quantization", "KHR_lights_punctual"})
_HONOURED_PREFIXES = ("KHR_materials_", "KHR_texture_", "EXT_texture_")
_DTYPE = {5120: np.int8, 5121: np.uint8, 5122: np.int16, 5123: np.uint16, 5125: np.uint32, 5126: np.float32}
_NORMALIZE = {5120: 127.0, 5121: 255.0, 5122: 32767.0, 5123: 65535.0}
_MESHOPT_MODES = {"ATTRIBUTES", "TRIANGLES", "INDICES"}
_MESHOPT_FILTERS = {"NONE", "OCTAHEDRAL", "QUATERNION", "EXPONENTIAL", "COLOR"}


def _check_extensions(doc: dict) -> None:
    required = doc.get("extensionsRequired", [])
    if not isinstance(required, list):
        raise MeshError("load_error", "extensionsRequired must be a list")
    refused = [str(e)[:60] for e in required if not (e in HONOURED_EXTENSIONS or str(e).startswith(_HONOURED_PREFIXES))]
    if refused:
        raise MeshError("unsupported_extension", f"extensionsRequired names {', '.join(refused)}, which this loader "
                                                 "cannot honour; the file is not read rather than read wrong")


def _meshopt_of(view: dict) -> dict | None:
    ext = view.get("extensions")
    if not isinstance(ext, dict):
        return None
    for name in MESHOPT:
        if name in ext:
            if not isinstance(ext[name], dict):
                raise MeshError("meshopt_decode_error", f"{name} must be an object")
            return ext[name]
    return None


def _is_fallback(buffer: dict) -> bool:
    ext = buffer.get("extensions")
    return "uri" not in buffer and isinstance(ext, dict) and any(
        isinstance(ext.get(n), dict) and ext[n].get("fallback") is True for n in MESHOPT)


def _check_meshopt(doc: dict, buffer_len: list[int], fallback: set[int], max_faces: int, max_file_bytes: int) -> int:
    """Validate every meshopt buffer view; returns the bytes they decode to."""
    views, total = _items(doc, "bufferViews"), 0
    for i, v in enumerate(views):
        m = _meshopt_of(v)
        if m is None:
            if v.get("buffer") in fallback:
                raise MeshError("buffer_size_mismatch", f"bufferViews[{i}] reads buffers[{v['buffer']}], a meshopt "
                                                        "fallback buffer that holds no data")
            continue
        what = f"bufferViews[{i}] (meshopt)"
        b = _index(m.get("buffer"), len(buffer_len), f"{what}.buffer")
        if b in fallback:
            raise MeshError("meshopt_decode_error", f"{what}: its compressed data is in the fallback buffer {b}")
        start = _int(m.get("byteOffset", 0), f"{what}.byteOffset")
        length = _int(m.get("byteLength"), f"{what}.byteLength", 1)
        stride = _int(m.get("byteStride"), f"{what}.byteStride", 1)
        count = _int(m.get("count"), f"{what}.count", 1)
        mode, filt = m.get("mode"), m.get("filter", "NONE")
        if start + length > buffer_len[b]:
            raise MeshError("buffer_size_mismatch", f"{what} spans bytes {start}..{start + length} of buffers[{b}], "
                                                    f"which declares {buffer_len[b]}")
        if mode not in _MESHOPT_MODES or filt not in _MESHOPT_FILTERS:
            raise MeshError("meshopt_decode_error", f"{what}: mode {mode!r} / filter {filt!r} unknown"[:300])
        if (mode == "ATTRIBUTES" and (stride % 4 or stride > 256)) or (mode != "ATTRIBUTES" and stride not in (2, 4)):
            raise MeshError("meshopt_decode_error", f"{what}: byteStride {stride} is not valid for mode {mode}")
        if count * stride != v.get("byteLength"):
            raise MeshError("meshopt_decode_error", f"{what}: count {count} x byteStride {stride} = "
                                                    f"{count * stride} bytes, the view declares {v.get('byteLength')}")
        if count > 3 * max_faces:
            raise MeshError("memory_bomb", f"{what} declares {count} items > 3 x max_faces = {3 * max_faces}")
        total += count * stride
    if total > max_file_bytes:
        raise MeshError("memory_bomb", f"meshopt buffer views decode to {total} bytes > {max_file_bytes}")
    return total


class _Buffers:
    """The bytes of a checked glTF's buffers (GLB BIN chunk, data URI or file in the folder), read on demand."""

    def __init__(self, doc: dict, path: Path, bin_range: tuple[int, int] | None):
        self.doc, self.path, self.bin_range, self.cache = doc, path, bin_range, {}

    def buffer(self, i: int) -> bytes:
        if i not in self.cache:
            b = self.doc["buffers"][i]
            if "uri" not in b:  # a GLB's BIN chunk (checked: only buffer 0 of a GLB)
                start, length = self.bin_range
                with open(self.path, "rb") as fh:
                    fh.seek(start)
                    data = fh.read(length)
            elif b["uri"].strip()[:5].lower() == "data:":
                data = base64.b64decode(b["uri"].strip().partition(",")[2], validate=True)
            else:
                folder = Path(os.path.abspath(self.path)).parent
                target = folder / b["uri"].strip()
                data = (target if target.is_file() else folder / unquote(b["uri"].strip())).read_bytes()
            self.cache[i] = data
        return self.cache[i]


def _meshopt_decode(src: bytes, m: dict, what: str) -> bytes:
    try:
        import meshopt
    except ImportError:
        raise MeshError("missing_dependency", "EXT_meshopt_compression needs the meshopt package") from None
    count, stride, mode, filt = m["count"], m["byteStride"], m["mode"], m.get("filter", "NONE")
    try:
        out = meshopt.decode_gltf_buffer(src, count, stride, mode, None if filt == "NONE" else filt)
    except (ValueError, RuntimeError, TypeError) as exc:
        raise MeshError("meshopt_decode_error", f"{what}: {exc}"[:300]) from None
    data = np.ascontiguousarray(out).tobytes()
    if len(data) != count * stride:
        raise MeshError("meshopt_decode_error", f"{what}: decoded {len(data)} bytes, {count * stride} declared")
    return data


def _read_accessor(doc: dict, view_data, i: int) -> np.ndarray:
    """Accessor ``i`` as a ``(count, size)`` array of its component type (no sparse)."""
    a = doc["accessors"][i]
    dtype, k, n = np.dtype(_DTYPE[a["componentType"]]), _TYPE_SIZE[a["type"]], a["count"]
    if "sparse" in a:
        raise MeshError("unsupported_feature", f"accessors[{i}] is sparse: sparse accessors are not applied")
    if "bufferView" not in a:
        raise MeshError("load_error", f"accessors[{i}] has no bufferView (and no extension that fills it)")
    data = view_data(a["bufferView"])
    stride = doc["bufferViews"][a["bufferView"]].get("byteStride") or dtype.itemsize * k
    raw = np.frombuffer(data, dtype=np.uint8)[a.get("byteOffset", 0):]
    rows = np.lib.stride_tricks.as_strided(raw, (n, dtype.itemsize * k), (stride, 1)) if n else raw[:0].reshape(0, 0)
    return np.ascontiguousarray(rows).view(dtype).reshape(n, k)


def _as_float(values: np.ndarray, accessor: dict) -> np.ndarray:
    """Integer attribute values as float32, as glTF defines them (``normalized``: divided by the type's max)."""
    if values.dtype == np.float32 or values.dtype == np.float64:
        return values.astype(np.float32)
    out = values.astype(np.float64)
    if accessor.get("normalized"):
        out = np.maximum(out / _NORMALIZE[accessor["componentType"]], -1.0)
    return out.astype(np.float32)


def _draco_decode(blob: bytes, what: str):
    if blob[:5] != b"DRACO" or len(blob) < 11:
        raise MeshError("draco_decode_error", f"{what}: no Draco header (magic {blob[:5]!r})")
    if blob[7] != 1:  # encoder type: 0 a point cloud, 1 a triangle mesh
        raise MeshError("draco_decode_error", f"{what}: a Draco point cloud (encoder type {blob[7]}), not a mesh")
    try:
        import DracoPy
    except ImportError:
        raise MeshError("missing_dependency", "KHR_draco_mesh_compression needs DracoPy") from None
    try:
        decoded = DracoPy.decode(blob)
    except Exception as exc:  # DracoPy raises FileTypeException (or ValueError) for every malformed buffer
        raise MeshError("draco_decode_error", f"{what}: {type(exc).__name__}: {exc}"[:300]) from None
    if getattr(decoded, "faces", None) is None:
        raise MeshError("draco_decode_error", f"{what}: decoded a point cloud, not a mesh")
    return decoded


def _gltf_rewrite(doc: dict, path: Path, glb: bool, bin_range: tuple[int, int] | None, max_faces: int,
                  max_file_bytes: int) -> bytes | None:
    """A plain GLB (decoded meshopt views and Draco primitives, float POSITION/TEXCOORD_0) or None if not needed."""
    views, accessors = doc.get("bufferViews", []), doc.get("accessors", [])
    meshopt_views = {i for i, v in enumerate(views) if _meshopt_of(v) is not None}
    draco, quantized = [], set()
    for mi, m in enumerate(doc.get("meshes", [])):
        for pi, p in enumerate(m.get("primitives", [])):
            ext = p.get("extensions") if isinstance(p.get("extensions"), dict) else {}
            attributes = p.get("attributes", {})
            if DRACO in ext:
                draco.append((f"meshes[{mi}].primitives[{pi}]", p, ext[DRACO]))
            compressed = ext[DRACO].get("attributes") if isinstance(ext.get(DRACO), dict) else None
            read = {"POSITION": attributes.get("POSITION"), "TEXCOORD_0": attributes.get("TEXCOORD_0"),
                    "indices": p.get("indices")}
            for name, ai in read.items():
                if isinstance(ai, int) and 0 <= ai < len(accessors) and "sparse" in accessors[ai]:
                    raise MeshError("unsupported_feature", f"meshes[{mi}].primitives[{pi}].{name} is a sparse "
                                                           "accessor: trimesh does not apply sparse substitutions")
            for name in ("POSITION", "TEXCOORD_0"):
                if name in attributes and not (isinstance(compressed, dict) and name in compressed):
                    a = accessors[_index(attributes[name], len(accessors), f"meshes[{mi}].primitives[{pi}].{name}")]
                    if a.get("componentType") != 5126:
                        quantized.add(attributes[name])
    if not (meshopt_views or draco or quantized):
        return None
    buffers, decoded = _Buffers(doc, path, bin_range), {}

    def view_data(i: int) -> bytes:
        if i not in decoded:
            v, m = views[i], _meshopt_of(views[i])
            if m is None:
                start = v.get("byteOffset", 0)
                decoded[i] = buffers.buffer(v["buffer"])[start:start + v["byteLength"]]
            else:
                start = m.get("byteOffset", 0)
                decoded[i] = _meshopt_decode(buffers.buffer(m["buffer"])[start:start + m["byteLength"]], m,
                                             f"bufferViews[{i}]")
        return decoded[i]

    own_bin = glb and bool(doc.get("buffers")) and "uri" not in doc["buffers"][0]  # a GLB's BIN chunk grows
    out = bytearray(buffers.buffer(0) if own_bin else b"")
    new_views: list[dict] = []

    def put(data: bytes) -> int:
        out.extend(b"\0" * (-len(out) % 4))
        new_views.append({"buffer": -1, "byteOffset": len(out), "byteLength": len(data)})  # -1: the new BIN
        out.extend(data)
        return -len(new_views)  # resolved to a view index below

    replaced: dict[int, int] = {}  # meshopt view -> new view
    for i in sorted(meshopt_views):
        replaced[i] = put(view_data(i))
    new_accessors: list[dict] = []

    def accessor(like: dict, values: np.ndarray, component: int) -> int:
        a = {k: v for k, v in like.items() if k not in ("sparse", "byteOffset", "normalized", "bufferView")}
        a.update(componentType=component, bufferView=put(np.ascontiguousarray(values).tobytes()))
        new_accessors.append(a)
        return len(accessors) + len(new_accessors) - 1

    floats = {i: accessor(accessors[i], _as_float(_read_accessor(doc, view_data, i), accessors[i]), 5126)
              for i in sorted(quantized)}
    for mi, m in enumerate(doc.get("meshes", [])):
        for p in m.get("primitives", []):
            for name in ("POSITION", "TEXCOORD_0"):
                if p.get("attributes", {}).get(name) in floats:
                    p["attributes"][name] = floats[p["attributes"][name]]
    for what, p, ext in draco:
        if not isinstance(ext, dict) or not isinstance(ext.get("attributes"), dict):
            raise MeshError("draco_decode_error", f"{what}: {DRACO} needs a bufferView and an attributes object")
        if p.get("mode", 4) != 4 or "indices" not in p:
            raise MeshError("draco_decode_error", f"{what}: only indexed triangle lists are Draco-decoded")
        mesh = _draco_decode(view_data(_index(ext.get("bufferView"), len(views), f"{what}.bufferView")), what)
        by_id = {a["unique_id"]: a for a in mesh.attributes}
        for name, uid in ext["attributes"].items():
            if name not in p.get("attributes", {}):
                continue
            ai = _index(p["attributes"][name], len(accessors), f"{what}.attributes.{name}")
            a = accessors[ai]
            if uid not in by_id:
                raise MeshError("draco_decode_error", f"{what}: {name} is Draco attribute {uid!r}, "
                                                      f"the buffer has ids {sorted(by_id)}"[:300])
            values = np.asarray(by_id[uid]["data"])
            if values.ndim == 1 and values.size:
                values = values.reshape(len(values), 1)
            if values.shape != (a["count"], _TYPE_SIZE[a["type"]]):
                raise MeshError("draco_decode_error", f"{what}: {name} decoded as {values.shape}, its accessor "
                                                      f"declares ({a['count']}, {_TYPE_SIZE[a['type']]})")
            if name == "POSITION" or name.startswith(("TEXCOORD_", "NORMAL")):
                p["attributes"][name] = accessor(a, _as_float(values, a), 5126)
            else:
                p["attributes"][name] = accessor(a, values.astype(_DTYPE[a["componentType"]]), a["componentType"])
        faces = np.asarray(mesh.faces).reshape(-1)
        ia = accessors[_index(p["indices"], len(accessors), f"{what}.indices")]
        if len(faces) != ia["count"] or (len(faces) and faces.max() >= len(mesh.points)):
            raise MeshError("draco_decode_error", f"{what}: decoded {len(faces)} indices (max {faces.max(initial=0)}) "
                                                  f"for {len(mesh.points)} points; the accessor declares {ia['count']}")
        p["indices"] = accessor(ia, faces.astype(np.uint32), 5125)
        del p["extensions"][DRACO]
    # the new BIN is buffer 0: a GLB's own BIN grows, otherwise a new first buffer is inserted
    shift = 0 if own_bin else 1
    doc_buffers = doc.setdefault("buffers", [])
    if shift:
        doc_buffers.insert(0, {"byteLength": 0})
    for i, v in enumerate(views):
        if i in replaced:
            continue
        v["buffer"] = v["buffer"] + shift
    for b in doc_buffers:
        if _is_fallback(b):  # trimesh reads every buffer; no view reads this one any more
            b.clear()
            b.update(byteLength=1, uri="data:application/octet-stream;base64,AA==")
    doc_buffers[0] = {"byteLength": len(out)} if out else {"byteLength": 4}
    n_views = len(views)
    for nv in new_views:
        nv["buffer"] = 0
    resolve = lambda ref: n_views + (-ref - 1) if isinstance(ref, int) and ref < 0 else ref  # noqa: E731
    for i, ref in replaced.items():
        v = views[i]
        keep = {k: v[k] for k in ("byteStride", "target", "name") if k in v}
        v.clear()
        v.update(new_views[-ref - 1], **keep)
    views.extend(new_views)
    doc["bufferViews"] = views
    doc["accessors"] = accessors + new_accessors
    for a in doc["accessors"]:
        if "bufferView" in a:
            a["bufferView"] = resolve(a["bufferView"])
    for img in doc.get("images", []):
        if "bufferView" in img:
            img["bufferView"] = resolve(img["bufferView"])
    for key in ("extensionsRequired", "extensionsUsed"):
        if key in doc:
            doc[key] = [e for e in doc[key] if e != DRACO and e not in MESHOPT]
    if not out:
        out.extend(b"\0" * 4)
    js = json.dumps(doc, separators=(",", ":")).encode()
    js += b" " * (-len(js) % 4)
    out.extend(b"\0" * (-len(out) % 4))
    return (struct.pack("<4sII", GLB_MAGIC, 2, 12 + 8 + len(js) + 8 + len(out)) + struct.pack("<II", len(js), GLB_JSON)
            + js + struct.pack("<II", len(out), GLB_BIN) + bytes(out))


# --- COLLADA ----------------------------------------------------------------------------------------
# pycollada parses with lxml where it is installed (which resolves entities and reads local files named
# by an external entity) and with the standard library's expat otherwise.  Either way a DOCTYPE that
# declares entities or names an external DTD is refused before any parser builds a tree, and the file
# is handed over as bytes with a resolver that reads nothing, so no image (or other URI) it names is
# ever opened.  The instance graph (<instance_node>, <instance_geometry>) is a DAG that trimesh walks in
# full: its placed face count is computed here, so a node instanced 10 times in 10 levels is refused
# before it is expanded.

#: geometry placements trimesh would make (each copies the geometry's arrays)
MAX_DAE_INSTANCES = 100_000
_DAE_PRIMS = {"triangles", "polylist", "polygons"}  # what pycollada turns into triangles
_NON_FINITE = re.compile(r"(?i)nan|inf")


def _local(tag) -> str:
    return tag.rsplit("}", 1)[-1] if isinstance(tag, str) else ""


def _dae_scan(data: bytes) -> None:
    """A streaming expat pass: well-formed XML, no entity declarations, no external DTD."""
    import xml.parsers.expat

    def doctype(name, sysid, pubid, has_internal_subset):
        if sysid or pubid:
            raise MeshError("xml_entities", f"its DOCTYPE names an external DTD ({(sysid or pubid)[:80]!r}); "
                                            "it is not read")

    def entity(name, is_parameter, value, base, sysid, pubid, notation):
        where = f"an external entity ({(sysid or pubid or '')[:80]!r})" if value is None else "an entity"
        raise MeshError("xml_entities", f"its DOCTYPE declares {where} {name!r}: XML entities are refused "
                                        "(entity expansion bombs, external entities)")

    parser = xml.parsers.expat.ParserCreate()
    parser.StartDoctypeDeclHandler = doctype
    parser.EntityDeclHandler = entity
    parser.UnparsedEntityDeclHandler = lambda name, *rest: entity(name, False, None, None, "unparsed", None, None)
    parser.SetParamEntityParsing(xml.parsers.expat.XML_PARAM_ENTITY_PARSING_NEVER)
    try:
        parser.Parse(data, True)
    except xml.parsers.expat.ExpatError as exc:
        raise MeshError("bad_xml", f"not well-formed XML: {exc}"[:300]) from None


def _dae_faces(root) -> tuple[int, int]:
    """``(triangles, geometry instances)`` the default scene places, from the index lists."""
    geoms, nodes = {}, {}
    for el in root.iter():
        tag = _local(el.tag)
        if tag == "geometry" and el.get("id"):
            n = 0
            for mesh in el:
                if _local(mesh.tag) not in ("mesh", "convex_mesh"):
                    continue
                for prim in mesh:
                    kind = _local(prim.tag)
                    if kind not in _DAE_PRIMS:
                        continue
                    offsets = [int(i.get("offset", 0)) for i in prim if _local(i.tag) == "input"
                               and str(i.get("offset", "0")).isdigit()]
                    stride = max(offsets, default=0) + 1
                    ps = [p for p in prim if _local(p.tag) == "p"]
                    if kind == "triangles":
                        n += sum(len((p.text or "").split()) for p in ps) // (3 * stride)
                    elif kind == "polylist":
                        for vc in prim:
                            if _local(vc.tag) == "vcount":
                                counts = [int(c) for c in (vc.text or "").split() if c.isdigit()]
                                n += sum(c - 2 for c in counts if c >= 3)
                    else:
                        n += sum(max(len((p.text or "").split()) // stride - 2, 0) for p in ps)
                    for p in ps:
                        if "-" in (p.text or ""):
                            raise MeshError("index_out_of_range", f"geometry {el.get('id')!r}: a negative index "
                                                                  "in its <p> (numpy would wrap it around)")
            for arr in el.iter():
                if _local(arr.tag) == "float_array" and _NON_FINITE.search(arr.text or ""):
                    raise MeshError("non_finite_vertices", f"geometry {el.get('id')!r}: float_array "
                                                           f"{arr.get('id')!r} holds NaN or Inf (pycollada reads "
                                                           "them as 0)")
            geoms[el.get("id")] = n
        elif tag == "node" and el.get("id"):
            nodes.setdefault(el.get("id"), el)
    scenes = {el.get("id"): el for el in root.iter() if _local(el.tag) == "visual_scene"}
    roots = None
    for el in root.iter():
        if _local(el.tag) == "instance_visual_scene":
            scene = scenes.get((el.get("url") or "").lstrip("#"))
            roots = [c for c in scene if _local(c.tag) == "node"] if scene is not None else None
    if roots is None:
        raise MeshError("empty", "no <scene> whose <instance_visual_scene> names a visual scene: nothing is placed")
    memo: dict[int, tuple[int, int]] = {}
    on_path: set[int] = set()

    def targets(node):
        for c in node:
            t = _local(c.tag)
            if t == "node":
                yield c
            elif t == "instance_node":
                target = nodes.get((c.get("url") or "").lstrip("#"))
                if target is not None:
                    yield target

    stack = [(r, False) for r in roots]
    while stack:
        node, leaving = stack.pop()
        key = id(node)
        if leaving:
            on_path.discard(key)
            faces = sum(geoms.get((c.get("url") or "").lstrip("#"), 0) for c in node
                        if _local(c.tag) == "instance_geometry")
            count = sum(1 for c in node if _local(c.tag) == "instance_geometry")
            for t in targets(node):
                faces, count = faces + memo[id(t)][0], count + memo[id(t)][1]
            memo[key] = (faces, count)
            continue
        if key in memo:
            continue
        if key in on_path:
            raise MeshError("load_error", f"the node graph has a cycle through node {node.get('id')!r}")
        on_path.add(key)
        stack.append((node, True))
        stack.extend((t, False) for t in targets(node) if id(t) not in memo)
    return sum(memo[id(r)][0] for r in roots), sum(memo[id(r)][1] for r in roots)


def _check_dae(path: Path, max_faces: int) -> tuple[bytes, int]:
    """The file's bytes, checked, and the triangles its default scene places."""
    import xml.etree.ElementTree as ET

    data = path.read_bytes()
    if data[:4] == b"PK\x03\x04":
        raise MeshError("bad_xml", "a zip archive (.zae), not COLLADA XML: it is not unpacked")
    _dae_scan(data)
    try:
        root = ET.fromstring(data)  # safe now: no entity declarations, no external DTD
    except ET.ParseError as exc:
        raise MeshError("bad_xml", f"not well-formed XML: {exc}"[:300]) from None
    if _local(root.tag) != "COLLADA":
        raise MeshError("bad_xml", f"the root element is <{_local(root.tag)[:40]}>, not <COLLADA>")
    faces, instances = _dae_faces(root)
    if faces > max_faces:
        raise MeshError("too_many_faces", f"its scene places {faces} faces > {max_faces}")
    if instances > MAX_DAE_INSTANCES:
        raise MeshError("memory_bomb", f"its scene places {instances} geometry instances > {MAX_DAE_INSTANCES}")
    return data, faces


def _precheck(path: Path, fmt: str, size: int, max_faces: int,
              max_file_bytes: int) -> tuple[bytes | None, str, int | None]:
    """Refuse what trimesh must not parse.  Returns ``(replacement bytes or None, their format, faces the scene
    must hold or None)``: an OBJ with negative indices made absolute, a glTF decoded into a plain GLB, a
    COLLADA file's own bytes (read once, parsed from memory)."""
    folder = Path(os.path.abspath(path)).parent  # where trimesh's resolver looks
    if fmt in ("glb", "gltf"):
        if fmt == "glb":
            js, bin_len, bin_at = _read_glb(path, size)
        else:
            js, bin_len, bin_at = path.read_bytes(), None, 0
        doc = _check_gltf(js, folder, bin_len, size, glb=fmt == "glb", max_faces=max_faces,
                          max_file_bytes=max_file_bytes)
        plain = _gltf_rewrite(doc, path, fmt == "glb", (bin_at, bin_len or 0), max_faces, max_file_bytes)
        return plain, "glb", None
    if fmt == "obj":
        return _check_obj(path.read_bytes(), max_faces), fmt, None
    if fmt == "ply":
        _check_ply(path, size, max_faces)
    elif fmt == "off":
        _check_off(path, max_faces)
    elif fmt == "dae":
        data, faces = _check_dae(path, max_faces)
        return data, "dae", faces
    return None, fmt, None


def load_object(path: str | Path, fmt: str = "", *, max_faces: int = 2_000_000,
                max_file_bytes: int = 512 << 20, weld_tolerance: float = 0.0,
                clean: bool = True) -> list[Mesh]:
    """Load one object file as a list of primitives in world space.

    ``clean`` removes duplicate and degenerate faces (counted in ``Mesh.info``).
    Raises :class:`MeshError` with a stable ``reason`` for anything unusable.
    """
    import trimesh

    path = Path(path)
    fmt = fmt or format_of(path)
    if not fmt:
        raise MeshError("unsupported_format", path.suffix)
    if is_blender_format(fmt):  # FBX, .blend, USD, Alembic, STL: Blender's importers, in a child process
        return load_blender(path, fmt, max_faces=max_faces, max_file_bytes=max_file_bytes,
                            weld_tolerance=weld_tolerance, clean=clean)
    size = checked_size(path, max_file_bytes)
    try:
        text, load_fmt, expect_faces = _precheck(path, fmt, size, max_faces, max_file_bytes)
    except MeshError:
        raise
    except Exception as exc:  # an unreadable header, a name the file system refuses
        raise MeshError("load_error", f"{type(exc).__name__}: {exc}"[:400]) from None
    try:
        if text is None:
            scene = trimesh.load(str(path), file_type=fmt, force="scene", process=False)
        else:  # an OBJ whose negative indices were resolved, a decoded glTF, a COLLADA file's bytes
            resolver = _NoFiles() if fmt == "dae" else trimesh.resolvers.FilePathResolver(str(path))
            quiet = _QUIET_IMAGES if fmt == "dae" else None
            try:
                if quiet:  # trimesh logs a traceback for every image the resolver does not read
                    for name in _TRIMESH_LOGGERS:
                        logging.getLogger(name).addFilter(quiet)
                scene = trimesh.load(io.BytesIO(text), file_type=load_fmt, force="scene", process=False,
                                     resolver=resolver)
            finally:
                if quiet:
                    for name in _TRIMESH_LOGGERS:
                        logging.getLogger(name).removeFilter(quiet)
    except MeshError:
        raise
    except IndexError as exc:  # trimesh indexes vertex arrays with the file's face indices
        if fmt == "obj":
            _obj_diagnose(path, uv=False)  # names the line
        raise MeshError("index_out_of_range", f"{exc}"[:400]) from None
    except FileNotFoundError as exc:  # an external buffer or image referenced by the file
        raise MeshError("missing_dependency", f"{exc}"[:400]) from None
    except Exception as exc:  # trimesh raises many types for malformed files
        raise MeshError("load_error", f"{type(exc).__name__}: {exc}"[:400]) from None
    if expect_faces is not None:  # pycollada skips a geometry or node it cannot parse, and trimesh goes on
        placed = sum(len(getattr(scene.geometry[scene.graph[n][1]], "faces", ())) for n in scene.graph.nodes_geometry)
        if placed != expect_faces:
            raise MeshError("load_error", f"its scene places {expect_faces} triangles, {placed} were loaded: a "
                                          "geometry or node that did not parse was skipped")
    try:
        prims = _flatten(scene, max_faces, weld_tolerance, clean)
    except MeshError:
        raise
    except Exception as exc:  # a scene graph trimesh built but cannot walk
        raise MeshError("load_error", f"{type(exc).__name__}: {exc}"[:400]) from None
    if fmt == "obj" and not all(p.has_uv for p in prims):
        _obj_diagnose(path, uv=True)  # trimesh drops the UVs of a file with a UV index out of range: say so
    return prims


def _quiet_images(record: logging.LogRecord) -> bool:
    return not str(record.msg).startswith(("unable to load", "failed to load"))


_QUIET_IMAGES = _quiet_images
#: trimesh logs through ``trimesh.util``'s logger; a filter on a parent logger does not see a child's records
_TRIMESH_LOGGERS = ("trimesh", "trimesh.util")


def _NoFiles():
    """A trimesh resolver that reads nothing: a COLLADA file's images are not needed for its UVs."""
    import trimesh

    class NoFiles(trimesh.resolvers.Resolver):
        def __init__(self):
            pass

        def get(self, name):
            raise FileNotFoundError(f"{str(name)[:80]!r} is not read (images are not loaded)")

        def write(self, name, data):
            raise PermissionError("nothing is written")

        def namespaced(self, namespace):
            return self

        def keys(self):
            return iter(())

    return NoFiles()


def _obj_diagnose(path: Path, uv: bool) -> None:
    """Raise the OBJ's first index problem, if :func:`_obj_indices` finds one (``uv``: only if it has UVs)."""
    try:
        data = path.read_bytes()
        if not uv or b"\nvt " in data or data.startswith(b"vt "):
            _obj_indices(data)
    except MeshError:
        raise
    except Exception:  # a diagnosis only: the caller's reason stands
        pass


def _flatten(scene, max_faces: int, weld_tolerance: float, clean: bool) -> list[Mesh]:
    """The scene's triangle primitives in world space, validated (and cleaned)."""
    import trimesh

    total_faces = sum(len(getattr(g, "faces", ())) for g in scene.geometry.values())
    # trimesh names the nodes of multi-primitive meshes with random suffixes: order and
    # name primitives by geometry name and transform instead, so every load agrees
    placed = []
    for node in scene.graph.nodes_geometry:
        transform, geom_name = scene.graph[node]
        placed.append((geom_name, np.asarray(transform, dtype=np.float64)))
    placed_faces = sum(len(getattr(scene.geometry[g], "faces", ())) for g, _ in placed)
    if max(total_faces, placed_faces) > max_faces:
        raise MeshError("too_many_faces", f"{max(total_faces, placed_faces)} faces > {max_faces}")
    placed.sort(key=lambda item: (item[0], item[1].tobytes()))
    uses = {}
    for geom_name, _ in placed:
        uses[geom_name] = uses.get(geom_name, 0) + 1
    seen: dict[str, int] = {}
    prims: list[Mesh] = []
    for geom_name, T in placed:
        geom = scene.geometry[geom_name]
        k = seen[geom_name] = seen.get(geom_name, -1) + 1
        name = geom_name if uses[geom_name] == 1 else f"{geom_name}@{k}"
        if not isinstance(geom, trimesh.Trimesh) or len(geom.faces) == 0:
            continue
        V = np.asarray(geom.vertices, dtype=np.float64)
        F = np.asarray(geom.faces, dtype=np.int64)
        uv = getattr(geom.visual, "uv", None)
        UV = np.asarray(uv, dtype=np.float64) if uv is not None and len(uv) == len(V) else None
        validate_arrays(V, F, UV, name)
        V = V @ T[:3, :3].T + T[:3, 3]
        if np.linalg.det(T[:3, :3]) < 0:  # mirrored node: keep faces front-facing
            F = F[:, ::-1].copy()
        if not np.isfinite(V).all():
            raise MeshError("non_finite_vertices", f"{name}: transform produced NaN or Inf")
        mesh = Mesh(V, F, UV, name=name)
        prims.append(clean_mesh(mesh, weld_tolerance) if clean else mesh)
    if not prims or sum(len(p.F) for p in prims) == 0:
        raise MeshError("empty", "no triangles")
    return prims
