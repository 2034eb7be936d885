"""Fetch the benchmark's public meshes from their pinned sources (the library behind ``artuv-bench download``).

The package ships only metadata: ``artuv_bench/data/manifest.csv`` (a copy of the data root's
``MANIFEST.csv``) and, for each folder with a manifest of its own (:data:`FOLDERS`: ``artist/realistic/``),
a copy of that folder's ``MANIFEST.csv`` (``artuv_bench/data/realistic_manifest.csv``). Every row names a
GitHub repository, a path in it and a 40-hex commit, so each file is fetched from
``{base}/{source_repo}/{commit}/{source_path}`` (``base`` defaults to ``https://raw.githubusercontent.com``;
every path segment percent-encoded), checked against the manifest's sha256 and written to
``{out}/{file}``. The result is a data root like ``../shared/data``: the same layout, a ``MANIFEST.csv``
listing the top-level files that are present and verified, and a short ``README.md``; a folder of
:data:`FOLDERS` gets its own ``MANIFEST.csv`` (its rows that are present and verified, in its shipped
manifest's columns and line ends) and ``README.md``, and the top-level ``MANIFEST.csv`` does not list it.

Writes are atomic (a download streams into ``<name>.part``, fsynced, renamed once its sha256 is checked; the
root files go through :func:`artuv_bench.io.store.atomic_file`), files already present with the right sha256 are
skipped (so an interrupted run resumes), transient errors are retried with exponential backoff, and one
failing file never stops the others: every failure is reported with its reason in the summary.

Standard library only (``urllib.request``); ``tqdm`` draws the progress bar.
"""
from __future__ import annotations

import csv
import hashlib
import http.client
import io
import os
import re
import socket
import sys
import threading
import time
import urllib.error
import urllib.parse
import urllib.request
from collections import Counter
from collections.abc import Iterable, Mapping
from concurrent.futures import ThreadPoolExecutor, as_completed
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path, PurePosixPath
from typing import Any

from .. import __version__
from .store import atomic_file, sha256_file  # noqa: F401  (the package's one atomic write and file hash)

DEFAULT_BASE_URL = "https://raw.githubusercontent.com"
BASE_URL_ENV = "ARTUV_BENCH_DOWNLOAD_BASE"
DATA_ENV = "ARTUV_BENCH_DATA"

#: Named sets: ``file`` prefixes (``None``: every row).
SETS: dict[str, tuple[str, ...] | None] = {
    "fam": ("fam/",),
    "base-meshes": ("artist/base-meshes/",),
    "misc": ("artist/misc/",),
    "realistic": ("artist/realistic/",),
    "all": None,
}


@dataclass(frozen=True)
class Folder:
    """A folder of the data root with a ``MANIFEST.csv`` of its own (the top-level one does not list it)."""
    prefix: str          # ``file`` prefix of its rows, e.g. ``artist/realistic/``
    shipped: str         # its manifest's copy in ``artuv_bench/data``
    lineterminator: str  # that manifest's line ends (kept: a complete download writes it byte for byte)
    set_name: str        # the set of :data:`SETS` that fetches it
    title: str           # heading of the README.md written there
    about: str           # what its README says about loading the files


FOLDERS: tuple[Folder, ...] = (
    Folder("artist/realistic/", "realistic_manifest.csv", "\r\n", "realistic",
           "artist/realistic — realistic textured models with artist-made UVs",
           "Image textures are not part of the manifest: materials still name their images, and the models "
           "load with\ngeometry and UVs but without images. COLLADA (`.dae`) files need pycollada to load with "
           "trimesh; a\nDraco-compressed glTF needs DracoPy. The manifest's `notes` column flags these and UV "
           "layouts that tile or\noverlap."),
)

#: One line per set for ``artuv-bench download --help``.
SET_HELP = {
    "fam": "fam/: the 15 FAM benchmark meshes (OBJ/PLY, geometry only)",
    "base-meshes": "artist/base-meshes/: CC0 GLB objects with hand-made UVs",
    "misc": "artist/misc/: well-known textured models in other formats and layouts",
    "realistic": "artist/realistic/: realistic models (COLLADA, OBJ, glTF) with their .bin/.mtl\n"
                 "               companions; its own MANIFEST.csv and README.md",
    "all": "every set above",
}

