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
import os
import re
import struct
from pathlib import Path
from urllib.parse import unquote

import numpy as np

from .mesh import Mesh, MeshError

FORMATS = {".glb": "glb", ".gltf": "gltf", ".obj": "obj", ".ply": "ply", ".off": "off"}


def format_of(path: str | Path) -> str:
    return FORMATS.get(Path(path).suffix.lower(), "")


def weld(V: np.ndarray, tol: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """Weld equal positions.  Returns ``(index (n,) int64, unique (k, 3))``.

    ``tol == 0`` welds exactly equal coordinates (``-0.0 == 0.0``); otherwise
    coordinates are snapped to a grid of size ``tol`` first.
    """
    key = V + 0.0  # turns -0.0 into 0.0 so the byte-wise unique agrees with ==
    if tol > 0:
        key = np.round(V / tol)
    _, first, inverse = np.unique(key, axis=0, return_index=True, return_inverse=True)
    return inverse.reshape(-1).astype(np.int64), V[first]


def _clean(mesh: Mesh, weld_tol: float) -> Mesh:
    """Drop duplicate and degenerate faces, judged on the position-welded mesh."""
    import trimesh

    index, welded = weld(mesh.V, weld_tol)
    Fw = index[mesh.F]
    tm = trimesh.Trimesh(welded, Fw, process=False, validate=False)
    nondegenerate = tm.nondegenerate_faces(height=1e-12)
    unique = np.zeros(len(Fw), dtype=bool)
    unique[tm.unique_faces()] = True
    keep = nondegenerate & unique
    mesh.info["removed_degenerate_faces"] = int((~nondegenerate).sum())
    mesh.info["removed_duplicate_faces"] = int((nondegenerate & ~unique).sum())
    if not keep.all():
        mesh.F = mesh.F[keep]
        if mesh.FUV is not None:
            mesh.FUV = mesh.FUV[keep]
    return mesh


def _validate(V: np.ndarray, F: np.ndarray, UV: np.ndarray | None, name: str) -> None:
    if len(F) and (F.min() < 0 or F.max() >= len(V)):
        raise MeshError("index_out_of_range", f"{name}: face index outside 0..{len(V) - 1}")
    if not np.isfinite(V).all():
        raise MeshError("non_finite_vertices", f"{name}: {int((~np.isfinite(V)).any(axis=1).sum())} vertices are NaN or Inf")
    if UV is not None and not np.isfinite(UV).all():
        raise MeshError("non_finite_uv", f"{name}: UVs contain NaN or Inf")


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


def _read_glb(path: Path, size: int) -> tuple[bytes, int | None]:
    """``(JSON chunk, BIN chunk length or None)`` of a GLB whose header and chunk lengths agree with the file."""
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
        pos, n_chunks, js, bin_len = 12, 0, None, None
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
                    bin_len = clen
                fh.seek(clen, os.SEEK_CUR)  # unknown chunk types are skipped, as the spec says
            n_chunks, pos = n_chunks + 1, pos + 8 + clen
    if js is None:
        raise MeshError("load_error", "a GLB without its JSON chunk")
    return js, bin_len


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
                max_file_bytes: int) -> None:
    """Validate a glTF document's URIs, declared sizes and face count against what exists."""
    tokens = js.count(b"{") + js.count(b"[") + js.count(b",")
    if tokens > MAX_JSON_TOKENS:
        raise MeshError("memory_bomb", f"its JSON has {tokens} objects, lists and items > {MAX_JSON_TOKENS}")
    try:
        doc = json.loads(js.decode("utf-8-sig"))
    except (ValueError, RecursionError) as exc:
        raise MeshError("load_error", f"the glTF JSON does not parse: {type(exc).__name__}: {exc}"[:300]) from None
    if not isinstance(doc, dict):
        raise MeshError("load_error", "the glTF JSON is not an object")
    buffers, views, accessors = _items(doc, "buffers"), _items(doc, "bufferViews"), _items(doc, "accessors")
    total = size
    buffer_len = []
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
    if view_bytes > _COPY_FACTOR * sum(buffer_len) + _SLACK:
        raise MeshError("memory_bomb", f"buffer views total {view_bytes} bytes over {sum(buffer_len)} bytes of buffers")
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


def _precheck(path: Path, fmt: str, size: int, max_faces: int, max_file_bytes: int) -> bytes | None:
    """Refuse what trimesh must not parse; returns replacement file bytes (an OBJ with negative indices)."""
    folder = Path(os.path.abspath(path)).parent  # where trimesh's resolver looks
    if fmt == "glb":
        js, bin_len = _read_glb(path, size)
        _check_gltf(js, folder, bin_len, size, glb=True, max_faces=max_faces, max_file_bytes=max_file_bytes)
    elif fmt == "gltf":
        _check_gltf(path.read_bytes(), folder, None, size, glb=False, max_faces=max_faces,
                    max_file_bytes=max_file_bytes)
    elif fmt == "obj":
        return _check_obj(path.read_bytes(), max_faces)
    elif fmt == "ply":
        _check_ply(path, size, max_faces)
    elif fmt == "off":
        _check_off(path, max_faces)
    return None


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
    if not path.is_file():
        raise MeshError("missing_file", str(path))
    size = os.path.getsize(path)
    if size == 0:
        raise MeshError("empty_file", "0 bytes")
    if size > max_file_bytes:
        raise MeshError("file_too_large", f"{size} bytes > {max_file_bytes}")
    try:
        text = _precheck(path, fmt, size, max_faces, max_file_bytes)
    except MeshError:
        raise
    except Exception as exc:  # an unreadable header, a name the file system refuses
        raise MeshError("load_error", f"{type(exc).__name__}: {exc}"[:400]) from None
    try:
        if text is None:
            scene = trimesh.load(str(path), file_type=fmt, force="scene", process=False)
        else:  # an OBJ whose negative indices were resolved
            scene = trimesh.load(io.BytesIO(text), file_type=fmt, force="scene", process=False,
                                 resolver=trimesh.resolvers.FilePathResolver(str(path)))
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
    try:
        prims = _flatten(scene, max_faces, weld_tolerance, clean)
    except MeshError:
        raise
    except Exception as exc:  # a scene graph trimesh built but cannot walk
        raise MeshError("load_error", f"{type(exc).__name__}: {exc}"[:400]) from None
    if fmt == "obj" and not all(p.has_uv for p in prims):
        _obj_diagnose(path, uv=True)  # trimesh drops the UVs of a file with a UV index out of range: say so
    return prims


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
        _validate(V, F, UV, name)
        V = V @ T[:3, :3].T + T[:3, 3]
        if np.linalg.det(T[:3, :3]) < 0:  # mirrored node: keep faces front-facing
            F = F[:, ::-1].copy()
        if not np.isfinite(V).all():
            raise MeshError("non_finite_vertices", f"{name}: transform produced NaN or Inf")
        mesh = Mesh(V, F, UV, name=name)
        prims.append(_clean(mesh, weld_tolerance) if clean else mesh)
    if not prims or sum(len(p.F) for p in prims) == 0:
        raise MeshError("empty", "no triangles")
    return prims
