"""Run a method on a benchmark and write auditable, long-format results.

Layout under ``--out`` (default ``results/``)::

    <benchmark>/<method>/<config>/<mesh>.parquet   one row per metric (long format)
    <benchmark>/<method>/<config>/_uv/<mesh>.npz   the method's UVs, the packed UVs and the seams it was given
    runs/<time>-<benchmark>-<method>.json          the run record (config, versions, commit, hashes, machine)
    _seams/<provider>/<mesh sha256>.npz            seam-provider output, computed once and shared by methods

``<config>`` is a fingerprint of everything that changes numbers (method and its
version and options, benchmark version, seam provider, packer settings), so
results are never overwritten by a different setup; a mesh whose result exists is
skipped unless ``force``.  Each (method, mesh) unwrap runs in its own worker
process (:mod:`artuv_bench.evaluation.worker`) with a timeout and a memory limit: a crash,
hang, or garbage output becomes a failure row with its reason.
"""
from __future__ import annotations

import dataclasses
import os
import platform
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pyarrow as pa

from .. import __version__
from .benchmarks import Benchmark, BenchmarkMesh, load_mesh
from ..config import fingerprint
from ..methods import SEAMS_PREFIX
from ..metrics import ALL_METRICS, METRICS, RUN_METRICS  # noqa: F401  (ALL_METRICS: also imported from here)
from .packer import PackSettings, pack
from ..io.store import write_json, write_table
from .worker import run_worker

RESULT_SCHEMA = pa.schema([
    ("method", pa.string()), ("method_version", pa.string()), ("benchmark", pa.string()),
    ("benchmark_version", pa.string()), ("mesh", pa.string()), ("metric", pa.string()),
    ("value", pa.float64()), ("status", pa.string()), ("reason", pa.string()), ("detail", pa.string()),
    ("seam_provider", pa.string()), ("packer", pa.string()), ("config", pa.string()),
])

#: metrics read on the packed layout; the rest on the layout as returned
PACKED = ("distortion", "utilization")


@dataclass
class EvalConfig:
    method: str
    benchmark: Benchmark
    data_root: Path | None
    out: Path = Path("results")
    jobs: int = 1
    timeout: float = 600.0
    memory_mb: int = 16000
    seams: str = ""
    pack: PackSettings | None = None
    options: dict | None = None
    force: bool = False
    #: recompute meshes whose stored result failed (with one of these reasons; empty tuple: any reason)
    retry_failed: tuple[str, ...] | None = None
    #: execution engine for the per-mesh tasks (:mod:`.execution`); not part of the results' key
    backend: str = "loky"
    scheduler: str | None = None
    address: str | None = None
    #: where a ``module:factory`` plugin is imported from, besides the installed packages: the folder
    #: the evaluation was started in (the worker runs in a temp folder); not part of the results' key
    import_path: str = field(default_factory=os.getcwd)
    #: extra metrics (``module:object``; :mod:`.metric_plugins`), besides the entry-point ones
    metrics: tuple[str, ...] = ()

    def extra_metrics(self) -> list:
        from ..metrics.plugins import resolve
        return resolve(self.metrics, self.import_path)

    def key(self, method_version: str, extra: list | None = None) -> dict:
        pk = self.pack or PackSettings(packer=self.benchmark.packer)
        out = {"method": self.method, "method_version": method_version, "options": self.options or {},
               "benchmark": self.benchmark.name, "benchmark_version": self.benchmark.version,
               "protocol": self.benchmark.protocol, "seams": self.seams, "pack": pk.as_dict()}
        if extra:  # only then: the keys of results without extra metrics stay what they were
            from ..metrics.plugins import key
            out["metrics"] = key(extra)
        return out


