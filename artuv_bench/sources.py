"""Where objects come from: a folder, an Objaverse tree, an Objaverse-XL table, a 3D-FUTURE tree.

Each source lists :class:`SourceRecord` rows (no file is parsed here); ingest
then verifies and loads them.  Object ids are stable: they come from the source
(uid, sha256, model id) or from the path relative to the folder.
"""
from __future__ import annotations

import csv
import gzip
import json
import os
from dataclasses import asdict, dataclass
from pathlib import Path

from .loaders import FORMATS, format_of

KINDS = ("folder", "objaverse", "objaverse-xl", "3d-future")
FUTURE_LICENSE = "3D-FUTURE terms of use (non-commercial research)"


@dataclass(frozen=True)
class SourceRecord:
    object_id: str
    source: str
    path: str
    format: str
    license: str = ""
    sha256_expected: str = ""
    extra: str = "{}"

    def as_row(self) -> dict:
        return asdict(self)


def _read_json(path: Path):
    opener = gzip.open if path.suffix == ".gz" else open
    with opener(path, "rt", encoding="utf-8") as fh:
        return json.load(fh)


def _first_existing(folder: Path, names: tuple[str, ...]) -> Path | None:
    return next((folder / n for n in names if (folder / n).is_file()), None)


def detect_kind(src: Path) -> str:
    if src.is_file() and src.suffix.lower() in (".csv", ".parquet"):
        return "objaverse-xl"
    if src.is_dir():
        if _first_existing(src, ("object-paths.json.gz", "object-paths.json")):
            return "objaverse"
        if (src / "model_info.json").is_file():
            return "3d-future"
        return "folder"
    raise FileNotFoundError(f"source {src} is neither a folder nor a .csv/.parquet table")


def _manifest(path: Path | None) -> dict[Path, dict]:
    """Optional CSV with ``file`` (relative to the CSV) and ``sha256``/``license`` columns."""
    if path is None:
        return {}
    with open(path, newline="", encoding="utf-8") as fh:
        rows = list(csv.DictReader(fh))
    return {(path.parent / r["file"]).resolve(): r for r in rows if r.get("file")}


def from_folder(root: Path, manifest: Path | None = None) -> list[SourceRecord]:
    known = _manifest(manifest)
    out = []
    found = [Path(d) / f for d, _dirs, files in os.walk(root, followlinks=True) for f in files]
    for p in sorted(found):
        if p.suffix.lower() not in FORMATS:
            continue
        meta = known.get(p.resolve(), {})
        out.append(SourceRecord(
            object_id=p.relative_to(root).as_posix(), source="folder", path=str(p),
            format=format_of(p), license=meta.get("license", ""),
            sha256_expected=meta.get("sha256", "")))
    return out


def from_objaverse(root: Path) -> list[SourceRecord]:
    paths = _read_json(_first_existing(root, ("object-paths.json.gz", "object-paths.json")))
    ann_path = _first_existing(root, ("annotations.json.gz", "annotations.json"))
    ann = _read_json(ann_path) if ann_path else {}
    out = []
    for uid in sorted(paths):
        rel = paths[uid]
        meta = ann.get(uid, {}) if isinstance(ann, dict) else {}
        out.append(SourceRecord(
            object_id=uid, source="objaverse", path=str(root / rel), format=format_of(rel) or "glb",
            license=str(meta.get("license", "")), sha256_expected=str(meta.get("sha256", "")),
            extra=json.dumps({"rel_path": rel})))
    return out


def _xl_candidates(root: Path, row: dict) -> list[Path]:
    sha, ftype, source = row.get("sha256", ""), row.get("fileType", ""), row.get("source", "")
    ident = str(row.get("fileIdentifier", ""))
    base = ident.rstrip("/").rsplit("/", 1)[-1]
    local = ident[len("file://"):] if ident.startswith("file://") else ident
    cands = []
    if row.get("local_path"):
        cands.append(root / str(row["local_path"]))
    if sha and ftype:
        cands += [root / source / f"{sha}.{ftype}", root / f"{sha}.{ftype}"]
    if "://" not in local and local:
        cands.append(root / local)
    if base:
        cands += [root / source / base, root / base]
    return cands


def from_objaverse_xl(table: Path, root: Path | None = None) -> list[SourceRecord]:
    """Annotation table (fileIdentifier, source, license, fileType, sha256) resolved to local files.

    Resolution order per row: ``local_path`` column, ``<root>/<source>/<sha256>.<fileType>``,
    ``<root>/<sha256>.<fileType>``, a local ``fileIdentifier``, then its basename.
    Nothing is downloaded here; an unresolved row is listed with an empty path.
    """
    import pandas as pd

    root = root or table.parent
    df = pd.read_parquet(table) if table.suffix.lower() == ".parquet" else pd.read_csv(table, dtype=str)
    df = df.fillna("")
    missing = {"fileIdentifier", "sha256"} - set(df.columns)
    if missing:
        raise ValueError(f"{table}: missing columns {sorted(missing)}")
    out = []
    for row in df.to_dict("records"):
        path = next((c for c in _xl_candidates(root, row) if c.is_file()), None)
        ftype = str(row.get("fileType", "")).lower()
        out.append(SourceRecord(
            object_id=str(row["sha256"]) or str(row["fileIdentifier"]), source=f"objaverse-xl:{row.get('source', '')}",
            path=str(path) if path else "", format=ftype if f".{ftype}" in FORMATS else format_of(path or ""),
            license=str(row.get("license", "")), sha256_expected=str(row["sha256"]),
            extra=json.dumps({"fileIdentifier": row["fileIdentifier"]})))
    return sorted(out, key=lambda r: r.object_id)


def from_3d_future(root: Path) -> list[SourceRecord]:
    info = _read_json(root / "model_info.json")
    out = []
    for item in info:
        mid = str(item["model_id"])
        obj = _first_existing(root / mid, ("normalized_model.obj", "raw_model.obj"))
        path = obj or (root / mid / "normalized_model.obj")
        keep = {k: item[k] for k in ("super-category", "category", "style") if k in item}
        out.append(SourceRecord(object_id=mid, source="3d-future", path=str(path), format="obj",
                                license=FUTURE_LICENSE, extra=json.dumps(keep, sort_keys=True)))
    return sorted(out, key=lambda r: r.object_id)


def discover(src: str | Path, kind: str = "auto", manifest: str | Path | None = None,
             root: str | Path | None = None) -> list[SourceRecord]:
    """List the objects of a source, sorted by object id; ids are unique."""
    src = Path(src)
    kind = detect_kind(src) if kind == "auto" else kind
    if kind == "folder":
        records = from_folder(src, Path(manifest) if manifest else None)
    elif kind == "objaverse":
        records = from_objaverse(src)
    elif kind == "objaverse-xl":
        records = from_objaverse_xl(src, Path(root) if root else None)
    elif kind == "3d-future":
        records = from_3d_future(src)
    else:
        raise ValueError(f"unknown source kind {kind!r}; choose from {KINDS}")
    seen: dict[str, int] = {}
    unique = []
    for r in sorted(records, key=lambda r: r.object_id):
        n = seen.get(r.object_id, 0)
        seen[r.object_id] = n + 1
        if n:  # a second listing of the same id stays visible, under a suffixed id
            r = SourceRecord(**{**r.as_row(), "object_id": f"{r.object_id}~{n}"})
        unique.append(r)
    return unique