REQUIRED_COLUMNS = ("file", "source_repo", "source_path", "commit", "sha256")
SOURCE_COLUMNS = ("source_repo", "source_path", "commit")
README_MARKER = "<!-- written by artuv-bench download -->"

_SHA256 = re.compile(r"^[0-9a-f]{64}$")
_CHUNK = 1 << 20
#: HTTP statuses worth retrying (everything else, 404 included, is final).
_RETRY_STATUS = {408, 425, 429, 500, 502, 503, 504}
#: What raw.githubusercontent.com serves for a file kept in Git LFS (the pointer, not the file).
_LFS_POINTER = b"version https://git-lfs.github.com/spec/"

Row = dict[str, str]


# --------------------------------------------------------------------------------------------- manifest


def shipped_manifest():
    """The top-level manifest shipped as package data (an ``importlib.resources`` Traversable)."""
    return resources.files("artuv_bench.data") / "manifest.csv"


def shipped_manifests() -> list:
    """Every shipped manifest: the top-level one, then one per folder of :data:`FOLDERS`."""
    return [shipped_manifest(), *(resources.files("artuv_bench.data") / f.shipped for f in FOLDERS)]


def folder_of(file: str) -> Folder | None:
    """The folder of :data:`FOLDERS` whose own manifest lists ``file`` (``None``: the top-level one)."""
    return next((f for f in FOLDERS if file.startswith(f.prefix)), None)


def _cell(v: Any) -> str:
    if v is None:
        return ""
    if isinstance(v, float):
        if v != v:  # NaN (pandas' empty cell)
            return ""
        if v.is_integer():
            return str(int(v))
    return str(v).strip() if isinstance(v, str) else str(v)


def _read_csv_text(text: str) -> list[Row]:
    return [{k: _cell(v) for k, v in r.items()} for r in csv.DictReader(io.StringIO(text, newline=""))]


def load_manifest(manifest: Any = None) -> list[Row]:
    """Manifest rows as ``list[dict[str, str]]`` (empty cells are ``""``).

    ``manifest`` may be ``None`` (every shipped manifest, top-level rows first), a path to a CSV, a
    pandas DataFrame or an iterable of mappings (e.g. ``csv.DictReader`` rows). Raises ``ValueError``
    when a required column is missing.
    """
    if manifest is None:
        rows = []
        for m in shipped_manifests():
            part = _read_csv_text(m.read_text(encoding="utf-8"))
            missing = [c for c in REQUIRED_COLUMNS if part and c not in part[0]]
            if missing:
                raise ValueError(f"shipped {m.name} lacks column(s) {', '.join(missing)}")
            rows += part
    elif isinstance(manifest, (str, os.PathLike)):
        rows = _read_csv_text(Path(manifest).read_text(encoding="utf-8"))
    elif hasattr(manifest, "to_dict") and hasattr(manifest, "columns"):  # pandas DataFrame
        rows = [{str(k): _cell(v) for k, v in r.items()} for r in manifest.to_dict("records")]
    elif isinstance(manifest, Iterable):
        rows = []
        for r in manifest:
            if not isinstance(r, Mapping):
                raise ValueError(f"manifest rows must be mappings, got {type(r).__name__}")
            rows.append({str(k): _cell(v) for k, v in r.items()})
    else:
        raise ValueError(f"cannot read a manifest from {type(manifest).__name__}")
    if rows:
        missing = [c for c in REQUIRED_COLUMNS if c not in rows[0]]
        if missing:
            raise ValueError(f"manifest lacks column(s) {', '.join(missing)}")
    return rows


def select(rows: list[Row], which: str | Iterable[str] = "all") -> list[Row]:
    """Rows of the named set(s) (``fam``, ``base-meshes``, ``misc``, ``realistic``, ``all``), manifest order
    kept."""
    names = [which] if isinstance(which, str) else list(which)
    unknown = [n for n in names if n not in SETS]
    if unknown or not names:
        raise ValueError(f"unknown set {', '.join(unknown) or '(none)'}; choose from {', '.join(SETS)}")
    if any(SETS[n] is None for n in names):
        return list(rows)
    prefixes = tuple(p for n in names for p in SETS[n])  # type: ignore[union-attr]
    return [r for r in rows if r.get("file", "").startswith(prefixes)]


