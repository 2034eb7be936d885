"""Stage 1: one row per object: verified hash, format, counts, UVs, status."""
from __future__ import annotations

import hashlib

import pyarrow as pa

from ..loaders import load_object
from ..mesh import MeshError
from .base import STATUS_FIELDS, Stage, StageResult, status

SOURCE_SCHEMA = pa.schema([
    ("object_id", pa.string()), ("source", pa.string()), ("path", pa.string()), ("format", pa.string()),
    ("license", pa.string()), ("sha256_expected", pa.string()), ("extra", pa.string()),
])

#: reasons that mean "the input is broken" (error) rather than "not usable here" (dropped)
DROP_REASONS = {"no_uv", "too_many_faces", "file_too_large", "unsupported_format"}


def sha256_file(path: str, chunk: int = 1 << 20) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        while block := fh.read(chunk):
            h.update(block)
    return h.hexdigest()


class Ingest(Stage):
    name = "ingest"
    version = "1"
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
        c = cfg["ingest"]
        rows = []
        for rec in inputs["sources"].to_dict("records"):
            row = {k: rec[k] for k in ("object_id", "source", "path", "format", "license", "sha256_expected")}
            row.update(sha256="", sha256_verified=False, n_primitives=0, n_uv_primitives=0, n_vertices=0,
                       n_faces=0, has_uv=False, removed_degenerate_faces=0, removed_duplicate_faces=0)
            rows.append(row)
            try:
                if not rec["path"]:
                    raise MeshError("missing_file", "the source could not resolve this object to a local file")
                try:
                    row["sha256"] = sha256_file(rec["path"])
                except OSError as exc:
                    raise MeshError("missing_file", str(exc)) from None
                if rec["sha256_expected"]:
                    if row["sha256"] != rec["sha256_expected"].lower():
                        raise MeshError("sha256_mismatch", f"expected {rec['sha256_expected']}, file has {row['sha256']}")
                    row["sha256_verified"] = True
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
            row.update(status("" if uv_prims else "no_uv", "" if uv_prims else "no primitive has texture coordinates"))
        return StageResult(rows)
