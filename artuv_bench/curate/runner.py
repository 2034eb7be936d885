"""Run the curation stages over deterministic shards: resumable, parallel, accounted.

Objects are sorted by id and cut into shards of ``run.shard_size``; shard ``i``
flows through every stage as ``<stage>/part-i``.  A part is redone when its
marker is missing or names another fingerprint (stage name and version, its
config, and the fingerprints of the input parts it read), so a rerun does only
what an interruption or a change left undone.

Shards are the unit of work on every execution engine (:mod:`..execution`: loky,
Dask, Ray).  A worker writes its shard's files atomically and the marker last, with
the size and sha256 of each file; the driver plans from markers only, never from the
order in which shards finish, so a lost worker's shard is simply redone.  Before any
work, every completed part is checked against its marker: a damaged part stops the
run with a message naming it (delete it and rerun to redo just that shard).

Stages named in the config's ``[stages] extra`` (:mod:`.plugins`) run after the built-in ones,
the same way, each with its own table.
"""
from __future__ import annotations

import collections
import functools
import os
import shutil
import socket
import tempfile
import time
from pathlib import Path


from .. import __version__
from ..config import fingerprint
from ..execution import check_engine, open_engine
from ..io.sources import SourceRecord, discover
from ..io.store import StoreError, check_files, describe_os_error, part_name, read_json, read_part, rows_to_table, write_json, write_table
from . import parsed
from .base import OK, TIMING_SCHEMA, Shard, Stage
from .filter import Filter
from .ingest import SOURCE_SCHEMA, Ingest
from .plugins import StageError, config_parts, pipeline, specs, stage_cfg
from .score import Score
from .select import Select
from .split import Split
from .unwrap import Unwrap
from .validate import Validate

STAGES: tuple[Stage, ...] = (Ingest(), Split(), Filter(), Unwrap(), Score(), Select(), Validate())
BY_NAME = {s.name: s for s in STAGES}
#: config sections each stage reads (they enter its fingerprint)
CONFIG_OF = {"ingest": ("ingest",), "split": ("ingest", "split"), "filter": ("filter",),
             "unwrap": ("unwrap",), "score": ("score",), "select": ("select",),
             "validate": ("score", "select")}
#: config keys that stay out of the fingerprint at this value (added after runs existed: those runs resume)
FINGERPRINT_NEUTRAL = {("unwrap", "batch"): False}


def _config_parts(cfg: dict, stage: str) -> list[dict]:
    """The config sections of ``stage`` as they enter its fingerprint."""
    parts = []
    for section in CONFIG_OF[stage]:
        part = dict(cfg[section])
        for (sec, key), neutral in FINGERPRINT_NEUTRAL.items():
            if sec == section and key in part and part[key] == neutral:
                del part[key]
        parts.append(part)
    return parts


def _marker(out: Path, stage: str, shard: int) -> dict | None:
    m = read_json(out / stage / "_markers" / f"{part_name(shard)}.json")
    if m and not (out / stage / f"{part_name(shard)}.parquet").is_file():
        return None
    return m


def _state(out: Path, stage: str, shard: int, fp: str) -> tuple[str, list[str]]:
    """``("done", [])``, ``("todo", [])`` or ``("damaged", paths)`` for one shard of one stage.

    Done: the marker names ``fp`` and every file it lists has its recorded size and sha256.
    A missing marker or file, another fingerprint, or a marker from before files were
    recorded means the shard is (re)done; a file that is there but differs is damage.
    """
    m = _marker(out, stage, shard)
    if not m or m.get("fingerprint") != fp or not isinstance(m.get("files"), dict):
        return "todo", []
    missing, damaged = check_files(out, m["files"])
    if damaged:
        return "damaged", damaged
    return ("todo", []) if missing else ("done", [])


def shard_stats(stage: Stage, rows: list[dict]) -> dict:
    status = collections.Counter(r["status"] for r in rows)
    reasons = collections.Counter(r["reason"] for r in rows if r["status"] != OK)
    objects_ok = {r["object_id"] for r in rows if r["status"] == OK}
    return {"rows": len(rows), "status": dict(status), "reasons": dict(reasons),
            "objects": len({r["object_id"] for r in rows}), "objects_ok": len(objects_ok)}


