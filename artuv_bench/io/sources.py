"""Where objects come from: a folder, an Objaverse tree, an Objaverse-XL table, a 3D-FUTURE tree.

Each source lists :class:`SourceRecord` rows (no mesh is parsed here); ingest
then verifies and loads them.  Object ids are stable: they come from the source
(uid, sha256, model id) or from the path relative to the folder.

The folder source lists **every file** below the folder (symlinks followed, sorted by path),
so that nothing in it is silently left out:

- a file with a suffix in :data:`artuv_bench.io.loaders.FORMATS` is a model, with that format;
- any other file gets its lower-case suffix as format (``"bin"``, ``"png"``, ``"txt"``; ``""``
  for a name without one), which no loader reads: ingest records it as dropped, with reason
  ``companion_file`` when a model of the folder references it, else ``unsupported_format``;
- a *companion* is a non-model file that a model names by a relative path resolving to it: a glTF's
  buffer and image ``uri``, an OBJ's ``mtllib`` and that MTL's texture maps, a COLLADA
  ``<init_from>``, a USDA ``@asset@`` path.  Its ``extra`` holds ``{"companion_of": [model ids]}``.
  References are found by a bounded text scan (the first :data:`SCAN_BYTES` of a model), never
  followed outside the folder, and only in folders that hold non-model files; a reference that the
  scan misses leaves the file ``unsupported_format`` (still a row).  Binary formats (GLB, FBX,
  ``.blend``, USDC/USDZ, Alembic) are not scanned: their external files show as ``unsupported_format``.
"""
from __future__ import annotations

import csv
import gzip
import json
import os
import re
from dataclasses import asdict, dataclass
from pathlib import Path
from urllib.parse import unquote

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


#: how much of a model (or MTL) file the companion scan reads
SCAN_BYTES = 8 << 20
_GLTF_URI = re.compile(rb'"uri"\s*:\s*"([^"\\]*(?:\\.[^"\\]*)*)"')
_OBJ_MTLLIB = re.compile(rb"^[ \t]*mtllib[ \t]+([^\r\n]+)", re.M)
_MTL_MAP = re.compile(rb"^[ \t]*(?:map_\w+|bump|disp|decal|refl|norm)[ \t]+([^\r\n]+)", re.M | re.I)
_DAE_INIT = re.compile(rb"<init_from>\s*([^<]+?)\s*</init_from>")
_USDA_ASSET = re.compile(rb"@([^@\r\n]+)@")


def _head(path: Path) -> bytes:
    try:
        with open(path, "rb") as fh:
            return fh.read(SCAN_BYTES)
    except OSError:
        return b""


def _names(raw: bytes) -> list[str]:
    """Candidate relative paths in one reference (as written, percent-decoded, its last word)."""
    text = raw.decode("utf-8", "replace").strip().strip('"').replace("\\", "/")
    if not text or text.lower().startswith("data:") or re.match(r"^[A-Za-z][A-Za-z0-9+.\-]+:", text):
        return []  # data URIs and anything with a scheme name no file here
    words = text.split()
    return list(dict.fromkeys([text, unquote(text), *(words[-1:] if len(words) > 1 else [])]))


def _unescape(m: bytes) -> bytes:
    """A JSON string's escapes (``\\/``, ``\\u00e9``) resolved; as written if they do not parse."""
    if b"\\" not in m:
        return m
    try:
        return json.loads(b'"' + m + b'"').encode()
    except ValueError:
        return m


def _references(model: Path, fmt: str) -> list[tuple[Path, list[bytes]]]:
    """``(folder the names are relative to, raw names)`` a model file refers to (see module doc)."""
    data = _head(model)
    if fmt == "gltf":
        raw = [_unescape(m) for m in _GLTF_URI.findall(data)]
    elif fmt == "obj":
        raw = _OBJ_MTLLIB.findall(data)
    elif fmt == "dae":
        raw = _DAE_INIT.findall(data)
    elif fmt == "usda":
        raw = _USDA_ASSET.findall(data)
    else:
        raw = []
    return [(model.parent, raw)]


def _companions(found: list[Path]) -> dict[Path, set[Path]]:
    """Non-model files of ``found`` that a model refers to -> the models (MTL textures count for the OBJ)."""
    listed = {os.path.normpath(p): p for p in found}
    others = {p for p in found if p.suffix.lower() not in FORMATS}
    out: dict[Path, set[Path]] = {}
    if not others:
        return out
    folders = {q for p in others for q in (p.parent, *p.parents)}
    for model in found:
        fmt = format_of(model)
        if fmt not in ("gltf", "obj", "dae", "usda") or model.parent not in folders:
            continue
        todo, seen = _references(model, fmt), set()
        while todo:
            base, raws = todo.pop()
            for raw in raws:
                for name in _names(raw):
                    hit = listed.get(os.path.normpath(base / name))
                    if hit is None or hit in seen or hit not in others:
                        continue
                    seen.add(hit)
                    out.setdefault(hit, set()).add(model)
                    if hit.suffix.lower() == ".mtl":  # an OBJ's material library: its texture maps too
                        todo.append((hit.parent, _MTL_MAP.findall(_head(hit))))
                    break
    return out


def walk_files(root: str | Path) -> list[Path]:
    """Every file below ``root``, symlinked folders followed (each real folder once: a link back to
    an ancestor does not loop), sorted by path."""
    seen: set[str] = set()
    out = []
    for d, dirs, files in os.walk(root, followlinks=True):
        real = os.path.realpath(d)
        if real in seen:
            dirs[:] = []
            continue
        seen.add(real)
        dirs.sort()  # which of two links to one folder is kept must not depend on the file system's order
        out.extend(Path(d) / f for f in files)
    return sorted(out)


def from_folder(root: Path, manifest: Path | None = None) -> list[SourceRecord]:
    """Every file below ``root``, one record each (see the module docstring for companions)."""
    known = _manifest(manifest)
    out = []
    found = walk_files(root)
    companions = _companions(found)
    for p in found:
        meta = known.get(p.resolve(), {})
        fmt = format_of(p) or p.suffix.lower().lstrip(".")
        extra = "{}"
        if p in companions:
            extra = json.dumps({"companion_of": sorted(m.relative_to(root).as_posix() for m in companions[p])})
        out.append(SourceRecord(
            object_id=p.relative_to(root).as_posix(), source="folder", path=str(p),
            format=fmt, license=meta.get("license", ""),
            sha256_expected=meta.get("sha256", ""), extra=extra))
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
