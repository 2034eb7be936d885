"""Run the curation stages over deterministic shards: resumable, parallel, accounted.

Objects are sorted by id and cut into shards of ``run.shard_size``; shard ``i``
flows through every stage as ``<stage>/part-i``.  A part is redone when its
marker is missing or names another fingerprint (stage name and version, its
config, and the fingerprints of the input parts it read), so a rerun does only
what an interruption or a change left undone.
"""
from __future__ import annotations

import collections
import os
import shutil
import time
from pathlib import Path


from .. import __version__
from ..config import fingerprint
from ..sources import SourceRecord, discover
from ..store import StoreError, part_name, read_json, read_part, rows_to_table, write_json, write_table
from .base import OK, TIMING_SCHEMA, Stage
from .filter import Filter
from .ingest import SOURCE_SCHEMA, Ingest
from .score import Score
from .select import Select
from .split import Split
from .unwrap import Unwrap

STAGES: tuple[Stage, ...] = (Ingest(), Split(), Filter(), Unwrap(), Score(), Select())
BY_NAME = {s.name: s for s in STAGES}
#: config sections each stage reads (they enter its fingerprint)
CONFIG_OF = {"ingest": ("ingest",), "split": ("ingest", "split"), "filter": ("filter",),
             "unwrap": ("unwrap",), "score": ("score",), "select": ("select",)}


def _marker(out: Path, stage: str, shard: int) -> dict | None:
    m = read_json(out / stage / "_markers" / f"{part_name(shard)}.json")
    if m and not (out / stage / f"{part_name(shard)}.parquet").is_file():
        return None
    return m


def shard_stats(stage: Stage, rows: list[dict]) -> dict:
    status = collections.Counter(r["status"] for r in rows)
    reasons = collections.Counter(r["reason"] for r in rows if r["status"] != OK)
    objects_ok = {r["object_id"] for r in rows if r["status"] == OK}
    return {"rows": len(rows), "status": dict(status), "reasons": dict(reasons),
            "objects": len({r["object_id"] for r in rows}), "objects_ok": len(objects_ok)}


def run_shard(out: str, stage_name: str, shard: int, cfg: dict, fp: str) -> dict:
    """Process one shard of one stage (in a worker process) and write its part and marker."""
    out = Path(out)
    stage = BY_NAME[stage_name]
    inputs = {name: read_part(out / name, shard).to_pandas() for name in stage.inputs}
    t0 = time.perf_counter()
    res = stage.process(inputs, cfg)
    seconds = time.perf_counter() - t0
    folder = out / stage.name
    write_table(folder / f"{part_name(shard)}.parquet", rows_to_table(res.rows, stage.schema), stage.schema)
    timing = {}
    if res.timings:
        write_table(folder / "_timings" / f"{part_name(shard)}.parquet", rows_to_table(res.timings, TIMING_SCHEMA), TIMING_SCHEMA)
        timing = {"row_seconds": sum(t["seconds"] for t in res.timings),
                  "call_seconds": sum(t["call_seconds"] or 0.0 for t in res.timings)}
    for name, (schema, rows) in res.extra.items():
        write_table(out / name / f"{part_name(shard)}.parquet", rows_to_table(rows, schema), schema)
    stats = {**shard_stats(stage, res.rows), "seconds": seconds, **timing, "pid": os.getpid()}
    write_json(folder / "_markers" / f"{part_name(shard)}.json", {"fingerprint": fp, "shard": shard, "stats": stats})
    return stats


def merge_stats(parts: list[dict]) -> dict:
    total: dict = {"rows": 0, "objects": 0, "objects_ok": 0, "status": collections.Counter(),
                   "reasons": collections.Counter(), "seconds": 0.0, "row_seconds": 0.0, "call_seconds": 0.0}
    for p in parts:
        for k in ("rows", "objects", "objects_ok"):
            total[k] += p.get(k, 0)
        for k in ("seconds", "row_seconds", "call_seconds"):
            total[k] += p.get(k, 0.0)
        total["status"].update(p.get("status", {}))
        total["reasons"].update(p.get("reasons", {}))
    total["status"] = dict(sorted(total["status"].items()))
    total["reasons"] = dict(sorted(total["reasons"].items()))
    return total