def artist_similarity(artist, method_mesh, seams: np.ndarray) -> tuple[float, float, float, float]:
    """Mean over charts (3+ faces) of SSIM (any rotation removed), aligned L1, SSIM with the
    orientation kept up to a quarter turn (``alignment="quarter"``) and SSIM with the orientation
    kept exactly (``translate_scale``), between the method's and the artist's chart UVs."""
    from ..geometry.align import align
    from ..metrics.similarity import ssim_score
    from ..geometry.charts import split_charts

    ssims, l1s, oriented, placed = [], [], [], []
    for ch in split_charts(artist, seams):
        if len(ch.faces) < 3:
            continue
        # per chart vertex: the UV of its first corner, in both layouts
        corners = np.zeros(len(ch.V), dtype=np.int64)
        flat_local = ch.F.reshape(-1)
        corners[flat_local] = np.arange(len(flat_local))
        fa = artist.FUV[ch.faces].reshape(-1)[corners]
        fm = method_mesh.FUV[ch.faces].reshape(-1)[corners]
        ua, um = artist.UV[fa], method_mesh.UV[fm]
        horn = align(um, ua, ch.F, allow_reflection=True)   # one Horn fit, for the three placements
        s = ssim_score(ch.V, ch.F, ua, um, resolution=128, horn=horn)
        ssims.append(s["ssim"])
        l1s.append(s["l1_aligned"])
        oriented.append(ssim_score(ch.V, ch.F, ua, um, resolution=128, alignment="quarter", horn=horn)["ssim"])
        placed.append(ssim_score(ch.V, ch.F, ua, um, resolution=128, alignment="translate_scale", horn=horn)["ssim"])

    def mean(x):
        return float(np.mean(x)) if x else float("nan")
    return mean(ssims), mean(l1s), mean(oriented), mean(placed)


def _warm_measurer() -> None:
    """The measuring process's start: the compiled kernels (the overlap search, the Jacobians, the island
    labels, the hull filter) loaded before the first mesh by measuring a small layout, so that no mesh's
    ``metrics_seconds`` holds numba's import or the loading of its cached code (process start is in no
    figure)."""
    from ..geometry.mesh import Mesh
    from ..geometry.shapes import grid

    P, F = grid(8)  # 128 faces: past the overlap search's small-layout threshold
    sheet = Mesh(np.c_[P, P[:, 0] * P[:, 1]], F, P, F, name="warm-up")
    measure(sheet, sheet, None)


def measure_seams(path: str, seams: np.ndarray) -> dict[str, float]:
    """A provider's seams against the artist's (the edges where the artist's UV islands meet) on the
    mesh at ``path``: :func:`artuv_bench.metrics.seam_quality.seam_quality` at the default tolerance and
    at 0, the chart counts, and whether every chart of each cut is a disk."""
    from ..geometry.islands import chart_topology
    from ..geometry import weld
    from ..geometry.charts import cut, uv_seams
    from ..metrics.seam_quality import seam_quality

    mesh = load_mesh(Path(path))
    ref = uv_seams(mesh)
    q = seam_quality(mesh.V, mesh.F, seams, ref)
    exact = seam_quality(mesh.V, mesh.F, seams, ref, 0.0)
    index, W = weld(mesh.V)                  # welded once, for both cuts

    def disks(s):
        Fc, vert_of, labels = cut(index[mesh.F], len(W), s)
        return float(chart_topology(Fc, len(vert_of), labels)["is_disk"].all())
    return {"seam_precision": q["precision"], "seam_recall": q["recall"], "seam_f1": q["f1"],
            "seam_f1_exact": exact["f1"], "charts": q["charts_pred"], "charts_artist": q["charts_ref"],
            "all_disks": disks(seams), "artist_all_disks": disks(ref)}


def measure(raw, packed, seams: np.ndarray | None, artist=None) -> dict[str, float]:
    """Metrics of one result: on the layout as returned, except :data:`PACKED` (on the packed layout)."""
    from ..metrics import Surface, compute_metrics

    surface = Surface(raw.V, raw.F)  # the 3D terms, once for both layouts
    values = compute_metrics(raw, names=[n for n in METRICS if n != "distortion"], surface=surface)
    values["utilization_as_returned"] = values.pop("utilization")
    values.update(compute_metrics(packed, names=list(PACKED),
                                  surface=surface if surface.matches(packed.V, packed.F) else None))
    if artist is not None and seams is not None:
        (values["ssim_artist"], values["l1_artist"], values["ssim_artist_oriented"],
         values["ssim_artist_placed"]) = artist_similarity(artist, raw, seams)
    return values