def missing_source(row: Mapping[str, str]) -> str:
    """Why ``row`` cannot be fetched (``""`` when it can)."""
    empty = [c for c in SOURCE_COLUMNS if not row.get(c, "").strip()]
    if empty:
        return f"no source in the manifest ({', '.join(empty)} empty)"
    if len([s for s in row["source_repo"].split("/") if s]) != 2:
        return f"source_repo {row['source_repo']!r} is not owner/name"
    return ""


def resolve_base_url(base_url: str | None = None) -> str:
    """``base_url``, else ``$ARTUV_BENCH_DOWNLOAD_BASE``, else raw.githubusercontent.com (no trailing /)."""
    base = base_url or os.environ.get(BASE_URL_ENV, "") or DEFAULT_BASE_URL
    scheme = urllib.parse.urlsplit(base).scheme
    if scheme not in ("http", "https", "file"):
        raise ValueError(f"base URL {base!r} must be http(s):// or file://")
    return base.rstrip("/")


def file_url(row: Mapping[str, str], base_url: str | None = None) -> str:
    """``{base}/{owner}/{repo}/{commit}/{source_path}`` with every path segment percent-encoded."""
    why = missing_source(row)
    if why:
        raise ValueError(f"{row.get('file', '?')}: {why}")
    segments = [*row["source_repo"].split("/"), row["commit"].strip(), *row["source_path"].split("/")]
    path = "/".join(urllib.parse.quote(s, safe="") for s in segments if s)
    return f"{resolve_base_url(base_url)}/{path}"


def default_out() -> Path:
    """``$ARTUV_BENCH_DATA`` if set, else ``./data``."""
    return Path(os.environ.get(DATA_ENV) or "data")


def _safe_relpath(file: str) -> PurePosixPath | None:
    p = PurePosixPath(file)
    if not file or "\\" in file or p.is_absolute() or any(part in ("", ".", "..") for part in file.split("/")):
        return None
    return p


# --------------------------------------------------------------------------------------------- results


@dataclass
class FileResult:
    file: str
    status: str  # "downloaded" | "skipped" | "failed"
    url: str = ""
    reason: str = ""
    bytes: int = 0
    attempts: int = 0


@dataclass
class DownloadSummary:
    out: Path
    base_url: str
    sets: list[str]
    results: list[FileResult] = field(default_factory=list)
    seconds: float = 0.0

    def _with(self, status: str) -> list[FileResult]:
        return [r for r in self.results if r.status == status]

    @property
    def downloaded(self) -> list[FileResult]:
        return self._with("downloaded")

    @property
    def skipped(self) -> list[FileResult]:
        return self._with("skipped")

    @property
    def failed(self) -> list[FileResult]:
        return self._with("failed")

    @property
    def ok(self) -> bool:
        return not self.failed

    def format(self) -> str:
        mb = sum(r.bytes for r in self.downloaded) / 1e6
        lines = [f"download {'+'.join(self.sets)} -> {self.out}  (from {self.base_url}, {self.seconds:.1f} s)",
                 f"  downloaded: {len(self.downloaded)} ({mb:.1f} MB)",
                 f"  skipped (already present, sha256 ok): {len(self.skipped)}",
                 f"  failed: {len(self.failed)}"]
        for r in self.failed:
            lines.append(f"    {r.file}: {r.reason}" + (f"  [{r.url}]" if r.url else ""))
        return "\n".join(lines)


class _Permanent(Exception):
    """A failure that retrying will not fix."""


# --------------------------------------------------------------------------------------------- fetching


