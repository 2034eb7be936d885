"""Stage 1: one row per object: verified hash, format, counts, UVs, status.

Every record gets a row, also the files no loader reads (a folder source lists every file):
``companion_file`` for a file a model of the folder refers to (a glTF's ``.bin``, an OBJ's
``.mtl``, a texture), ``unsupported_format`` for the rest; both are dropped, with their hash.
Run by the runner, it also leaves the primitives of the objects it passes for split, so no file
is parsed twice (:mod:`.parsed`).  The time inside Blender's importer for the formats read through it
(:mod:`artuv_bench.io.blender_import`) is in the timing sidecar (``ingest/_timings/``,
``call_seconds``; none for the others), not in the table, so tables stay byte-identical
across runs.
"""
from __future__ import annotations

import json
import time

import pyarrow as pa

from ..io.loaders import FORMATS, load_object
from ..geometry.mesh import MeshError
from ..io.store import sha256_file  # noqa: F401  (also imported from here)
from . import parsed
from .base import STATUS_FIELDS, Shard, Stage, StageResult, status

SOURCE_SCHEMA = pa.schema([
    ("object_id", pa.string()), ("source", pa.string()), ("path", pa.string()), ("format", pa.string()),
    ("license", pa.string()), ("sha256_expected", pa.string()), ("extra", pa.string()),
])

#: reasons that mean "the input is broken" (error) rather than "not usable here" (dropped)
DROP_REASONS = {"no_uv", "too_many_faces", "file_too_large", "unsupported_format", "benchmark_test_object", "companion_file"}


def _unreadable(rec: dict) -> MeshError:
    """Why a record whose format no loader reads is dropped: it is a model's companion, or unsupported."""
    try:
        owners = json.loads(rec.get("extra") or "{}").get("companion_of", [])
    except (ValueError, AttributeError):
        owners = []
    if owners:
        more = f" (and {len(owners) - 1} more)" if len(owners) > 1 else ""
        return MeshError("companion_file", f"a file that {owners[0]}{more} refers to; it is read with that model")
    what = f"'.{rec['format']}' files" if rec["format"] else "files without a suffix"
    return MeshError("unsupported_format", f"no loader reads {what}")


class Ingest(Stage):
    name = "ingest"
    version = "3"
    inputs = ("sources",)
    key = "object_id"
    schema = pa.schema([
        ("object_id", pa.string()), ("source", pa.string()), ("path", pa.string()),
        ("format", pa.string()), ("license", pa.string()), ("sha256", pa.string()),
        ("sha256_expected", pa.string()), ("sha256_verified", pa.bool_()),
        ("n_primitives", pa.int32()), ("n_uv_primitives", pa.int32()),
        ("n_vertices", pa.int64()), ("n_faces", pa.int64()), ("has_uv", pa.bool_()),
        ("removed_degenerate_faces", pa.int64()), ("removed_duplicate_faces", pa.int64()),
        *STATUS_FIELDS,
    ])

    def process(self, inputs, cfg):
        return self._ingest(inputs, cfg, None)

    def process_shard(self, inputs, cfg, shard: Shard):
        with parsed.Writer(parsed.cache_path(shard.out, shard.index), shard.fingerprint) as cache:
            return self._ingest(inputs, cfg, cache)

    def _ingest(self, inputs, cfg, cache: parsed.Writer | None) -> StageResult:
        c = cfg["ingest"]
        rows, timings = [], []
        loadable = set(FORMATS.values())
        from ..evaluation.benchmarks import excluded_objects
        excluded = excluded_objects(c["exclude_benchmarks"])
        for rec in inputs["sources"].to_dict("records"):
            t0 = time.perf_counter()
            row = {k: rec[k] for k in ("object_id", "source", "path", "format", "license", "sha256_expected")}
            row.update(sha256="", sha256_verified=False, n_primitives=0, n_uv_primitives=0, n_vertices=0,
                       n_faces=0, has_uv=False, removed_degenerate_faces=0, removed_duplicate_faces=0)
            rows.append(row)
            try:
                if not rec["path"]:
                    raise MeshError("missing_file", "the source could not resolve this object to a local file")
                stamp = parsed.file_stamp(rec["path"]) if cache is not None else None
                try:
                    row["sha256"] = sha256_file(rec["path"])
                except OSError as exc:
                    raise MeshError("missing_file", str(exc)) from None
                if rec["sha256_expected"]:
                    if row["sha256"] != rec["sha256_expected"].lower():
                        raise MeshError("sha256_mismatch", f"expected {rec['sha256_expected']}, file has {row['sha256']}")
                    row["sha256_verified"] = True
                if row["sha256"] in excluded:
                    raise MeshError("benchmark_test_object", f"a test object of the {excluded[row['sha256']]} "
                                    "benchmark: never curated into training data (ingest.exclude_benchmarks)")
                if rec["format"] not in loadable:
                    raise _unreadable(rec)
                prims = load_object(rec["path"], rec["format"], max_faces=c["max_faces"],
                                    max_file_bytes=c["max_file_bytes"], weld_tolerance=c["weld_tolerance"])
            except MeshError as exc:
                row.update(status(exc.reason, exc.detail, dropped=exc.reason in DROP_REASONS))
                continue
            uv_prims = [p for p in prims if p.has_uv]
            row.update(
                n_primitives=len(prims), n_uv_primitives=len(uv_prims),
                n_vertices=sum(len(p.V) for p in prims), n_faces=sum(len(p.F) for p in prims),
                has_uv=bool(uv_prims),
                removed_degenerate_faces=sum(p.info.get("removed_degenerate_faces", 0) for p in prims),
                removed_duplicate_faces=sum(p.info.get("removed_duplicate_faces", 0) for p in prims))
            if any("import_seconds" in p.info for p in prims):
                timings.append({"row_id": rec["object_id"], "seconds": time.perf_counter() - t0,
                                "call_seconds": float(max(p.info["import_seconds"] for p in prims
                                                          if "import_seconds" in p.info))})
            row.update(status("" if uv_prims else "no_uv", "" if uv_prims else "no primitive has texture coordinates"))
            if uv_prims and cache is not None:  # an ok row: split cuts it
                cache.add(rec["object_id"], rec["path"], row["sha256"], stamp, prims)
        return StageResult(rows, timings)