def pack_and_measure(path: str, UV, FUV, seams, pk: PackSettings, compare: bool, extra: list | None = None,
                     import_path: str | None = None):
    """Pack and measure one result; runs in a trusted process of the evaluation's own pool (Blender's
    packer is not thread-safe, and it keeps ``bpy`` out of the orchestrating process).

    ``compare``: the method kept the artist's charts, so the artist-similarity proxies apply.
    Returns ``(values, packed UV, packed FUV)``.
    """
    from ..geometry.mesh import Mesh

    mesh = load_mesh(Path(path))
    raw = Mesh(mesh.V, mesh.F, UV, FUV, name=mesh.name)
    packed, pack_s = pack(raw, pk)
    t0 = time.perf_counter()
    compare = compare and mesh.has_uv
    values = measure(raw, packed, seams if compare else None, artist=mesh if compare else None)
    if extra:
        from ..metrics.plugins import compute
        values.update(compute(extra, raw, packed, import_path))
    values["metrics_seconds"] = time.perf_counter() - t0
    values["pack_seconds"] = pack_s
    return values, packed.UV, packed.FUV


def evaluate_mesh(cfg: EvalConfig, bm: BenchmarkMesh, method_info, key: str, folder: Path,
                  measurer, extra: list | None = None) -> tuple[str, list[dict]]:
    """Unwrap one mesh in a worker, then pack and measure it in ``measurer`` (a process pool);
    returns (status, rows) and writes them."""
    pk = cfg.pack or PackSettings(packer=cfg.benchmark.packer)
    base = {"method": cfg.method, "method_version": method_info.version, "benchmark": cfg.benchmark.name,
            "benchmark_version": cfg.benchmark.version, "mesh": bm.name, "packer": pk.packer, "config": key}
    (folder / "_uv").mkdir(parents=True, exist_ok=True)
    path = cfg.benchmark.path(bm, cfg.data_root)
    with tempfile.TemporaryDirectory(prefix="artuv-eval-") as tmp:
        task = {"mesh_path": str(Path(path).resolve()), "mesh_sha256": bm.sha256, "method": cfg.method, "options": cfg.options or {},
                "protocol": cfg.benchmark.protocol, "seams": cfg.seams, "memory_mb": cfg.memory_mb,
                "out": str(Path(tmp) / "result.npz"), "seam_cache": str(Path(cfg.out).resolve() / "_seams"),
                "needs_seams": method_info.needs_seams, "default_seams": method_info.default_seams,
                "import_path": cfg.import_path}  # seams are made before the method's code is contained
        res = method_info.failure() or run_worker(task, cfg.timeout)
        arrays = dict(np.load(task["out"])) if res.get("ok") else {}
    def failed(reason: str, detail: str, provider: str) -> tuple[str, list[dict]]:
        rows = [{**base, "metric": "failed", "value": float("nan"), "status": "failed", "reason": reason,
                 "detail": detail, "seam_provider": provider}]
        write_table(folder / f"{bm.name}.parquet", pa.Table.from_pylist(rows, schema=RESULT_SCHEMA), RESULT_SCHEMA)
        return "failed", rows

    if not res.get("ok"):
        return failed(res["reason"], res.get("detail", ""), cfg.seams)
    if cfg.method.startswith(SEAMS_PREFIX):  # a seam provider: its cut against the artist's, no layout
        try:
            values = measurer.submit(measure_seams, str(path), arrays["seams"]).result()
        except Exception as exc:
            return failed("measure_failed", f"{type(exc).__name__}: {exc}"[:300], res["seam_provider"])
        values.update(seam_seconds=res["seam_seconds"])
        np.savez_compressed(folder / "_uv" / f"{bm.name}.npz", seams=arrays["seams"])
        rows = [{**base, "metric": k, "value": float(v), "status": "ok", "reason": "", "detail": "",
                 "seam_provider": res["seam_provider"]} for k, v in values.items()]
        write_table(folder / f"{bm.name}.parquet", pa.Table.from_pylist(rows, schema=RESULT_SCHEMA), RESULT_SCHEMA)
        return "ok", rows
    try:
        out = measurer.submit(pack_and_measure, str(path), arrays["UV"], arrays["FUV"], arrays["seams"], pk,
                              method_info.needs_seams and cfg.benchmark.protocol == "given_seams", extra,
                              cfg.import_path).result()
    except Exception as exc:  # a layout the packer cannot take is the method's failure to report
        return failed("pack_failed", f"{type(exc).__name__}: {exc}"[:300], res["seam_provider"])
    values, packed_uv, packed_fuv = out
    values.update(runtime_s=res["seconds"], seam_seconds=res["seam_seconds"], peak_memory_mb=res["peak_memory_mb"],
                  runtime_total_s=res["seconds"] + res["seam_seconds"])
    values.update({k: v for k, v in (res.get("stats") or {}).items() if k in RUN_METRICS})  # declared method stats
    if isinstance((res.get("info") or {}).get("load_seconds"), (int, float)):
        values["load_seconds"] = float(res["info"]["load_seconds"])
    np.savez_compressed(folder / "_uv" / f"{bm.name}.npz", UV=arrays["UV"], FUV=arrays["FUV"], UV_packed=packed_uv,
                        FUV_packed=packed_fuv, seams=arrays["seams"],
                        **{k: v for k, v in arrays.items() if k.startswith("chart_")})  # per-chart records
    rows = [{**base, "metric": k, "value": float(v), "status": "ok", "reason": "", "detail": "",
             "seam_provider": res["seam_provider"]} for k, v in values.items()]
    write_table(folder / f"{bm.name}.parquet", pa.Table.from_pylist(rows, schema=RESULT_SCHEMA), RESULT_SCHEMA)
    return "ok", rows


