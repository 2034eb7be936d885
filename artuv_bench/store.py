"""Parquet parts with declared schemas, atomic writes and completion markers.

A stage folder holds ``part-NNNNN.parquet`` (rows), optionally
``_timings/part-NNNNN.parquet`` (wall times, kept apart so tables stay
deterministic), ``_markers/part-NNNNN.json`` (the marker: fingerprint, row count,
stats) and ``_stats.json``.  Names starting with ``_`` are ignored by pyarrow and
pandas, so ``pandas.read_parquet("<out>/<stage>")`` reads just the rows.  A part
counts as complete only when its marker exists and names the same fingerprint;
the marker is written last, after the Parquet file has been renamed into place.
"""
from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq


class StoreError(RuntimeError):
    """A storage problem with a message that says what to do."""


def part_name(shard: int) -> str:
    return f"part-{shard:05d}"


def _atomic_write(path: Path, write) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    os.close(fd)
    try:
        write(tmp)
        with open(tmp, "rb+") as fh:
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def write_table(path: Path, table: pa.Table, schema: pa.Schema) -> None:
    """Write ``table`` cast to ``schema`` atomically (temp file, fsync, rename)."""
    try:
        table = table.select(schema.names).cast(schema)
    except (KeyError, pa.ArrowInvalid, pa.ArrowTypeError) as exc:
        raise StoreError(f"{path.name}: rows do not match the declared schema: {exc}") from exc
    _atomic_write(path, lambda tmp: pq.write_table(table, tmp, compression="zstd"))


def write_json(path: Path, data: dict) -> None:
    def w(tmp):
        with open(tmp, "w", encoding="utf-8") as fh:
            json.dump(data, fh, indent=1, sort_keys=True, default=str)
    _atomic_write(path, w)


def read_json(path: Path) -> dict | None:
    try:
        with open(path, encoding="utf-8") as fh:
            return json.load(fh)
    except FileNotFoundError:
        return None
    except json.JSONDecodeError:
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
