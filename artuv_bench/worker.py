"""One (method, mesh) unwrap in its own process: ``python -m artuv_bench.worker TASK.json``.

The parent sets the timeout; here we set the memory limit (``RLIMIT_AS``), load
the mesh, find its charts, run the method and write an ``.npz`` with the UVs, the
charts, the unwrap time and the peak memory, or a JSON error with a reason.  A
crash or a kill leaves neither, and the parent reports it.
"""
from __future__ import annotations

import json
import resource
import sys
import time
import traceback
from pathlib import Path

import numpy as np


def _limit_memory(mb: int) -> None:
    if mb > 0:
        limit = mb * 1024 * 1024
        resource.setrlimit(resource.RLIMIT_AS, (limit, limit))


def _cached_seams(task: dict, provider: str, mesh, provide):
    """Seams of a provider for this mesh, computed once per results folder and reused by every method.

    The cache key is the provider and the mesh file's sha256; the time recorded is the time it took
    to compute them (also when read from the cache), so ``seam_seconds`` means the same either way.
    """
    import hashlib
    import os

    cache = task.get("seam_cache")
    path = None
    if cache:
        digest = hashlib.sha256(Path(task["mesh_path"]).read_bytes()).hexdigest()[:24]
        path = Path(cache) / provider / f"{digest}.npz"
        if path.is_file():
            z = np.load(path)
            return z["seams"], float(z["seconds"])
    t0 = time.perf_counter()
    seams = provide(provider, mesh)
    seconds = time.perf_counter() - t0
    if path is not None:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(f".{os.getpid()}.tmp.npz")
        np.savez(tmp, seams=seams, seconds=seconds)
        os.replace(tmp, path)
    return seams, seconds


def run_task(task: dict) -> dict:
    from .benchmarks import load_mesh
    from .methods import MethodError, get_method
    from .seams import DEFAULT_FULL, provide

    mesh = load_mesh(Path(task["mesh_path"]))
    options = dict(task.get("options") or {})
    method = get_method(task["method"], **options)
    labels, provider, seam_seconds = None, "", 0.0
    if method.info.needs_seams:  # full methods cut for themselves, on either protocol
        provider = "artist" if task["protocol"] == "given_seams" else (task.get("seams") or DEFAULT_FULL)
    if provider:
        labels, seam_seconds = _cached_seams(task, provider, mesh, provide)
    # the method sees the mesh without its UVs unless it is the artist method
    given = mesh if task["method"] == "artist" else type(mesh)(mesh.V, mesh.F, name=mesh.name)
    t0 = time.perf_counter()
    cpu0 = time.process_time()
    out = method.unwrap(given, labels)
    seconds = time.perf_counter() - t0
    cpu = time.process_time() - cpu0
    UV, FUV = np.asarray(out.UV, dtype=np.float64), np.asarray(out.FUV, dtype=np.int64)
    if UV.ndim != 2 or UV.shape[1] != 2 or FUV.shape != mesh.F.shape:
        raise MethodError("bad_output", f"UV {UV.shape}, FUV {FUV.shape} for {mesh.F.shape} faces")
    if len(UV) == 0 or FUV.min() < 0 or FUV.max() >= len(UV):
        raise MethodError("bad_output", "UV indices out of range")
    if not np.isfinite(UV).all():
        raise MethodError("nan_uv", f"{int((~np.isfinite(UV)).any(axis=1).sum())} UVs are NaN or Inf")
    np.savez_compressed(task["out"], UV=UV, FUV=FUV,
                        seams=labels if labels is not None else np.zeros((0, 2), np.int64))
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    return {"ok": True, "seconds": seconds, "cpu_seconds": cpu, "seam_seconds": seam_seconds,
            "seam_provider": provider, "peak_memory_mb": peak,
            "info": {k: v for k, v in vars(method).items() if isinstance(v, (int, float, str, bool))}}


def main(argv: list[str]) -> int:
    task_path = Path(argv[1])
    task = json.loads(task_path.read_text())
    _limit_memory(int(task.get("memory_mb", 0)))
    result_path = Path(task["out"]).with_suffix(".json")
    try:
        from .methods import MethodError
        try:
            result = run_task(task)
        except MethodError as exc:
            result = {"ok": False, "reason": exc.reason, "detail": exc.detail}
        except MemoryError:
            result = {"ok": False, "reason": "memory_limit", "detail": f"over {task.get('memory_mb')} MB"}
        except Exception as exc:
            result = {"ok": False, "reason": "exception",
                      "detail": f"{type(exc).__name__}: {exc}"[:500], "traceback": traceback.format_exc()[-2000:]}
    except MemoryError:
        result = {"ok": False, "reason": "memory_limit", "detail": f"over {task.get('memory_mb')} MB"}
    result_path.write_text(json.dumps(result))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
