"""Formats read through Blender's own importers: FBX, ``.blend``, USD (``.usd .usda .usdc .usdz``),
Alembic (``.abc``) and STL.

:func:`load_blender` is what :func:`artuv_bench.io.loaders.load_object` calls for these formats.  It
returns the same primitives as the trimesh formats: world-space triangles, one primitive per
(mesh object or instance, material), UVs per vertex (``FUV is F``: a vertex with two UVs is split,
as trimesh does for OBJ), validated and cleaned by the same code (``mesh_checks.validate_arrays``,
``mesh_checks.clean_mesh``).  Positions are in Blender's world after its importer's axis conversion (Z up);
nothing downstream depends on the up axis.

How a file is read.  Blender's C++ readers do not all survive hostile input: a truncated Alembic
file aborts the process (``std::runtime_error`` from Ogawa, uncaught), a random-bytes FBX makes the
Python FBX reader ask for an absurd allocation.  So ``bpy`` never imports a file in the caller's
process: a child process (``python -m artuv_bench.io.blender_import --serve``) does, one file at a time,
and is reused for the next file of the same folder.  In the child:

- ``RLIMIT_AS`` caps its memory (:data:`IMPORT_MEMORY_MB`; Blender itself needs about 1.8 GiB of
  address space to start);
- where the kernel has Landlock, reads are confined to the file's folder, Python's and Blender's
  installation, system libraries and ``/proc /sys /dev``, writes to its own temp folder, TCP is
  refused: a ``.blend`` linking ``/etc/passwd`` as a library, or a USD layer referencing a file
  outside the folder, finds nothing (the same rule the glTF checks apply);
- the scene is reset (``read_factory_settings(use_empty=True)``) before every file;
- a ``.blend`` is opened with ``use_scripts=False`` and the child checks that
  ``preferences.filepaths.use_scripts_auto_execute`` is False: a ``.blend`` can carry Python (text
  blocks registered to run on load, Python drivers) and none of it may ever run.

The parent waits :data:`IMPORT_TIMEOUT_S` per file; a child that dies is started again and the file
retried once (so one hostile file cannot be blamed on the next), a second death or a timeout is the
file's ``import_error``.  Reasons: ``import_error`` (the importer refused the file, raised, crashed,
ran out of memory or time; the detail says which and quotes Blender), ``empty`` (it imported no
mesh triangles), ``too_many_faces`` (more than ``max_faces`` polygons before the modifiers are
applied, or triangles after), plus the loaders' ``missing_file``, ``empty_file``,
``file_too_large``, ``non_finite_vertices``, ``non_finite_uv``.

What is read: every mesh object (and mesh instance: collection instances, geometry-node instances)
the file's active view layer shows, evaluated by the depsgraph (modifiers applied at their viewport
settings, world transform), triangulated by Blender (loop triangles), with the active UV layer.
Curves, text, metaballs, cameras and lights are not meshes here.  Importer settings: FBX without the
recursive image search and without animation; USD and Alembic with mesh validation on, USD without
cameras, lights, volumes, points, curves and textures.  ``Mesh.info["import_seconds"]`` is the
time inside Blender's import operator (``open_mainfile`` for ``.blend``), in the child;
``Mesh.info["import_wall_seconds"]`` the caller's wall time for the whole load, starting the child
included when it was started for this file.
"""
from __future__ import annotations

import atexit
import json
import os
import resource
import select
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

from ..geometry.mesh import Mesh, MeshError

#: suffix -> format name; every one is read by a Blender importer (see :func:`_import`)
BLENDER_FORMATS = {".fbx": "fbx", ".blend": "blend", ".usd": "usd", ".usda": "usda", ".usdc": "usdc",
                   ".usdz": "usdz", ".abc": "abc", ".stl": "stl"}
#: seconds one import may take in the child before it is killed (reason ``import_error``)
IMPORT_TIMEOUT_S = 300.0
#: address-space limit of the child, MiB (Blender peaks near 1.8 GiB; with 1 GiB it does not start; 0: none)
IMPORT_MEMORY_MB = 6144
#: seconds the child may take to start (import bpy, reset the scene)
START_TIMEOUT_S = 120.0


def is_blender_format(fmt: str) -> bool:
    return fmt in BLENDER_FORMATS.values()


# --------------------------------------------------------------------------------------- caller side