def _fetch(url: str, part: Path, expected_bytes: int | None, timeout: float, on_bytes) -> tuple[str, int]:
    """Stream ``url`` into ``part``; return (sha256, size). Raises ``_Permanent`` or transient errors."""
    req = urllib.request.Request(url, headers={"User-Agent": f"artuv-bench/{__version__}"})
    h = hashlib.sha256()
    size = 0
    try:
        with urllib.request.urlopen(req, timeout=timeout) as resp, open(part, "wb") as fh:
            while True:
                chunk = resp.read(_CHUNK)
                if not chunk:
                    break
                size += len(chunk)
                if expected_bytes is not None and size > expected_bytes:
                    raise _Permanent(f"server sent more than the manifest's {expected_bytes} bytes")
                h.update(chunk)
                fh.write(chunk)
                on_bytes(len(chunk))
            fh.flush()
            os.fsync(fh.fileno())  # on disk before _download_one renames it into place (once verified)
    except urllib.error.HTTPError as exc:
        if exc.code in _RETRY_STATUS:
            raise
        raise _Permanent(f"HTTP {exc.code} {exc.reason}") from None
    except urllib.error.URLError as exc:
        if isinstance(exc.reason, FileNotFoundError):  # file:// mirror without the file
            raise _Permanent(f"not found: {exc.reason}") from None
        raise
    return h.hexdigest(), size


def _transient_reason(exc: BaseException) -> str:
    if isinstance(exc, urllib.error.HTTPError):
        return f"HTTP {exc.code} {exc.reason}"
    if isinstance(exc, (TimeoutError, socket.timeout)) or (
            isinstance(exc, urllib.error.URLError) and isinstance(exc.reason, (TimeoutError, socket.timeout))):
        return "timed out"
    if isinstance(exc, urllib.error.URLError):
        return f"network error: {exc.reason}"
    return f"{type(exc).__name__}: {exc}"


def _unlink(p: Path) -> None:
    try:
        p.unlink()
    except FileNotFoundError:
        pass


def _is_lfs_pointer(path: Path) -> bool:
    try:
        with open(path, "rb") as fh:
            return fh.read(len(_LFS_POINTER)) == _LFS_POINTER
    except OSError:
        return False


def _download_one(row: Row, out: Path, base_url: str, retries: int, backoff: float, timeout: float,
                  on_bytes) -> FileResult:
    file = row["file"]
    rel = _safe_relpath(file)
    if rel is None:
        return FileResult(file, "failed", reason="unsafe path in the manifest (absolute or with ..)")
    want = row.get("sha256", "").strip().lower()
    if not _SHA256.match(want):
        return FileResult(file, "failed", reason="manifest has no valid sha256 (refusing an unverified file)")
    expected = int(row["bytes"]) if row.get("bytes", "").strip().isdigit() else None
    dest = out.joinpath(*rel.parts)
    if dest.is_file() and (expected is None or dest.stat().st_size == expected) and sha256_file(dest) == want:
        on_bytes(expected or 0)
        return FileResult(file, "skipped", bytes=dest.stat().st_size)
    why = missing_source(row)
    if why:
        return FileResult(file, "failed", reason=why)
    url = file_url(row, base_url)
    part = dest.with_name(dest.name + ".part")
    try:
        dest.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        return FileResult(file, "failed", url, f"cannot create {dest.parent}: {exc}")
    reason = ""
    for attempt in range(1, retries + 2):
        got = 0

        def count(n: int) -> None:
            nonlocal got
            got += n
            on_bytes(n)

        try:
            digest, size = _fetch(url, part, expected, timeout, count)
        except _Permanent as exc:
            _unlink(part)
            on_bytes(-got)
            return FileResult(file, "failed", url, str(exc), attempts=attempt)
        except (urllib.error.URLError, http.client.HTTPException, ConnectionError, TimeoutError,
                socket.timeout) as exc:
            _unlink(part)
            on_bytes(-got)
            reason = _transient_reason(exc)
            if attempt <= retries and backoff > 0:
                time.sleep(backoff * 2 ** (attempt - 1))
            continue
        except OSError as exc:  # local disk trouble: not worth retrying
            _unlink(part)
            on_bytes(-got)
            return FileResult(file, "failed", url, f"cannot write {part}: {exc}", attempts=attempt)
        if digest != want:
            lfs = size < 1024 and _is_lfs_pointer(part)
            _unlink(part)
            if lfs:
                return FileResult(file, "failed", url, "the server sent a Git LFS pointer, not the file (the "
                                  "source repository keeps it in Git LFS; fetch it from an LFS-aware mirror "
                                  "with --base-url)", bytes=size, attempts=attempt)
            if expected is not None and size < expected and attempt <= retries:  # cut short: try again
                reason = f"truncated ({size} of {expected} bytes)"
                on_bytes(-got)
                if backoff > 0:
                    time.sleep(backoff * 2 ** (attempt - 1))
                continue
            size_note = f", {size} bytes vs {expected} expected" if expected is not None and size != expected else ""
            return FileResult(file, "failed", url, f"sha256 mismatch (got {digest[:12]}…, manifest "
                              f"{want[:12]}…{size_note})", bytes=size, attempts=attempt)
        os.replace(part, dest)
        return FileResult(file, "downloaded", url, bytes=size, attempts=attempt)
    return FileResult(file, "failed", url, f"{reason} (after {retries + 1} attempts)", attempts=retries + 1)