def run_shard(out: str, stage_name: str, shard: int, cfg: dict, fp: str, import_path: str | None = None) -> dict:
    """Process one shard of one stage (in a worker process) and write its part and marker.

    Every file is written atomically; the marker, written last, lists each file's size and
    sha256.  A worker killed half-way leaves at most temp files: the shard is redone.  The stage
    then cleans up after itself (:meth:`Stage.shard_done`: split removes the parse ingest handed it).
    A plugin stage (:mod:`.plugins`, imported from ``import_path`` or the installed packages) that
    raises stops the run as a built-in's exception does, with a :class:`StageError` naming it and
    the shard; it may write only its own table.
    """
    out = Path(out)
    if not (out / "sources").is_dir():
        raise StoreError(f"worker on {socket.gethostname()} cannot see the output folder {out}: on a cluster, "
                         "--out must be a shared filesystem mounted at the same path on every worker")
    plugin = stage_name not in BY_NAME
    stage = {s.name: s for s in pipeline(cfg, STAGES, import_path)}[stage_name] if plugin else BY_NAME[stage_name]
    inputs = {name: read_part(out / name, shard).to_pandas() for name in stage.inputs}
    t0, c0 = time.perf_counter(), time.process_time()
    if plugin:
        try:
            res = stage.process(inputs, stage_cfg(stage, cfg))
        except Exception as exc:
            raise StageError(f"plugin stage {stage_name!r} raised on shard {shard} ({type(exc).__name__}: {exc}); "
                             "its other shards and the stages before it are kept: fix it and rerun the same "
                             "command to redo only what is missing") from exc
        if res.extra:
            raise StageError(f"plugin stage {stage_name!r} returned extra tables ({', '.join(res.extra)}); a plugin "
                             "stage writes only its own table (add another stage for another table)")
    else:
        res = stage.process_shard(inputs, cfg, Shard(out, shard, fp))
    seconds, cpu_seconds = time.perf_counter() - t0, time.process_time() - c0
    folder = out / stage.name
    part = part_name(shard)
    files = {f"{stage.name}/{part}.parquet":
             write_table(folder / f"{part}.parquet", rows_to_table(res.rows, stage.schema), stage.schema)}
    timing = {}
    if res.timings:
        files[f"{stage.name}/_timings/{part}.parquet"] = write_table(
            folder / "_timings" / f"{part}.parquet", rows_to_table(res.timings, TIMING_SCHEMA), TIMING_SCHEMA)
        timing = {"row_seconds": sum(t["seconds"] for t in res.timings),
                  "call_seconds": sum(t["call_seconds"] or 0.0 for t in res.timings)}
    for name, (schema, rows) in res.extra.items():
        files[f"{name}/{part}.parquet"] = write_table(out / name / f"{part}.parquet", rows_to_table(rows, schema),
                                                      schema)
    stats = {**shard_stats(stage, res.rows), "seconds": seconds, "cpu_seconds": cpu_seconds, **timing,
             "pid": os.getpid(),
             "host": socket.gethostname()}
    write_json(folder / "_markers" / f"{part}.json", {"fingerprint": fp, "shard": shard, "stats": stats,
                                                      "files": files})
    if not plugin:
        stage.shard_done(Shard(out, shard, fp))
    return stats


def _run_item(out: str, stage_name: str, cfg: dict, import_path: str | None, item: tuple[int, str]) -> dict:
    return run_shard(out, stage_name, item[0], cfg, item[1], import_path)


def merge_stats(parts: list[dict]) -> dict:
    total: dict = {"rows": 0, "objects": 0, "objects_ok": 0, "status": collections.Counter(),
                   "reasons": collections.Counter(), "seconds": 0.0, "cpu_seconds": 0.0, "row_seconds": 0.0,
                   "call_seconds": 0.0}
    for p in parts:
        for k in ("rows", "objects", "objects_ok"):
            total[k] += p.get(k, 0)
        for k in ("seconds", "cpu_seconds", "row_seconds", "call_seconds"):
            total[k] += p.get(k, 0.0)
        total["status"].update(p.get("status", {}))
        total["reasons"].update(p.get("reasons", {}))
    total["status"] = dict(sorted(total["status"].items()))
    total["reasons"] = dict(sorted(total["reasons"].items()))
    return total