def _check_stl(path: Path, size: int, max_faces: int) -> None:
    """A binary STL declares its triangle count: it must match the file's size and the limit.

    Blender reads a file as binary unless it starts with ``solid`` and is not exactly the size a
    binary STL with its declared count has (some binary files start with ``solid`` too).
    """
    with open(path, "rb") as fh:
        head = fh.read(84)
    n = int.from_bytes(head[80:84], "little") if len(head) == 84 else -1
    binary = n >= 0 and size == 84 + 50 * n
    if not binary and not head.lstrip()[:5].lower() == b"solid":
        raise MeshError("buffer_size_mismatch", f"a binary STL declaring {max(n, 0)} triangles has "
                                                f"{84 + 50 * max(n, 0)} bytes, the file {size}")
    if binary and n > max_faces:
        raise MeshError("too_many_faces", f"its header declares {n} triangles > {max_faces}")


FBX_MAGIC = b"Kaydara FBX Binary  \x00"
#: zlib expands at most about 1032:1; an FBX array declaring more is refused as a memory bomb
_ZLIB_RATIO = 1032
_FBX_SCALAR = {ord("Z"): 1, ord("Y"): 2, ord("B"): 1, ord("C"): 1, ord("I"): 4, ord("F"): 4, ord("D"): 8,
               ord("L"): 8}
_FBX_ARRAY = {ord("b"): 1, ord("c"): 1, ord("i"): 4, ord("l"): 8, ord("f"): 4, ord("d"): 8}


def _check_fbx(path: Path, size: int, memory_bytes: int) -> None:
    """Walk a binary FBX's record tree as Blender's reader will, trusting no declared length.

    Refused: a header other than FBX binary's (``import_error``: ASCII FBX is not read by Blender),
    a record or property reaching past its parent or the file (truncation, random bytes), an
    unknown property type, an array whose declared size disagrees with its bytes
    (``buffer_size_mismatch``) or whose decompressed arrays total more than the child may allocate
    (``memory_bomb``: ``[None] * 4e9`` is what Blender's reader does with a random property count).
    """
    import mmap
    import struct

    with open(path, "rb") as fh:
        if fh.read(len(FBX_MAGIC)) != FBX_MAGIC:
            fh.seek(0)
            head = fh.read(256).lstrip(b"\xef\xbb\xbf \t\r\n")
            what = "an ASCII FBX (Blender reads binary FBX only)" if head[:1] == b";" or b"FBXHeader" in head \
                else "not an FBX file (no binary FBX header)"
            raise MeshError("import_error", what)
        if size < 27:
            raise MeshError("import_error", f"truncated FBX: {size} bytes")
        with mmap.mmap(fh.fileno(), 0, access=mmap.ACCESS_READ) as m:
            version = struct.unpack_from("<I", m, 23)[0]
            wide = version >= 7500
            rec = struct.Struct("<QQQB" if wide else "<IIIB")
            null = rec.size
            unpack_u32 = struct.Struct("<I").unpack_from
            unpack_arr = struct.Struct("<III").unpack_from
            expand = 0
            pos, stack = 27, [size]  # the end of each open record list (the top level's: the file's)
            while stack:
                end = stack[-1]
                if pos + null > end:
                    raise MeshError("import_error", f"truncated FBX: a record header at byte {pos} runs past "
                                                    f"byte {end}")
                rec_end, n_props, props_len, name_len = rec.unpack_from(m, pos)
                if rec_end == 0:  # the null record closing a list (at the top level, the footer follows)
                    pos += null
                    stack.pop()
                    if stack and pos != end:
                        raise MeshError("import_error", f"corrupt FBX: a nested list closes at byte {pos}, its "
                                                        f"record ends at {end}")
                    continue
                body = pos + null + name_len
                if not body + props_len <= rec_end <= end:
                    raise MeshError("import_error", f"truncated or corrupt FBX: the record at byte {pos} declares "
                                                    f"{props_len} property bytes and ends at {rec_end}; its "
                                                    f"parent ends at {end}")
                if n_props > props_len:
                    raise MeshError("import_error", f"corrupt FBX: the record at byte {pos} declares {n_props} "
                                                    f"properties in {props_len} bytes")
                q, stop = body, body + props_len
                for _ in range(n_props):
                    if q >= stop:
                        raise MeshError("import_error", f"corrupt FBX: properties of the record at byte {pos} "
                                                        f"run past their {props_len} bytes")
                    t = m[q]
                    q += 1
                    if t in _FBX_SCALAR:
                        q += _FBX_SCALAR[t]
                    elif t in (ord("S"), ord("R")):
                        q += 4 + (unpack_u32(m, q)[0] if q + 4 <= stop else 0)
                    elif t in _FBX_ARRAY:
                        if q + 12 > stop:
                            raise MeshError("import_error", f"corrupt FBX: a truncated array at byte {q}")
                        length, encoding, comp = unpack_arr(m, q)
                        q += 12 + comp
                        want = length * _FBX_ARRAY[t]
                        if (encoding == 0 and want != comp) or (encoding == 1 and want > _ZLIB_RATIO * comp + 64) \
                                or encoding > 1:
                            raise MeshError("buffer_size_mismatch",
                                            f"an FBX array at byte {q - 12 - comp} declares {length} items "
                                            f"({want} bytes) in {comp} bytes, encoding {encoding}")
                        expand += want
                    else:
                        raise MeshError("import_error", f"corrupt FBX: unknown property type {t:#x} at byte {q - 1}")
                if q > stop:
                    raise MeshError("import_error", f"corrupt FBX: properties of the record at byte {pos} run "
                                                    f"past their {props_len} bytes")
                if expand > memory_bytes:
                    raise MeshError("memory_bomb", f"the FBX arrays decompress to over {expand} bytes > the import's "
                                                   f"memory limit {memory_bytes}")
                pos = stop
                if pos < rec_end:  # nested records, closed by a null record
                    stack.append(rec_end)
                else:
                    pos = rec_end


