"""The parse ingest hands to split, so that each object file is parsed once per curation.

Ingest loads every object (:func:`artuv_bench.io.loaders.load_object`) to verify and count it;
split needs the same primitives to cut them into islands.  Ingest therefore writes the
primitives of the objects it passed to ``ingest/_parsed/part-NNNNN.npz`` (one file per
shard) and split reads them from there instead of parsing the file again.

On disk, not in memory: the runner runs a stage over every shard before the next stage
starts, and with ``--jobs N`` (or Dask, Ray) the shard's split may run in another process
or on another machine than its ingest, so a hand-over in memory would have to hold every
shard's meshes until split (82 MB of arrays on the realistic corpus, unbounded on a large
one) and would still need this path for a resumed run.  Measured on the realistic corpus
(314 objects; ``benchmarks/bench_parse.py``, one process, interleaved, a shared machine):
parsing them takes about 7 s of CPU, writing the hand-over adds 0.6 s to ingest, and split
takes 6 s less; ingest + split take 0.87 of the CPU time of parsing twice.  The hand-over
holds 19.8 MB between the two stages (zstd level 1; the arrays are 82 MB, the files 119 MB).

The file is not a table and no marker lists it, so tables stay byte-identical to a run
without it and losing it costs only time: split parses every object it does not find
there, or finds stale.  An entry is used only if

- the file belongs to the ingest part split reads (it names that part's fingerprint, so
  the ingest config, and with it the loader's limits, is the same),
- its object has the path and sha256 of the ingest row, and
- the file still has the size, mtime and sha256 it had when ingest parsed it (the same
  stamp a source's fingerprint uses, plus its bytes: a file edited after ingest is parsed
  again, and a vanished one gives split's load error, as without the cache).

What it does not see: files a model reads besides itself (a ``.gltf``'s ``.bin``) that
change between ingest and split; split then cuts what ingest counted.  The file is written
atomically (:func:`artuv_bench.io.store.atomic_file`) and deleted once the shard's split part
is complete, so a finished run holds none; ``--force`` removes it with the ingest folder.
"""
from __future__ import annotations

import contextlib
import io
import json
import os
import zipfile
from pathlib import Path

import numpy as np
import pyarrow as pa

from ..geometry.mesh import Mesh
from ..io.store import atomic_file, part_name, read_json, sha256_file

FOLDER = "_parsed"  # under the ingest folder: pandas and pyarrow skip names that start with "_"
INDEX = "index.json"
VERSION = 1
_CODEC = "zstd"
_LEVEL = 1  # zstd's fastest level: a quarter of the raw arrays on the realistic corpus


def cache_path(out: str | Path, shard: int) -> Path:
    """Where ingest leaves shard ``shard``'s primitives: ``<out>/ingest/_parsed/part-NNNNN.npz``."""
    return Path(out) / "ingest" / FOLDER / f"{part_name(shard)}.npz"


def file_stamp(path: str | Path) -> tuple[int, int] | None:
    """``(size, mtime_ns)`` of a file, or None when it cannot be stat'ed."""
    try:
        st = os.stat(path)
    except OSError:
        return None
    return st.st_size, st.st_mtime_ns


def discard(out: str | Path, shard: int) -> None:
    """Remove a shard's cache (its split part is complete), and the folder once it is empty."""
    path = cache_path(out, shard)
    path.unlink(missing_ok=True)
    try:
        path.parent.rmdir()
    except OSError:  # not empty (other shards' caches), or already gone
        pass


def _jsonable(info: dict) -> dict:
    """``Mesh.info`` with numpy scalars as Python numbers; raises TypeError for anything else."""
    out = {}
    for k, v in info.items():
        v = v.item() if isinstance(v, np.generic) else v
        if not isinstance(v, (bool, int, float, str)) and v is not None:
            raise TypeError(f"info[{k!r}] is a {type(v).__name__}")
        out[str(k)] = v
    return out