# --------------------------------------------------------------------------------------------- root files


def _write_atomic(path: Path, text: str) -> None:
    with atomic_file(path) as fh:
        fh.write(text.encode("utf-8"))


def manifest_text(rows: list[Row], lineterminator: str = "\n") -> str:
    """Rows as CSV text (the shipped manifests' dialect: minimal quoting; ``\\n`` line ends unless told)."""
    fields: list[str] = []
    for r in rows:
        fields += [k for k in r if k not in fields]
    buf = io.StringIO(newline="")
    w = csv.DictWriter(buf, fieldnames=fields or list(REQUIRED_COLUMNS), lineterminator=lineterminator,
                       restval="")
    w.writeheader()
    w.writerows(rows)
    return buf.getvalue()


def _present_rows(rows: list[Row], out: Path, verified: set[str]) -> list[Row]:
    """Manifest rows whose file is in ``out`` with the right sha256 (``verified`` ones are known good)."""
    keep = []
    for r in rows:
        rel = _safe_relpath(r.get("file", ""))
        if rel is None:
            continue
        if r["file"] in verified:
            keep.append(r)
            continue
        p = out.joinpath(*rel.parts)
        want = r.get("sha256", "").strip().lower()
        if p.is_file() and _SHA256.match(want) and sha256_file(p) == want:
            keep.append(r)
    return keep


def _readme(summary: DownloadSummary, present: int, total: int) -> str:
    folders = ", ".join(f"`{f.prefix}`" for f in FOLDERS)
    return f"""{README_MARKER}
# artuv-bench data root

Written by `artuv-bench download` (artuv-bench {__version__}). Every file here was fetched unchanged
from the public repository, path and commit that `MANIFEST.csv` names for it, from
`{summary.base_url}/{{source_repo}}/{{commit}}/{{source_path}}`, and checked against the manifest's
sha256. Licenses are as the manifest's `license` column states; they are those of the source repositories
and the original model authors, not of artuv-bench.

`MANIFEST.csv` lists the {present} of the {total} known top-level files that are present and verified here.
Run `artuv-bench download all --out {summary.out}` to fetch the rest (files already present are skipped).
Point the project at this folder with `ARTUV_BENCH_DATA={summary.out}`.

Sets: `fam/` (the 15 FAM benchmark meshes), `artist/base-meshes/` (CC0 GLB objects with hand-made UVs),
`artist/misc/` (textured models in other formats and layouts; their image textures are not part of the
manifest, so OBJ/glTF files load with geometry and UVs but without images), `artist/realistic/`
(realistic textured models from robot simulators, engine demos and glTF samples, with their `.bin`
buffers and `.mtl` materials but without image textures).

{folders} keep a `MANIFEST.csv` and `README.md` of their own; the top-level `MANIFEST.csv` does not list
them.
"""