class _InlineMeasurer:
    """``submit`` runs at once, in this process: a Dask or Ray task is already a single-threaded
    worker process of its own, so packing and measuring need no pool there."""

    @staticmethod
    def submit(fn, *args):
        from concurrent.futures import Future
        fut = Future()
        try:
            fut.set_result(fn(*args))
        except Exception as exc:
            fut.set_exception(exc)
        return fut


def _mesh_task(cfg: EvalConfig, method_info, key: str, folder: str, extra: list, bm: BenchmarkMesh
               ) -> tuple[str, list[dict]]:
    """One mesh as an engine task: the unwrap still runs in its own contained worker subprocess."""
    return evaluate_mesh(cfg, bm, method_info, key, Path(folder), _InlineMeasurer(), extra)


def _dispatch(cfg: EvalConfig, todo: list[BenchmarkMesh], info, key: str, folder: Path, jobs: int,
              on_done, extra: list | None = None) -> list[tuple[str, list[dict]]]:
    """Evaluate ``todo`` on an engine (loky, Dask, Ray), one task per mesh, results in ``todo`` order.

    Paths are made absolute first: the workers' working folders are not this one's.  The
    results folder and the data root must be visible at the same paths on every worker.
    """
    import dataclasses
    import functools

    from ..execution import map_shards
    from ..io.store import StoreError

    remote = dataclasses.replace(cfg, out=Path(cfg.out).resolve(),
                                 data_root=Path(cfg.data_root).resolve() if cfg.data_root else None)
    folder = folder.resolve()
    task = functools.partial(_mesh_task, remote, info, key, str(folder), list(extra or []))
    results = map_shards(task, todo, backend=cfg.backend, jobs=jobs, scheduler=cfg.scheduler,
                         address=cfg.address, on_done=on_done)
    unseen = [m.name for m in todo if not (folder / f"{m.name}.parquet").is_file()]
    if unseen:
        raise StoreError(f"{len(unseen)} mesh result(s) (first: {unseen[0]}) were written by workers but are not in "
                         f"{folder}: --out must be a shared filesystem mounted at the same path on every worker")
    return results


def git_commit() -> str:
    """The checkout's commit (empty when not a git checkout)."""
    try:
        return subprocess.run(["git", "rev-parse", "HEAD"], cwd=Path(__file__).parent, capture_output=True,
                              text=True, timeout=5).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return ""


def _versions() -> dict:
    from importlib.metadata import PackageNotFoundError, version
    out = {"artuv-bench": __version__, "python": platform.python_version()}
    for pkg in ("bpy", "numpy", "xatlas", "libigl", "pymeshlab", "trimesh", "shapely", "scikit-image"):
        try:
            out[pkg] = version(pkg)
        except PackageNotFoundError:
            out[pkg] = ""
    return out


