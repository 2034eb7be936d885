"""One (method, mesh) unwrap in its own process: ``python -m artuv_bench.evaluation.worker TASK.json``.

The parent sets the timeout; here we set the memory limit (``RLIMIT_AS``), load
the mesh, find its charts, run the method and write an ``.npz`` with the UVs, the
charts, the unwrap time and the peak memory, or a JSON error with a reason.  A
crash or a kill leaves neither, and the parent reports it.

Trusted work comes first (loading the mesh, computing or reading the seams and
writing the shared seam cache); then :func:`artuv_bench.sandbox.contain` restricts
the process to writing in the folder of ``task["out"]`` (the parent's temp folder),
and only then is the method's module imported.  A write outside is refused and
becomes the failure reason ``sandbox_write_refused``.

``python -m artuv_bench.evaluation.worker --info TASK.json`` reads a method's ``info`` the same
way (contained before the import), so the parent never imports plugin code; see
:func:`run_worker`.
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


def _cached_seams(task: dict, provider: str, mesh):
    """Seams of a provider for this mesh, computed once per results folder and reused by every method.

    The cache key (:func:`artuv_bench.evaluation.seam_providers.cache_key`) is the mesh file's sha256, the provider's info
    (its version: for ``seamgpt`` the checkpoint digest and the decoding settings) and its options,
    so a changed provider recomputes instead of reading stale seams.  The time recorded is the time
    it took to compute them (also when read from the cache), so ``seam_seconds`` means the same
    either way.
    """
    from .seam_providers import cache_key, get_provider, seams_of
    from ..io.store import sha256_file

    cache = task.get("seam_cache")
    options = dict(task.get("seam_options") or {})
    prov = get_provider(provider, **options)
    path = None
    if cache:  # the parent validated the file against its pinned hash: no second read of it here
        digest = task.get("mesh_sha256") or sha256_file(task["mesh_path"])
        path = Path(cache) / provider / f"{cache_key(prov, digest, options)}.npz"
        if path.is_file():
            z = np.load(path)
            return z["seams"], float(z["seconds"])
    t0 = time.perf_counter()
    seams = seams_of(prov, mesh)
    seconds = time.perf_counter() - t0
    if path is not None and not task.get("seam_cache_readonly"):
        import io

        from ..io.store import atomic_write
        buf = io.BytesIO()
        np.savez(buf, seams=seams, seconds=seconds)
        atomic_write(path, buf.getvalue())     # fsync and rename: a reader sees the old file or the new one
    return seams, seconds


def _provider(task: dict, needs_seams: bool) -> str:
    from .seam_providers import DEFAULT_FULL
    if not needs_seams:  # full methods cut for themselves, on either protocol
        return ""
    if task["protocol"] == "given_seams":
        return "artist"
    return task.get("seams") or task.get("default_seams") or DEFAULT_FULL


def _contain(task: dict) -> dict:
    from .. import sandbox
    return sandbox.contain(Path(task["out"]).parent)


def run_task(task: dict) -> dict:
    from .benchmarks import load_mesh
    from ..methods import BUILTIN, SEAMS_PREFIX, MethodError, get_method

    mesh = load_mesh(Path(task["mesh_path"]))
    options = dict(task.get("options") or {})
    if task["method"].startswith(SEAMS_PREFIX):  # a seam provider's cut, measured by the parent
        return _seams_task(task, mesh, task["method"].partition(":")[2], options)
    # whether the method needs seams, known before its code runs: the parent read its info
    needs = task.get("needs_seams")
    if needs is None and task["method"] in BUILTIN:
        needs = BUILTIN[task["method"]].needs_seams
    labels, provider, seam_seconds = None, "", 0.0
    if needs:
        provider = _provider(task, True)
        labels, seam_seconds = _cached_seams(task, provider, mesh)
    containment = _contain(task)
    method = get_method(task["method"], **options)  # the method's code runs from here on, contained
    if needs is None:  # undeclared: seams computed now, inside the sandbox, and never written to the cache
        provider = _provider(task, bool(method.info.needs_seams))
        if provider:
            labels, seam_seconds = _cached_seams({**task, "seam_cache_readonly": True}, provider, mesh)
    elif bool(method.info.needs_seams) != bool(needs):
        raise MethodError("info_changed", f"needs_seams is {method.info.needs_seams} here but was {needs} "
                                          "when the evaluation read the method's info")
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
    # a method may record something per chart (``per_chart``: name -> array, e.g. the ArtUV branch taken)
    per_chart = {f"chart_{k}": np.asarray(v) for k, v in (getattr(method, "per_chart", None) or {}).items()
                 if np.asarray(v).dtype.kind in "biufU"}
    np.savez_compressed(task["out"], UV=UV, FUV=FUV,
                        seams=labels if labels is not None else np.zeros((0, 2), np.int64), **per_chart)
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    return {"ok": True, "seconds": seconds, "cpu_seconds": cpu, "seam_seconds": seam_seconds,
            "seam_provider": provider, "peak_memory_mb": peak, "containment": containment["mechanism"],
            "info": {k: v for k, v in vars(method).items() if isinstance(v, (int, float, str, bool))},
            "stats": {str(k): float(v) for k, v in (getattr(method, "stats", None) or {}).items()
                      if isinstance(v, (int, float)) and not isinstance(v, bool)}}


def _seams_task(task: dict, mesh, provider: str, options: dict) -> dict:
    """The seams of a built-in provider (trusted code: computed before containment, cached like every
    method's seams), saved for the parent, which measures them against the artist's."""
    labels, seconds = _cached_seams({**task, "seam_options": options}, provider, mesh)
    containment = _contain(task)
    np.savez_compressed(task["out"], UV=np.zeros((0, 2)), FUV=np.zeros((0, 3), np.int64),
                        seams=np.asarray(labels, np.int64).reshape(-1, 2))
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    return {"ok": True, "seconds": seconds, "cpu_seconds": 0.0, "seam_seconds": seconds, "seam_provider": provider,
            "peak_memory_mb": peak, "containment": containment["mechanism"], "info": {}, "stats": {}}


INFO_FIELDS = {"name": str, "version": str, "needs_seams": bool, "reference": str, "license": str,
               "description": str, "loader": str, "default_seams": str}


def read_info(task: dict) -> dict:
    """The method's info as plain JSON values, read after containment (``--info`` mode)."""
    from ..methods import MethodError, get_method

    containment = _contain(task)
    info = get_method(task["method"], **dict(task.get("options") or {})).info
    out = {}
    for field, kind in INFO_FIELDS.items():
        value = getattr(info, field, "" if kind is str else None)
        if not isinstance(value, kind):
            raise MethodError("bad_info", f"info.{field} is {type(value).__name__}, not {kind.__name__}")
        out[field] = value
    return {"ok": True, "info": out, "containment": containment["mechanism"]}


def _failure(exc: BaseException, task: dict) -> dict:
    from .. import sandbox
    from ..geometry.mesh import MeshError
    from ..errors import MissingExtra
    from ..methods import MethodError

    refused = sandbox.refused(exc)  # also when the method wrapped the refusal in an exception of its own
    if refused:
        return {"ok": False, "reason": refused[0], "detail": refused[1], "traceback": traceback.format_exc()[-2000:]}
    if isinstance(exc, (MethodError, MissingExtra)):
        return {"ok": False, "reason": exc.reason, "detail": exc.detail}
    if isinstance(exc, MeshError):  # a mesh the loaders refuse: its own reason, as curation records it
        return {"ok": False, "reason": exc.reason, "detail": exc.detail}
    if isinstance(exc, MemoryError):
        return {"ok": False, "reason": "memory_limit", "detail": f"over {task.get('memory_mb')} MB"}
    return {"ok": False, "reason": "exception", "detail": f"{type(exc).__name__}: {exc}"[:500],
            "traceback": traceback.format_exc()[-2000:]}


def main(argv: list[str]) -> int:
    info_mode = len(argv) > 2 and argv[1] == "--info"
    task_path = Path(argv[-1])
    task = json.loads(task_path.read_text())
    _limit_memory(int(task.get("memory_mb", 0)))
    result_path = Path(task["out"]).with_suffix(".json")
    try:
        try:
            result = read_info(task) if info_mode else run_task(task)
        except BaseException as exc:  # noqa: BLE001 - every failure (SystemExit from a plugin too) is reported
            if isinstance(exc, KeyboardInterrupt):
                raise
            result = _failure(exc, task)
    except MemoryError:
        result = {"ok": False, "reason": "memory_limit", "detail": f"over {task.get('memory_mb')} MB"}
    result_path.write_text(json.dumps(result))
    return 0


def run_worker(task: dict, timeout: float, info: bool = False) -> dict:
    """Parent side: run a worker on ``task`` (its ``out`` lies in a temp folder of the caller's) and
    return its result, or the failure (``timeout``: the process group is killed; ``crashed``;
    ``memory_limit``) when it left none."""
    import os
    import signal
    import subprocess

    tpath = Path(task["out"]).with_suffix(".task.json")
    tpath.write_text(json.dumps(task))
    # the package, then the caller's folder (a ``module:factory`` plugin next to the user's shell), then theirs
    paths = [str(Path(__file__).resolve().parents[2]), task.get("import_path") or os.getcwd(),
             os.environ.get("PYTHONPATH", "")]
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(p for p in paths if p)}
    argv = [sys.executable, "-m", "artuv_bench.evaluation.worker"] + (["--info"] if info else []) + [str(tpath)]
    proc = subprocess.Popen(argv, cwd=Path(task["out"]).parent, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            start_new_session=True, env=env)
    try:
        _out, err = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.communicate()
        return {"ok": False, "reason": "timeout", "detail": f"killed after {timeout:g} s"}
    rpath = Path(task["out"]).with_suffix(".json")
    if proc.returncode != 0 or not rpath.is_file():
        sig = -proc.returncode if proc.returncode and proc.returncode < 0 else 0
        what = f"killed by signal {signal.Signals(sig).name}" if sig else f"exit code {proc.returncode}"
        tail = err.decode(errors="replace").strip().splitlines()[-3:]
        reason = "memory_limit" if b"MemoryError" in err else "crashed"
        return {"ok": False, "reason": reason, "detail": f"{what}: {' | '.join(tail)}"[:500]}
    try:
        return json.loads(rpath.read_text())
    except ValueError:
        return {"ok": False, "reason": "crashed", "detail": "the worker left an unreadable result"}


if __name__ == "__main__":
    sys.exit(main(sys.argv))