def load_blender(path: str | Path, fmt: str = "", *, max_faces: int = 2_000_000, max_file_bytes: int = 512 << 20,
                 weld_tolerance: float = 0.0, clean: bool = True, timeout: float | None = None,
                 memory_mb: int | None = None) -> list[Mesh]:
    """Load one FBX / .blend / USD / Alembic / STL file as primitives in world space (see module doc).

    Raises :class:`MeshError` with a stable ``reason`` for anything unusable; never lets the
    importer crash the caller.
    """
    from .checks import checked_size, clean_mesh, validate_arrays

    t_wall = time.perf_counter()
    path = Path(path)
    fmt = fmt or BLENDER_FORMATS.get(path.suffix.lower(), "")
    if not is_blender_format(fmt):
        raise MeshError("unsupported_format", f"{fmt or path.suffix!r} is not read through Blender")
    import importlib.util
    if importlib.util.find_spec("bpy") is None:  # the child would only fail to import it
        from ..errors import MissingExtra
        raise MeshError("missing_extra", MissingExtra("bpy", f"reading .{fmt} files (Blender's importer)").detail)
    size = checked_size(path, max_file_bytes)
    memory_mb = IMPORT_MEMORY_MB if memory_mb is None else memory_mb
    try:
        if fmt == "stl":
            _check_stl(path, size, max_faces)
        elif fmt == "fbx":
            _check_fbx(path, size, (memory_mb << 20) // 2 if memory_mb > 0 else 1 << 62)
    except MeshError:
        raise
    except Exception as exc:  # an unreadable header
        raise MeshError("import_error", f"{type(exc).__name__}: {exc}"[:400]) from None
    folder = Path(os.path.abspath(path)).parent
    result, arrays = _request(folder, {"path": os.path.abspath(path), "fmt": fmt, "max_faces": int(max_faces)},
                              IMPORT_TIMEOUT_S if timeout is None else timeout, memory_mb)
    if not result.get("ok"):
        raise MeshError(result.get("reason", "import_error"), str(result.get("detail", ""))[:500])
    prims = []
    for k, name in enumerate(result["names"]):
        V, F = arrays[f"V{k}"], arrays[f"F{k}"]
        UV = arrays.get(f"UV{k}")
        validate_arrays(V, F, UV, name)
        mesh = Mesh(V, F, UV, name=name)
        prims.append(clean_mesh(mesh, weld_tolerance) if clean else mesh)
    if not prims or sum(len(p.F) for p in prims) == 0:
        raise MeshError("empty", result.get("detail") or "no mesh triangles")
    wall = time.perf_counter() - t_wall
    for p in prims:
        p.info.update(import_seconds=float(result["import_seconds"]), import_wall_seconds=wall,
                      importer=result["importer"], missing_libraries=len(result.get("missing_libraries", ())),
                      import_confined=result.get("contained", ""))
    return prims


class _Server:
    """One child process that imports files of one folder (it may read only there)."""

    def __init__(self, folder: Path, memory_mb: int) -> None:
        self.folder, self.memory_mb, self.pid = folder, memory_mb, os.getpid()
        self.tmp = Path(tempfile.mkdtemp(prefix="artuv-blender-"))
        self.log = self.tmp / "blender.log"
        self.log.touch()
        self.buf, self.served = b"", 0
        user = self.tmp / "blender-user"  # Blender's user folders: none of the caller's preferences or add-ons
        env = {**os.environ, "PYTHONPATH": os.pathsep.join(
            [str(Path(__file__).resolve().parents[2]), os.environ.get("PYTHONPATH", "")]),
            **{f"BLENDER_USER_{k}": str(user / k.lower()) for k in
               ("RESOURCES", "CONFIG", "SCRIPTS", "EXTENSIONS", "DATAFILES")},
            "TMPDIR": str(self.tmp), "TMP": str(self.tmp), "TEMP": str(self.tmp)}
        with open(self.log, "ab") as log:  # O_APPEND: the caller may truncate it between files
            self.proc = subprocess.Popen(
                [sys.executable, "-m", "artuv_bench.io.blender_import", "--serve", str(folder), str(self.tmp),
                 str(memory_mb)], stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=log,
                start_new_session=True, env=env, cwd=self.tmp)
        hello = self._read(START_TIMEOUT_S)
        if hello is None or not hello.get("ready"):
            detail = self._death()
            self.close()
            raise MeshError("import_error", f"Blender did not start: {detail}")
        self.contained = hello.get("contained", "")

    def _read(self, timeout: float) -> dict | None:
        """The child's next message, or None (it died or the time ran out: see ``self.timed_out``)."""
        deadline = time.monotonic() + timeout
        self.timed_out = False
        fd = self.proc.stdout.fileno()
        while b"\n" not in self.buf:
            left = deadline - time.monotonic()
            if left <= 0:
                self.timed_out = True
                return None
            ready, _, _ = select.select([fd], [], [], left)
            if ready:
                chunk = os.read(fd, 1 << 16)
                if not chunk:
                    return None
                self.buf += chunk
        line, self.buf = self.buf.split(b"\n", 1)
        try:
            return json.loads(line)
        except ValueError:
            return {"ok": False, "reason": "import_error", "detail": f"unreadable reply {line[:200]!r}"}

    def _death(self) -> str:
        try:
            rc = self.proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            self.kill()
            rc = self.proc.wait()
        what = (f"killed by signal {signal.Signals(-rc).name}" if rc < 0 else f"exit code {rc}")
        lines = [ln.strip() for ln in self.log.read_text(errors="replace").splitlines() if ln.strip()]
        tail = [ln for ln in lines if "WARNING" not in ln and " took " not in ln][-4:]
        return f"{what}: {' | '.join(tail)}"[:500]

    def alive(self) -> bool:
        return self.proc.poll() is None and self.pid == os.getpid()

    def request(self, task: dict, timeout: float) -> tuple[dict | None, str]:
        """``(reply, "")``, or ``(None, why)`` when the child died or timed out (it is then gone)."""
        with open(self.log, "wb"):
            pass  # the log holds this file's messages only
        try:
            self.proc.stdin.write(json.dumps(task).encode() + b"\n")
            self.proc.stdin.flush()
        except OSError:
            return None, self._death()
        self.served += 1
        reply = self._read(timeout)
        if reply is None:
            if self.timed_out:
                self.kill()
                self.proc.wait()
                return None, f"timeout: Blender's import took over {timeout:g} s (killed)"
            return None, self._death()
        return reply, ""

    def kill(self) -> None:
        try:
            os.killpg(self.proc.pid, signal.SIGKILL)
        except (ProcessLookupError, PermissionError):
            pass

    def close(self) -> None:
        if self.pid == os.getpid():
            if self.proc.poll() is None:
                try:
                    self.proc.stdin.close()  # the child exits at end of input
                    self.proc.wait(timeout=5)
                except (OSError, subprocess.TimeoutExpired):
                    self.kill()
                    self.proc.wait()
            shutil.rmtree(self.tmp, ignore_errors=True)


_LOCK = threading.Lock()
_SERVER: _Server | None = None


def _close_server() -> None:
    global _SERVER
    if _SERVER is not None:
        _SERVER.close()
        _SERVER = None


atexit.register(_close_server)


def _request(folder: Path, task: dict, timeout: float, memory_mb: int) -> tuple[dict, dict]:
    """Import one file in a child for ``folder``: ``(reply, arrays)``."""
    global _SERVER
    with _LOCK:
        for _attempt in range(2):
            if _SERVER is not None and (not _SERVER.alive() or _SERVER.folder != folder
                                        or _SERVER.memory_mb != memory_mb):
                _SERVER.close()
                _SERVER = None
            if _SERVER is None:
                _SERVER = _Server(folder, memory_mb)
            reused = _SERVER.served > 0
            reply, why = _SERVER.request(task, timeout)
            if reply is not None:
                arrays = {}
                if reply.get("npz"):
                    with np.load(reply["npz"]) as z:
                        arrays = {k: z[k] for k in z.files}
                    os.unlink(reply["npz"])
                return {**reply, "contained": _SERVER.contained}, arrays
            _SERVER.close()
            _SERVER = None
            if why.startswith("timeout"):
                return {"ok": False, "reason": "import_error", "detail": why}, {}
            if not reused:  # a fresh child died on this very file
                break
            # a child that had imported other files died: start a fresh one and try once more, so
            # that the damage an earlier file may have done is not blamed on this one
        return {"ok": False, "reason": "import_error", "detail": f"Blender died importing it ({why})"}, {}


# ---------------------------------------------------------------------------------------- child side

_LL_EXECUTE, _LL_READ_FILE, _LL_READ_DIR = 1 << 0, 1 << 2, 1 << 3


def _confine(folder: Path, tmp: Path) -> str:
    """Landlock: read only the file's folder and the installation, write only ``tmp``, no TCP.

    Returns the mechanism (``landlock`` or ``none: why``).  The syscalls and structures are
    :mod:`artuv_bench.sandbox`'s; the rules differ (the sandbox handles writes only).
    """
    from .. import sandbox as sb

    try:
        return _landlock_reads(sb, folder, tmp)
    except AttributeError as exc:  # sandbox.py's internals changed: say so rather than fail every import
        return f"none: {exc}"


def _landlock_reads(sb, folder: Path, tmp: Path) -> str:
    import site
    import sysconfig

    abi = sb.landlock_abi()
    if abi <= 0 or os.environ.get("ARTUV_BENCH_SANDBOX", "").strip().lower() == "off":
        return "none: no Landlock in this kernel" if abi <= 0 else "none: ARTUV_BENCH_SANDBOX=off"
    write = sb._FS_WRITE_ABI1 | (sb._FS_REFER if abi >= 2 else 0) | (sb._FS_TRUNCATE if abi >= 3 else 0)
    read = _LL_READ_FILE | _LL_READ_DIR
    attr = sb._RulesetAttr(write | read, sb._NET_BIND_TCP | sb._NET_CONNECT_TCP if abi >= 4 else 0, 0)
    size = 16 if abi >= 4 else 8
    installed = {sys.prefix, sys.base_prefix, sys.exec_prefix, sys.base_exec_prefix,
                 *site.getsitepackages(), site.getusersitepackages(), *sysconfig.get_paths().values(),
                 str(Path(__file__).resolve().parents[1])}
    system = {"/usr/lib", "/usr/lib64", "/lib", "/lib64", "/usr/local/lib", "/proc", "/sys", "/dev",
              "/usr/share/zoneinfo"}
    rules = [(Path(p), read) for p in sorted(installed | system) if p] + [(folder, read), (tmp, read | write),
                                                                         (Path("/dev/null"), sb._FS_WRITE_FILE)]
    try:
        sb.restrict_self(attr, size, rules, sb._FS_WRITE_FILE | _LL_READ_FILE | (sb._FS_TRUNCATE if abi >= 3 else 0))
    except OSError as exc:
        return f"none: Landlock failed ({exc})"
    return "landlock"


def _reset(bpy) -> None:
    bpy.ops.wm.read_factory_settings(use_empty=True)
    prefs = bpy.context.preferences.filepaths
    # Never run a file's Python: factory settings have auto-execution off; make sure it stays off
    # (the .blend opener is also told use_scripts=False).
    if prefs.use_scripts_auto_execute:
        prefs.use_scripts_auto_execute = False
    assert prefs.use_scripts_auto_execute is False


def _import(bpy, path: str, fmt: str) -> set:
    """Run Blender's importer for ``fmt``; returns the operator's result set."""
    if fmt == "fbx":
        return bpy.ops.import_scene.fbx(filepath=path, use_image_search=False, use_anim=False,
                                        use_custom_props=False)
    if fmt == "blend":
        # use_scripts=False: the file's scripts and Python drivers stay disabled (auto-exec is off)
        return bpy.ops.wm.open_mainfile(filepath=path, load_ui=False, use_scripts=False)
    if fmt in ("usd", "usda", "usdc", "usdz"):
        return bpy.ops.wm.usd_import(filepath=path, import_cameras=False, import_lights=False,
                                     import_volumes=False, import_points=False, import_curves=False,
                                     import_textures_mode="IMPORT_NONE", create_world_material=False,
                                     validate_meshes=True, set_frame_range=False)
    if fmt == "abc":
        return bpy.ops.wm.alembic_import(filepath=path, validate_meshes=True, as_background_job=False,
                                         set_frame_range=False)
    if fmt == "stl":
        return bpy.ops.wm.stl_import(filepath=path)
    raise MeshError("unsupported_format", fmt)


def _base_faces(bpy) -> int:
    return sum(len(ob.data.polygons) for ob in bpy.context.scene.objects if ob.type == "MESH" and ob.data)


def _read_scene(bpy, max_faces: int) -> tuple[list[str], dict[str, np.ndarray], dict]:
    """Every visible mesh instance, evaluated: per (instance, material) ``V``, ``F``, ``UV``."""
    dg = bpy.context.evaluated_depsgraph_get()
    cache: dict[str, tuple] = {}
    placed, skipped, n_tri = [], {}, 0
    for inst in dg.object_instances:
        ob = inst.object
        if not inst.is_instance and not inst.show_self:
            continue
        if ob.type != "MESH":
            skipped[ob.type.lower()] = skipped.get(ob.type.lower(), 0) + 1
            continue
        key = ob.name
        if key not in cache:
            me = ob.to_mesh()
            try:
                tris = me.loop_triangles
                nv, nt = len(me.vertices), len(tris)
                co = np.zeros(3 * nv, np.float32)
                me.vertices.foreach_get("co", co)
                tv, tl, tm = np.zeros(3 * nt, np.int32), np.zeros(3 * nt, np.int32), np.zeros(nt, np.int32)
                tris.foreach_get("vertices", tv)
                tris.foreach_get("loops", tl)
                tris.foreach_get("material_index", tm)
                uv = None
                layer = me.uv_layers.active
                if layer is not None and len(me.loops):
                    lu = np.zeros(2 * len(me.loops), np.float32)
                    layer.data.foreach_get("uv", lu)
                    uv = lu.reshape(-1, 2)[tl.reshape(-1, 3)]
                slots = [s.material.name if s.material else s.name for s in ob.material_slots]
            finally:
                ob.to_mesh_clear()
            cache[key] = (co.reshape(-1, 3).astype(np.float64), tv.reshape(-1, 3), tm, uv, slots)
        n_tri += len(cache[key][1])
        if n_tri > max_faces:
            raise MeshError("too_many_faces", f"over {max_faces} triangles after Blender applied the modifiers")
        placed.append((key, np.array(inst.matrix_world, dtype=np.float64)))
    placed.sort(key=lambda item: (item[0], item[1].tobytes()))
    uses: dict[str, int] = {}
    for key, _ in placed:
        uses[key] = uses.get(key, 0) + 1
    seen: dict[str, int] = {}
    names, arrays = [], {}
    for key, M in placed:
        co, tv, tm, uv, slots = cache[key]
        k = seen[key] = seen.get(key, -1) + 1
        base = key if uses[key] == 1 else f"{key}@{k}"
        Vw = co @ M[:3, :3].T + M[:3, 3]
        mirrored = np.linalg.det(M[:3, :3]) < 0
        mats = np.unique(tm)
        for m in mats:
            sel = tm == m
            if len(mats) > 1:
                name = f"{base}/{slots[m] if 0 <= m < len(slots) else f'material{m}'}"
            else:
                name = base
            corners = tv[sel].reshape(-1)
            if uv is not None:  # one vertex per (Blender vertex, UV) pair
                cuv = uv[sel].reshape(-1, 2).astype(np.float64)
                keys = np.column_stack([corners.astype(np.float64), cuv])
                uniq, inv = np.unique(keys, axis=0, return_inverse=True)
                V, UV = Vw[uniq[:, 0].astype(np.int64)], uniq[:, 1:]
            else:
                used, inv = np.unique(corners, return_inverse=True)
                V, UV = Vw[used], None
            F = inv.reshape(-1, 3).astype(np.int64)
            if mirrored:
                F = F[:, ::-1].copy()
            i = len(names)
            names.append(name)
            arrays[f"V{i}"], arrays[f"F{i}"] = V, F
            if UV is not None:
                arrays[f"UV{i}"] = UV
    return names, arrays, skipped


def _serve_one(bpy, task: dict, tmp: Path, n: int) -> dict:
    _reset(bpy)
    path, fmt = task["path"], task["fmt"]
    t0 = time.perf_counter()
    try:
        result = _import(bpy, path, fmt)
    except RuntimeError as exc:  # the operator's error report
        msg = " ".join(str(exc).split())
        return {"ok": False, "reason": "import_error", "detail": f"Blender's {fmt} importer: {msg}"[:500]}
    seconds = time.perf_counter() - t0
    # open_mainfile with load_ui=False keeps this session's preferences (a .blend does not carry the
    # user preferences); auto-execution must still be off
    assert bpy.context.preferences.filepaths.use_scripts_auto_execute is False
    if "FINISHED" not in result:
        return {"ok": False, "reason": "import_error",
                "detail": f"Blender's {fmt} importer returned {sorted(result)} (it could not read the file)"}
    missing = sorted(lib.filepath for lib in bpy.data.libraries if lib.is_missing)
    base = _base_faces(bpy)
    if base > task["max_faces"]:
        raise MeshError("too_many_faces", f"{base} polygons > {task['max_faces']}")
    names, arrays, skipped = _read_scene(bpy, task["max_faces"])
    out = {"ok": True, "names": names, "import_seconds": seconds, "importer": _importer_name(fmt),
           "skipped": skipped, "missing_libraries": missing, "npz": ""}
    if not names:
        kinds = ", ".join(f"{v} {k}" for k, v in sorted(skipped.items()))
        out["detail"] = "no mesh object" + (f" (only {kinds})" if kinds else "") + (
            f"; linked libraries not found or outside the file's folder: {', '.join(missing)}" if missing else "")
    else:
        npz = tmp / f"result-{n}.npz"
        np.savez(npz, **arrays)
        out["npz"] = str(npz)
    return out


def _importer_name(fmt: str) -> str:
    return {"fbx": "import_scene.fbx", "blend": "wm.open_mainfile", "abc": "wm.alembic_import",
            "stl": "wm.stl_import"}.get(fmt, "wm.usd_import")


def _serve(folder: str, tmp: str, memory_mb: int) -> int:
    proto = os.fdopen(os.dup(1), "w", buffering=1)
    os.dup2(2, 1)  # Blender's own prints go to the log, not into the replies
    if memory_mb > 0:
        limit = memory_mb << 20
        resource.setrlimit(resource.RLIMIT_AS, (limit, limit))
    from ..solvers.blender import _clean_inherited_path

    _clean_inherited_path()
    import bpy  # noqa: heavy, only in this child

    _reset(bpy)
    import io_scene_fbx.import_fbx  # noqa: F401  (the FBX importer's module, imported before confinement)
    contained = _confine(Path(folder), Path(tmp))
    proto.write(json.dumps({"ready": True, "contained": contained}) + "\n")
    for n, line in enumerate(sys.stdin):
        try:
            task = json.loads(line)
            reply = _serve_one(bpy, task, Path(tmp), n)
        except MeshError as exc:
            reply = {"ok": False, "reason": exc.reason, "detail": exc.detail}
        except MemoryError:
            reply = {"ok": False, "reason": "import_error", "detail": f"out of memory (limit {memory_mb} MiB)"}
        except Exception as exc:  # anything else Blender or the reader raised: the file's error
            reply = {"ok": False, "reason": "import_error", "detail": f"{type(exc).__name__}: {exc}"[:500]}
        proto.write(json.dumps(reply) + "\n")
    return 0


if __name__ == "__main__":
    if len(sys.argv) == 5 and sys.argv[1] == "--serve":
        sys.exit(_serve(sys.argv[2], sys.argv[3], int(sys.argv[4])))
    sys.exit("usage: python -m artuv_bench.io.blender_import --serve FOLDER TMP MEMORY_MB")