class Writer:
    """Streams the primitives of one ingest shard into its cache; the file appears only when the block
    ends without an error (a temp file until then, removed on an error).

    ``with Writer(cache_path(out, shard), fingerprint) as w: w.add(...)``.  One object's arrays
    are in memory at a time.  A shard with nothing to hand over leaves no file (and removes an
    older one).
    """

    def __init__(self, path: Path, ingest_fingerprint: str) -> None:
        self.path, self.fingerprint = Path(path), ingest_fingerprint
        self.objects: dict[str, dict] = {}
        self._codec = pa.Codec(_CODEC, _LEVEL)
        self._files = contextlib.ExitStack()
        self._zip: zipfile.ZipFile | None = None

    def __enter__(self) -> Writer:
        return self

    def add(self, object_id: str, path: str, sha256: str, stamp: tuple[int, int] | None,
            prims: list[Mesh]) -> bool:
        """Keep ``prims``, parsed from ``path`` whose ``(size, mtime_ns)`` was ``stamp`` before it was hashed.

        Returns False (nothing kept: split will parse the file) when the file's stamp changed
        while ingest read it, or a primitive's ``info`` holds something JSON cannot carry.
        """
        if stamp is None or file_stamp(path) != tuple(stamp):
            return False
        arrays, meta = {}, []
        try:
            for p, m in enumerate(prims):
                arrays[f"{p}_V"], arrays[f"{p}_F"] = m.V, m.F
                if m.UV is not None:
                    arrays[f"{p}_UV"] = m.UV
                    if m.FUV is not m.F:
                        arrays[f"{p}_FUV"] = m.FUV
                meta.append({"name": m.name, "uv": m.UV is not None, "fuv_is_f": m.FUV is m.F,
                             "info": _jsonable(m.info)})
        except TypeError:
            return False
        buf = io.BytesIO()
        np.savez(buf, **arrays)
        raw = buf.getvalue()
        if self._zip is None:
            fh = self._files.enter_context(atomic_file(self.path))
            self._zip = self._files.enter_context(zipfile.ZipFile(fh, "w", zipfile.ZIP_STORED))
        member = f"{len(self.objects):05d}.npz.zst"
        self._zip.writestr(member, self._codec.compress(raw, asbytes=True))
        self.objects[object_id] = {"path": str(path), "sha256": sha256, "bytes": stamp[0], "mtime_ns": stamp[1],
                                   "member": member, "raw_bytes": len(raw), "prims": meta}
        return True

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is not None:  # the temp file is removed; the exception goes on
            self._files.__exit__(exc_type, exc, tb)
            return
        if self._zip is None:
            self.path.unlink(missing_ok=True)
            return
        index = {"version": VERSION, "ingest_fingerprint": self.fingerprint, "codec": _CODEC,
                 "objects": self.objects}
        with self._files:
            self._zip.writestr(INDEX, json.dumps(index, sort_keys=True))


class Reader:
    """The primitives ingest left for one shard, for the objects whose file has not changed since."""

    def __init__(self, path: Path, index: dict) -> None:
        self.path, self.objects = path, index.get("objects", {})
        self._codec = pa.Codec(index.get("codec", _CODEC))

    @classmethod
    def open(cls, out: str | Path, shard: int) -> Reader | None:
        """The shard's cache, if there is one made by the ingest part now in ``out`` (else None)."""
        path = cache_path(out, shard)
        marker = read_json(Path(out) / "ingest" / "_markers" / f"{part_name(shard)}.json") or {}
        try:
            with zipfile.ZipFile(path) as zf:
                index = json.loads(zf.read(INDEX))
        except FileNotFoundError:
            return None
        except (OSError, KeyError, ValueError, zipfile.BadZipFile):  # damaged: parse instead
            return None
        if index.get("version") != VERSION or index.get("ingest_fingerprint") != marker.get("fingerprint"):
            return None
        return cls(path, index)

    def get(self, object_id: str, path: str, sha256: str) -> list[Mesh] | None:
        """The object's primitives as ingest parsed them, or None: not cached, or the file changed since."""
        e = self.objects.get(object_id)
        if e is None or e["path"] != str(path) or e["sha256"] != sha256 or not sha256:
            return None
        if file_stamp(path) != (e["bytes"], e["mtime_ns"]):
            return None
        try:
            if sha256_file(path) != sha256:
                return None
            with zipfile.ZipFile(self.path) as zf:
                data = zf.read(e["member"])
            raw = self._codec.decompress(data, decompressed_size=e["raw_bytes"], asbytes=True)
            with np.load(io.BytesIO(raw), allow_pickle=False) as z:
                arrays = {k: z[k] for k in z.files}
            prims = []
            for p, m in enumerate(e["prims"]):
                UV = arrays[f"{p}_UV"] if m["uv"] else None
                FUV = None if m["fuv_is_f"] or UV is None else arrays[f"{p}_FUV"]
                prims.append(Mesh(arrays[f"{p}_V"], arrays[f"{p}_F"], UV, FUV, name=m["name"], info=dict(m["info"])))
        except Exception:  # a damaged entry (truncated file, bad member): split parses the file itself
            return None
        return prims
