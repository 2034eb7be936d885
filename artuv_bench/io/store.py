"""Parquet parts with declared schemas, atomic writes and completion markers.

A stage folder holds ``part-NNNNN.parquet`` (rows), optionally
``_timings/part-NNNNN.parquet`` (wall times, kept apart so tables stay
deterministic), ``_markers/part-NNNNN.json`` (the marker: fingerprint, row count,
stats) and ``_stats.json``.  Names starting with ``_`` are ignored by pyarrow and
pandas, so ``pandas.read_parquet("<out>/<stage>")`` reads just the rows.  A part
counts as complete only when its marker exists and names the same fingerprint;
the marker is written last, after the Parquet file has been renamed into place,
and records the size and sha256 of every file the shard wrote (:func:`check_files`),
so a part damaged after it was completed is found before anything reads it.

Write failures become :class:`StoreError` with one line that says what to do (disk
full, read-only or permission-denied folder); the file being replaced is untouched,
because the new bytes go to a temp file beside it that is renamed only when complete.
"""
from __future__ import annotations

import errno
import hashlib
import json
import os
import tempfile
from contextlib import contextmanager
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq


class StoreError(RuntimeError):
    """A storage problem with a message that says what to do."""


def part_name(shard: int) -> str:
    return f"part-{shard:05d}"


def describe_os_error(exc: OSError, path: Path | str) -> str:
    """One line for a failed write of ``path``: what happened and what to do."""
    path = Path(path)
    what = exc.strerror or str(exc)
    code = exc.errno
    if code in (errno.ENOSPC, errno.EDQUOT):
        return (f"no space left on the device holding {path.parent} ({what}) while writing {path.name}: free some "
                "space (or choose another --out) and rerun the same command; completed parts are kept, "
                "unfinished ones are redone")
    if code in (errno.EROFS, errno.EACCES, errno.EPERM):
        where = Path(exc.filename).parent if exc.filename else path.parent
        return (f"cannot write to {where} ({what}): make it writable or choose another --out; "
                "nothing already written was changed")
    return f"could not write {path} ({what}); nothing already written was changed"


def _file_stamp(data: bytes) -> dict:
    return {"bytes": len(data), "sha256": hashlib.sha256(data).hexdigest()}


@contextmanager
def atomic_file(path: str | Path):
    """The package's one atomic file write: ``with atomic_file(path) as fh: fh.write(...)``.

    ``fh`` is a binary file on a temp file beside ``path`` (``.<name>.XXXX.tmp``); on a clean exit
    it is flushed, fsynced and renamed onto ``path``, so a reader (or a crash) sees the old file or
    the new one, never half of one.  On an exception the temp file is removed, ``path`` is
    untouched and the exception propagates (an ``OSError`` as it came: callers word it).
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with open(fd, "wb") as fh:
            yield fh
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def atomic_write(path: Path, data: bytes) -> dict:
    """Write ``data`` to ``path`` with :func:`atomic_file`; returns its stamp.  A failed write is a
    :class:`StoreError` that says what to do."""
    try:
        with atomic_file(path) as fh:
            fh.write(data)
    except OSError as exc:
        raise StoreError(describe_os_error(exc, path)) from exc
    return _file_stamp(data)


_atomic_write = atomic_write


def write_table(path: Path, table: pa.Table, schema: pa.Schema) -> dict:
    """Write ``table`` cast to ``schema`` atomically (temp file, fsync, rename); returns its size and sha256."""
    try:
        table = table.select(schema.names).cast(schema)
    except (KeyError, pa.ArrowInvalid, pa.ArrowTypeError) as exc:
        raise StoreError(f"{path.name}: rows do not match the declared schema: {exc}") from exc
    buf = pa.BufferOutputStream()
    pq.write_table(table, buf, compression="zstd")
    return _atomic_write(path, buf.getvalue().to_pybytes())


def sha256_file(path: str | Path, chunk: int = 1 << 22) -> str:
    """The sha256 of a file's bytes, read in chunks (the one file hash of the package)."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        while block := fh.read(chunk):
            h.update(block)
    return h.hexdigest()


def check_files(folder: Path, stamps: dict) -> tuple[list[str], list[str]]:
    """Compare the files named in a marker (relative to ``folder``) with their recorded size and sha256.

    Returns ``(missing, damaged)``: paths that are gone, and paths whose size or hash differ.
    """
    missing, damaged = [], []
    for rel, stamp in sorted(stamps.items()):
        path = folder / rel
        try:
            if path.stat().st_size != stamp["bytes"]:
                damaged.append(str(path))
                continue
            digest = sha256_file(path)
        except FileNotFoundError:
            missing.append(str(path))
            continue
        except OSError as exc:  # unreadable is not damaged: deleting it would be the wrong advice
            raise StoreError(f"cannot read {path} ({exc.strerror or exc}): make it readable and rerun") from exc
        if digest != stamp["sha256"]:
            damaged.append(str(path))
    return missing, damaged


def write_json(path: Path, data: dict) -> dict:
    return _atomic_write(path, json.dumps(data, indent=1, sort_keys=True, default=str).encode("utf-8"))


def read_json(path: Path) -> dict | None:
    try:
        with open(path, encoding="utf-8") as fh:
            return json.load(fh)
    except FileNotFoundError:
        return None
    except (json.JSONDecodeError, UnicodeDecodeError):
        return None  # a damaged marker means "not complete": the part is redone


def rows_to_table(rows: list[dict], schema: pa.Schema) -> pa.Table:
    return pa.Table.from_pylist(rows, schema=schema)


def read_part(folder: Path, shard: int, schema: pa.Schema | None = None) -> pa.Table:
    path = folder / f"{part_name(shard)}.parquet"
    try:
        table = pq.read_table(path)
    except FileNotFoundError:
        raise StoreError(f"{path} is missing although its marker exists; rerun with --force") from None
    except Exception as exc:
        raise StoreError(f"{path} is unreadable ({exc}); delete it (or rerun with --force)") from exc
    return table.cast(schema) if schema is not None else table


def read_stage(folder: Path, schema: pa.Schema | None = None):
    """All parts of a stage, in shard order, as one pandas DataFrame."""
    parts = sorted(folder.glob("part-*.parquet"))
    if not parts:
        return pa.table({}).to_pandas() if schema is None else schema.empty_table().to_pandas()
    return pa.concat_tables([pq.read_table(p) for p in parts]).to_pandas()