def _plan_sources(records: list[SourceRecord], shard_size: int) -> tuple[list[list[SourceRecord]], list[str]]:
    """The source shards and their fingerprints (the records plus each file's size and mtime)."""
    shards = [records[i:i + shard_size] for i in range(0, len(records), shard_size)]
    fps = []
    for recs in shards:
        stamp = []
        for r in recs:
            try:
                st = os.stat(r.path) if r.path else None
                stamp.append([st.st_size, st.st_mtime_ns] if st else None)
            except OSError:
                stamp.append(None)
        fps.append(fingerprint("sources", [r.as_row() for r in recs], stamp))
    return shards, fps


def _write_sources(out: Path, shards: list[list[SourceRecord]], fps: list[str], done: list[bool]) -> None:
    for i, (recs, fp) in enumerate(zip(shards, fps)):
        if done[i]:
            continue
        part = part_name(i)
        folder = out / "sources"
        stamp = write_table(folder / f"{part}.parquet", rows_to_table([r.as_row() for r in recs], SOURCE_SCHEMA),
                            SOURCE_SCHEMA)
        write_json(folder / "_markers" / f"{part}.json",
                   {"fingerprint": fp, "shard": i, "stats": {"rows": len(recs)},
                    "files": {f"sources/{part}.parquet": stamp}})


def _plan(cfg: dict, source_fps: list[str], stages: tuple[Stage, ...] = STAGES) -> dict[str, list[str]]:
    """Every part's fingerprint, computed before anything runs: stage name and version, its config
    sections and its input parts' fingerprints (which a completed input's marker names).  A plugin
    stage's also holds its class and its own options (:func:`.plugins.config_parts`)."""
    fps = {"sources": list(source_fps)}
    for stage in stages:
        conf = _config_parts(cfg, stage.name) if stage.name in BY_NAME else config_parts(stage, cfg)
        fps[stage.name] = [fingerprint(stage.name, stage.version, conf, [fps[n][i] for n in stage.inputs])
                           for i in range(len(source_fps))]
    return fps


def _survey(out: Path, fps: dict[str, list[str]]) -> dict[str, list[bool]]:
    """Which parts are done, per stage and shard; stops, before anything is written, if a completed
    part differs from what its marker recorded.  Valid for the whole run: a part's fingerprint comes
    from the plan, so redoing an input part never makes a later part stale."""
    damaged, done = [], {}
    for name, stage_fps in fps.items():
        done[name] = []
        for i, fp in enumerate(stage_fps):
            state, paths = _state(out, name, i, fp)
            done[name].append(state == "done")
            damaged.extend(paths)
    if damaged:
        more = f" (and {len(damaged) - 1} more)" if len(damaged) > 1 else ""
        raise StoreError(f"{damaged[0]}{more} is damaged: its size or sha256 differ from what its marker recorded "
                         "when it was completed; delete the damaged file(s) and rerun the same command to redo just "
                         "those shards (or rerun with --force to redo everything)")
    return done


def _check_writable(out: Path) -> None:
    probe = out / ".write-test"
    try:
        out.mkdir(parents=True, exist_ok=True)
        for stale in out.glob(".write-test.*.tmp"):  # left by a run killed during this check
            stale.unlink(missing_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=".write-test.", suffix=".tmp", dir=out)
        probe = Path(tmp)
        try:
            with open(fd, "wb") as fh:
                fh.write(b"artuv")
                fh.flush()
                os.fsync(fh.fileno())
        finally:
            probe.unlink(missing_ok=True)
    except OSError as exc:
        raise StoreError(describe_os_error(exc, probe)) from exc


def _drop_stale(folder: Path, n_shards: int) -> None:
    """Remove parts beyond the current plan and temp files left by a crash."""
    for sub in (folder, folder / "_markers", folder / "_timings", folder / "_batches", folder / parsed.FOLDER):
        if not sub.is_dir():
            continue
        for p in sub.iterdir():
            if p.name.endswith(".tmp"):
                p.unlink(missing_ok=True)
                continue
            stem = p.name.split(".")[0]
            if stem.startswith("part-") and int(stem.split("-")[1]) >= n_shards:
                p.unlink(missing_ok=True)