def evaluate(cfg: EvalConfig, progress: bool = True, log=print) -> dict:
    """Evaluate ``cfg.method`` on every mesh of ``cfg.benchmark``; returns the run record."""
    from tqdm import tqdm

    from .catalog import read_info, unreadable_info
    from ..errors import MethodError
    from ..sandbox import describe as containment

    from ..execution import check_engine

    check_engine(cfg.backend, max(1, cfg.jobs), cfg.scheduler, cfg.address)
    problems = cfg.benchmark.validate(cfg.data_root)
    if problems:
        hint = "run `artuv-bench download fam` / `download base-meshes`, or set ARTUV_BENCH_DATA"
        raise FileNotFoundError("benchmark files are missing or changed:\n  " + "\n  ".join(problems[:10]) +
                                f"\n({hint})")
    try:  # a plugin's info is read in a contained worker, never by importing it here
        info = read_info(cfg.method, cfg.options, timeout=cfg.timeout, memory_mb=cfg.memory_mb)
    except MethodError as exc:  # every mesh becomes a failure row with the reason
        info = unreadable_info(cfg.method, exc)
    if cfg.method == "cmd" and not (cfg.options or {}).get("cmd"):
        raise ValueError("--method cmd needs --cmd \"tool {input} {output}\"")
    extra = cfg.extra_metrics()
    key = fingerprint(cfg.key(info.version, extra))
    folder = Path(cfg.out) / cfg.benchmark.name / cfg.method / key
    def pending(m: BenchmarkMesh) -> bool:
        path = folder / f"{m.name}.parquet"
        if cfg.force or info.error or not path.is_file():
            return True
        if cfg.retry_failed is not None:
            import pyarrow.parquet as pq
            t = pq.read_table(path, columns=["status", "reason"]).to_pandas()
            bad = t[t["status"] == "failed"]
            return bool(len(bad)) and (not cfg.retry_failed or bool(bad["reason"].isin(cfg.retry_failed).any()))
        return False

    todo = [m for m in cfg.benchmark.meshes if pending(m)]
    started = time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())
    t0 = time.perf_counter()
    counts = {"ok": 0, "failed": 0, "skipped": len(cfg.benchmark.meshes) - len(todo)}
    bar = tqdm(total=len(todo), desc=f"{cfg.method} on {cfg.benchmark.name}", unit="mesh", disable=not progress)
    import multiprocessing

    n = max(1, cfg.jobs)
    if todo and (cfg.backend != "loky" or n > 1):  # one engine task per mesh (see _mesh_task): loky, Dask, Ray
        for status, _rows in _dispatch(cfg, todo, info, key, folder, n, on_done=lambda: bar.update(1), extra=extra):
            counts[status] += 1
    elif todo:  # one job: the meshes in turn, packing and metrics in one spawned process (bpy stays out of here)
        with ProcessPoolExecutor(max_workers=1, mp_context=multiprocessing.get_context("spawn"),
                                 initializer=_warm_measurer) as measurer:
            for m in todo:
                status, _rows = evaluate_mesh(cfg, m, info, key, folder, measurer, extra)
                counts[status] += 1
                bar.update(1)
    bar.close()
    pk = cfg.pack or PackSettings(packer=cfg.benchmark.packer)
    record = {
        "started": started, "seconds": time.perf_counter() - t0, "method": info.as_dict(),
        "benchmark": cfg.benchmark.summary(), "config": cfg.key(info.version, extra), "config_fingerprint": key,
        "extra_metrics": {m.name: {**dataclasses.asdict(m.info), "version": m.version, "layout": m.layout,
                                   "spec": m.spec} for m in extra},
        "results": str(folder), "counts": counts, "packer": pk.as_dict(), "timeout_s": cfg.timeout,
        "memory_mb": cfg.memory_mb, "jobs": cfg.jobs, "backend": cfg.backend, "containment": containment(),
        "versions": _versions(), "git_commit": git_commit(),
        "machine": {"platform": platform.platform(), "processor": platform.processor() or platform.machine(),
                    "cpus": os.cpu_count()},
        "command": " ".join(sys.argv) if sys.argv and "artuv-bench" in sys.argv[0] else "",
    }
    runs = Path(cfg.out) / "runs"
    write_json(runs / f"{started.replace(':', '')}-{cfg.benchmark.name}-{cfg.method}-{key}.json", record)
    write_json(folder / "_run.json", record)
    return record