def _folder_readme(folder: Folder, summary: DownloadSummary, present: list[Row], total: list[Row]) -> str:
    meshes = [r for r in present if r.get("role") == "mesh"]
    companions = len(present) - len(meshes)
    size = sum(int(r["bytes"]) for r in present if r.get("bytes", "").isdigit())
    formats = Counter(PurePosixPath(r["file"]).suffix.lower().lstrip(".") for r in meshes)
    sources: dict[tuple[str, str], int] = Counter((r["source_repo"], r["commit"]) for r in present)
    table = "\n".join(f"| {repo} | `{commit}` | {n} |" for (repo, commit), n in
                      sorted(sources.items(), key=lambda kv: (-kv[1], kv[0])))
    cc_by = sum("CC-BY" in r.get("license", "") for r in meshes)
    fmt = ", ".join(f"{k} {n}" for k, n in formats.most_common()) or "none"
    return f"""{README_MARKER}
# {folder.title}

Written by `artuv-bench download` (artuv-bench {__version__}). Every file here was fetched unchanged from
the public repository, path and commit that this folder's `MANIFEST.csv` names for it, from
`{summary.base_url}/{{source_repo}}/{{commit}}/{{source_path}}`, and checked against its sha256.
`file` in that manifest is relative to the data root. The top-level `MANIFEST.csv` does not list this
folder.

`MANIFEST.csv` lists the {len(present)} of the {len(total)} known files that are present and verified here:
{len(meshes)} model files ({fmt}) and {companions} companion files (glTF `.bin` buffers and OBJ `.mtl`
materials, `role` `buffer` or `material`), {size:,} bytes. Run
`artuv-bench download {folder.set_name} --out {summary.out}` to fetch the rest (files already present are
skipped).

{folder.about}

Licences are as the `license` column states, with the file that states them; they are those of the source
repositories and the original authors, not of artuv-bench. {cc_by} of the model files here are CC-BY:
give the credit the `license` column carries wherever they are redistributed or shown.

| repository | commit | files |
|---|---|---|
{table}
"""


def _write_if_changed(path: Path, text: str) -> None:
    if not (path.is_file() and path.read_bytes() == text.encode("utf-8")):
        _write_atomic(path, text)


def _write_readme(path: Path, text: str) -> None:
    """Write ``README.md`` unless one not written by this command (no marker line) is there."""
    if not path.exists() or path.read_text(encoding="utf-8", errors="replace").startswith(README_MARKER):
        _write_if_changed(path, text)


def write_root_files(rows: list[Row], summary: DownloadSummary) -> list[Row]:
    """Write ``MANIFEST.csv`` (rows present and verified) and ``README.md`` at ``summary.out``.

    Rows of a folder of :data:`FOLDERS` go to that folder's own ``MANIFEST.csv`` (written with its
    shipped manifest's line ends, beside a ``README.md``) once any of its files is present, not to the
    top-level one. A ``README.md`` not written by this command (no marker line) is left alone. Returns
    every row present and verified, in manifest order.
    """
    out = summary.out
    out.mkdir(parents=True, exist_ok=True)
    verified = {r.file for r in summary.results if r.status in ("downloaded", "skipped")}
    present = _present_rows(rows, out, verified)
    for folder in FOLDERS:
        mine = [r for r in rows if folder_of(r.get("file", "")) is folder]
        here = [r for r in present if folder_of(r.get("file", "")) is folder]
        fdir = out.joinpath(*PurePosixPath(folder.prefix).parts)
        if not here and not (fdir / "MANIFEST.csv").is_file():
            continue  # nothing of this folder was ever fetched: leave no empty folder behind
        fdir.mkdir(parents=True, exist_ok=True)
        _write_if_changed(fdir / "MANIFEST.csv", manifest_text(here, folder.lineterminator))
        _write_readme(fdir / "README.md", _folder_readme(folder, summary, here, mine))
    top = [r for r in rows if folder_of(r.get("file", "")) is None]
    top_present = [r for r in present if folder_of(r.get("file", "")) is None]
    _write_if_changed(out / "MANIFEST.csv", manifest_text(top_present))
    _write_readme(out / "README.md", _readme(summary, len(top_present), len(top)))
    return present


# --------------------------------------------------------------------------------------------- entry points