def curate(source: str | Path, out: str | Path, cfg: dict, *, jobs: int = 1, force: bool = False,
           kind: str = "auto", manifest: str | Path | None = None, root: str | Path | None = None,
           progress: bool = True, log=print, backend: str = "loky", scheduler: str | None = None,
           address: str | None = None) -> dict:
    """Run every stage; returns ``{stage: merged stats}`` and writes ``<stage>/_stats.json``.

    ``backend``: the execution engine (``loky``, ``dask``, ``ray``; :mod:`..execution`), with
    ``scheduler`` (Dask) or ``address`` (Ray) to use an existing cluster.  The engine is
    started only if there is work to do.  Tables are byte-identical for any engine and ``jobs``.
    """
    from tqdm import tqdm

    check_engine(backend, jobs, scheduler, address)
    if cfg["unwrap"]["backend"] == "blender":
        import importlib.util
        if importlib.util.find_spec("bpy") is None:
            from ..errors import MissingExtra
            raise MissingExtra("bpy", 'the unwrap stage\'s Minimum Stretch ([unwrap] backend = "blender"; '
                                      'backend = "slim" uses libigl instead)')
    import_path = os.getcwd() if specs(cfg) else None
    stages = pipeline(cfg, STAGES, import_path)   # plugin stages checked before anything is written
    names = [s.name for s in stages]
    out = Path(out)
    _check_writable(out)
    if force:
        for name in ("sources", *names, "dataset"):
            shutil.rmtree(out / name, ignore_errors=True)
    records = discover(source, kind, manifest=manifest, root=root)
    shards, source_fps = _plan_sources(records, cfg["run"]["shard_size"])
    n_shards = len(shards)
    fps = _plan(cfg, source_fps, stages)
    done = _survey(out, fps)
    for name in ("sources", *names, "dataset"):
        _drop_stale(out / name, n_shards)
    for i in range(n_shards):
        if done["split"][i]:  # left by a run stopped between split's marker and its clean-up
            parsed.discard(out, i)
    _write_sources(out, shards, source_fps, done["sources"])
    summary = {}
    engine = None
    try:
        for stage in stages:
            t0 = time.perf_counter()
            expected = fps[stage.name]
            todo = [i for i in range(n_shards) if not done[stage.name][i]]
            bar = tqdm(total=n_shards, initial=n_shards - len(todo), desc=f"{stage.name:>7}", unit="shard",
                       disable=not progress, leave=True)
            if todo:
                if engine is None:
                    engine = open_engine(backend, jobs, scheduler=scheduler, address=address)
                    if progress:
                        log(f"running on {engine.describe()}")
                fn = functools.partial(_run_item, str(out), stage.name, cfg, import_path)
                engine.map(fn, [(i, expected[i]) for i in todo], on_done=lambda: bar.update(1))
                lost = [i for i in todo if (_marker(out, stage.name, i) or {}).get("fingerprint") != expected[i]]
                if lost:
                    raise StoreError(f"{len(lost)} shard(s) of {stage.name} ran but their markers are not in {out}: "
                                     "on a cluster, --out must be a shared filesystem mounted at the same path on "
                                     "every worker")
            bar.close()
            parts = [(_marker(out, stage.name, i) or {}).get("stats", {}) for i in range(n_shards)]
            merged = merge_stats(parts)
            merged["wall_seconds_this_run"] = time.perf_counter() - t0
            merged["shards"], merged["shards_run"] = n_shards, len(todo)
            write_json(out / stage.name / "_stats.json", merged)
            summary[stage.name] = merged
        described = engine.describe() if engine is not None else backend
    finally:
        if engine is not None:
            engine.close()
    write_json(out / "run.json", {"artuv_bench": __version__, "source": str(source), "kind": kind,
                                  "objects": len(records), "shards": n_shards, "jobs": jobs, "backend": backend,
                                  "engine": described, "config": cfg})
    return summary