def _write_sources(out: Path, records: list[SourceRecord], shard_size: int) -> int:
    shards = [records[i:i + shard_size] for i in range(0, len(records), shard_size)]
    for i, recs in enumerate(shards):
        stamp = []
        for r in recs:
            try:
                st = os.stat(r.path) if r.path else None
                stamp.append([st.st_size, st.st_mtime_ns] if st else None)
            except OSError:
                stamp.append(None)
        fp = fingerprint("sources", [r.as_row() for r in recs], stamp)
        m = _marker(out, "sources", i)
        if m and m.get("fingerprint") == fp:
            continue
        folder = out / "sources"
        write_table(folder / f"{part_name(i)}.parquet", rows_to_table([r.as_row() for r in recs], SOURCE_SCHEMA),
                    SOURCE_SCHEMA)
        write_json(folder / "_markers" / f"{part_name(i)}.json",
                   {"fingerprint": fp, "shard": i, "stats": {"rows": len(recs)}})
    return len(shards)


def _drop_stale(folder: Path, n_shards: int) -> None:
    """Remove parts beyond the current plan and temp files left by a crash."""
    for sub in (folder, folder / "_markers", folder / "_timings"):
        if not sub.is_dir():
            continue
        for p in sub.iterdir():
            if p.name.endswith(".tmp"):
                p.unlink(missing_ok=True)
                continue
            stem = p.name.split(".")[0]
            if stem.startswith("part-") and int(stem.split("-")[1]) >= n_shards:
                p.unlink(missing_ok=True)


def _parallel(jobs: int):
    from joblib import Parallel
    return Parallel(n_jobs=jobs, backend="loky", return_as="generator_unordered")


def curate(source: str | Path, out: str | Path, cfg: dict, *, jobs: int = 1, force: bool = False,
           kind: str = "auto", manifest: str | Path | None = None, root: str | Path | None = None,
           progress: bool = True, log=print) -> dict:
    """Run every stage; returns ``{stage: merged stats}`` and writes ``<stage>/_stats.json``."""
    from joblib import delayed
    from tqdm import tqdm

    out = Path(out)
    if force:
        for name in ("sources", *BY_NAME, "dataset"):
            shutil.rmtree(out / name, ignore_errors=True)
    out.mkdir(parents=True, exist_ok=True)
    if not os.access(out, os.W_OK):
        raise StoreError(f"output folder {out} is not writable: choose another --out")
    records = discover(source, kind, manifest=manifest, root=root)
    n_shards = _write_sources(out, records, cfg["run"]["shard_size"])
    for name in ("sources", *BY_NAME, "dataset"):
        _drop_stale(out / name, n_shards)
    summary = {}
    for stage in STAGES:
        t0 = time.perf_counter()
        expected = {}
        for i in range(n_shards):
            ins = [(_marker(out, n, i) or {}).get("fingerprint", "") for n in stage.inputs]
            expected[i] = fingerprint(stage.name, stage.version, [cfg[k] for k in CONFIG_OF[stage.name]], ins)
        todo = [i for i in range(n_shards) if (_marker(out, stage.name, i) or {}).get("fingerprint") != expected[i]]
        bar = tqdm(total=n_shards, initial=n_shards - len(todo), desc=f"{stage.name:>7}", unit="shard",
                   disable=not progress, leave=True)
        if todo:
            tasks = (delayed(run_shard)(str(out), stage.name, i, cfg, expected[i]) for i in todo)
            runner = _parallel(jobs) if jobs != 1 else None
            for _ in (runner(tasks) if runner else (f(*a, **k) for f, a, k in tasks)):
                bar.update(1)
        bar.close()
        parts = [(_marker(out, stage.name, i) or {}).get("stats", {}) for i in range(n_shards)]
        merged = merge_stats(parts)
        merged["wall_seconds_this_run"] = time.perf_counter() - t0
        merged["shards"], merged["shards_run"] = n_shards, len(todo)
        write_json(out / stage.name / "_stats.json", merged)
        summary[stage.name] = merged
    write_json(out / "run.json", {"artuv_bench": __version__, "source": str(source), "kind": kind,
                                  "objects": len(records), "shards": n_shards, "jobs": jobs, "config": cfg})
    return summary