def plan(which: str | Iterable[str] = "all", manifest: Any = None,
         base_url: str | None = None) -> list[tuple[Row, str, str]]:
    """``(row, url, problem)`` for every file of the set(s); ``url`` is ``""`` when ``problem`` says why."""
    base = resolve_base_url(base_url)
    out = []
    for r in select(load_manifest(manifest), which):
        why = missing_source(r)
        out.append((r, "" if why else file_url(r, base), why))
    return out


def download(which: str | Iterable[str] = "all", out: str | os.PathLike | None = None, *,
             manifest: Any = None, base_url: str | None = None, jobs: int = 4, retries: int = 3,
             backoff: float = 1.0, timeout: float = 60.0, progress: bool = True,
             root_files: bool = True) -> DownloadSummary:
    """Fetch the files of set(s) ``which`` into ``out`` and verify them; never raises for one file.

    ``manifest``: see :func:`load_manifest` (default: the shipped copy). ``base_url`` replaces
    ``https://raw.githubusercontent.com`` (default: ``$ARTUV_BENCH_DOWNLOAD_BASE``). ``retries`` extra
    attempts per file on transient errors (timeouts, connection errors, HTTP 408/429/5xx), waiting
    ``backoff * 2**k`` seconds between them; 404 and sha256 mismatches are final. ``timeout`` is the
    per-socket-operation timeout in seconds. ``root_files`` writes ``MANIFEST.csv`` and ``README.md``.
    """
    if jobs < 1:
        raise ValueError("jobs must be >= 1")
    if retries < 0 or backoff < 0 or timeout <= 0:
        raise ValueError("retries and backoff must be >= 0 and timeout > 0")
    names = [which] if isinstance(which, str) else list(which)
    base = resolve_base_url(base_url)
    out_path = Path(out) if out is not None else default_out()
    rows = load_manifest(manifest)
    chosen = select(rows, names)
    summary = DownloadSummary(out=out_path, base_url=base, sets=names)
    t0 = time.monotonic()

    # one task per distinct file; conflicting duplicate rows are failures, identical ones collapse
    by_file: dict[str, Row] = {}
    results: list[FileResult] = []
    conflicts: set[str] = set()
    for r in chosen:
        f = r.get("file", "")
        if f in by_file and by_file[f] != r:
            conflicts.add(f)
        by_file.setdefault(f, r)
    for f in sorted(conflicts):
        results.append(FileResult(f, "failed", reason="conflicting duplicate rows in the manifest"))
    tasks = [r for f, r in by_file.items() if f not in conflicts]

    total = sum(int(r["bytes"]) for r in tasks if r.get("bytes", "").strip().isdigit())
    bar = None
    if progress:
        from tqdm import tqdm
        bar = tqdm(total=total, unit="B", unit_scale=True, desc="download",
                   file=sys.stderr, dynamic_ncols=True)
    lock = threading.Lock()

    def on_bytes(n: int) -> None:
        if bar is not None and n:
            with lock:
                bar.update(n)

    out_path.mkdir(parents=True, exist_ok=True)
    try:
        with ThreadPoolExecutor(max_workers=jobs, thread_name_prefix="artuv-dl") as pool:
            futures = {pool.submit(_download_one, r, out_path, base, retries, backoff, timeout, on_bytes): r
                       for r in tasks}
            for fut in as_completed(futures):
                try:
                    res = fut.result()
                except Exception as exc:  # a bug or an unexpected error: report it, keep going
                    res = FileResult(futures[fut]["file"], "failed", reason=f"{type(exc).__name__}: {exc}")
                results.append(res)
                if bar is not None:
                    with lock:
                        if res.status == "failed":
                            bar.write(f"FAILED {res.file}: {res.reason}", file=sys.stderr)
                        bar.set_postfix_str(f"{res.status} {res.file}", refresh=False)
    finally:
        if bar is not None:
            bar.close()

    order = {f: i for i, f in enumerate(by_file)}
    summary.results = sorted(results, key=lambda r: order.get(r.file, -1))
    if root_files:
        write_root_files(rows, summary)
    summary.seconds = time.monotonic() - t0
    return summary
