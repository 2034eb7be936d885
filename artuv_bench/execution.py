"""Where shard-sized work runs: joblib's loky (default), an existing Dask cluster, or Ray.

One call, :func:`map_shards`, maps a picklable function over items and returns the
results **in input order**, whatever order the workers finish in; the engine's own
scheduler places the work (there is no scheduler here).  An engine opened with
:func:`open_engine` is reused for several maps (the curation runner opens one per run,
not one per stage).

Lost workers: Dask's scheduler reruns the tasks of a worker that died (its
``allowed-failures``), Ray retries tasks whose worker process died (``max_retries``),
and for loky the items whose results did not come back from a terminated pool are
submitted again (:data:`LOST_WORKER_RETRIES` times).  Callers make their items
idempotent: a curation shard writes its files atomically and its marker last, so a
shard redone after a lost worker is written whole, once, with the same bytes.

- ``loky``: ``jobs`` worker processes on this machine; ``jobs=1`` runs in this process.
- ``dask``: ``scheduler="tcp://host:8786"`` uses that cluster; without it a
  ``LocalCluster`` of ``jobs`` single-threaded worker processes is started on
  127.0.0.1 (``bpy`` is not thread-safe) and closed afterwards.
- ``ray``: ``address="host:6379"`` (or ``"auto"``) joins that cluster; without it, a
  Ray session already started in this process is used.  ``address="local"`` starts a
  local instance with ``num_cpus=jobs`` (no dashboard, no usage reporting, its own auth
  token and temp folder) and shuts it down afterwards.  Every task asks for one CPU.

A local Ray is not started by default, because it cannot be kept on loopback: with
Ray 2.61 its GCS, raylet and worker gRPC servers listen on all interfaces (``::``) and its
runtime-env agent on the machine's address, whatever node address is given (measured;
``tests/test_backends.py`` checks it, so a Ray that fixes this fails that test and the
refusal can go).  ``address="local"`` is the explicit choice to accept that; the servers
then require a token made for the run and held only in the environment, and nothing is
written to ``~/.ray``.  Dask's ``LocalCluster`` listens on 127.0.0.1 only (tested).
"""
from __future__ import annotations

import contextlib
import os
import secrets
import shutil
import sys
import tempfile
from typing import Any, Callable, Iterable, Sequence

BACKENDS = ("loky", "dask", "ray")
#: how many times the items of a terminated loky pool are submitted again
LOST_WORKER_RETRIES = 2
#: Ray: retries of a task whose worker process died
RAY_MAX_RETRIES = 3


class EngineError(RuntimeError):
    """The execution engine could not run the work; the message says what to do."""


@contextlib.contextmanager
def _spawnable_path():
    """Hide Blender's script folders from ``sys.path`` while worker processes are spawned.

    Spawned processes start with this process's ``sys.path`` and re-run its main script;
    after ``import bpy`` that path holds ``bpy/<ver>/scripts/modules``, whose ``bpy`` package
    shadows the real module ("No module named '_bpy'") if the script imports bpy at the top.
    (Inside tasks, :func:`artuv_bench.solvers.blender._bpy` cleans the path itself.)
    """
    saved = list(sys.path)

    def blenders(p: str) -> bool:  # the same test as artuv_bench.solvers.blender._clean_inherited_path
        p = p.replace("\\", "/")
        return "/scripts/" in p and ("/bpy/" in p or "blender" in p.lower())

    sys.path[:] = [p for p in sys.path if not blenders(p)]
    try:
        yield
    finally:
        sys.path[:] = saved


def _call(fn: Callable, item: Any) -> Any:
    return fn(item)


def _indexed(fn: Callable, i: int, item: Any) -> tuple[int, Any]:
    return i, fn(item)


class Engine:
    """An open execution engine.  ``map`` may be called several times; ``close`` when done."""

    name = ""

    def __init__(self, jobs: int):
        if jobs < 1:
            raise EngineError(f"--jobs must be at least 1 (got {jobs})")
        self.jobs = jobs

    def map(self, fn: Callable, items: Sequence, on_done: Callable[[], None] | None = None) -> list:
        raise NotImplementedError

    def close(self) -> None:
        pass

    def describe(self) -> str:
        return self.name

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


class LokyEngine(Engine):
    name = "loky"

    def map(self, fn, items, on_done=None):
        items = list(items)
        done = on_done or (lambda: None)
        if self.jobs == 1:
            out = []
            for item in items:
                out.append(fn(item))
                done()
            return out
        from joblib import Parallel, delayed
        from joblib.externals.loky.process_executor import TerminatedWorkerError

        results: dict[int, Any] = {}
        for attempt in range(LOST_WORKER_RETRIES + 1):
            todo = [i for i in range(len(items)) if i not in results]
            if not todo:
                break
            par = Parallel(n_jobs=min(self.jobs, len(todo)), backend="loky", return_as="generator_unordered")
            try:
                for i, res in par(delayed(_indexed)(fn, i, items[i]) for i in todo):
                    results[i] = res
                    done()
            except TerminatedWorkerError as exc:
                if attempt == LOST_WORKER_RETRIES:
                    raise EngineError(f"a loky worker process died {attempt + 1} times while running "
                                      f"{len(todo)} item(s) ({str(exc).splitlines()[0][:200]}); finished work is "
                                      "kept: rerun the same command, with fewer --jobs if memory ran out") from None
        return [results[i] for i in range(len(items))]

    def describe(self):
        return f"loky ({self.jobs} job{'s' if self.jobs != 1 else ''})"


class DaskEngine(Engine):
    name = "dask"

    def __init__(self, jobs: int, scheduler: str | None = None):
        super().__init__(jobs)
        try:
            from distributed import Client, LocalCluster
        except ImportError:
            raise EngineError("--backend dask needs the distributed package: pip install 'dask[distributed]' "
                              "(or pip install 'artuv-bench[scale]')") from None
        self.cluster = None
        try:
            if scheduler:
                self.client = Client(scheduler)  # waits distributed.comm.timeouts.connect (30 s by default)
            else:
                with _spawnable_path():
                    self.cluster = LocalCluster(n_workers=jobs, threads_per_worker=1, processes=True,
                                                host="127.0.0.1", dashboard_address=None)
                self.client = Client(self.cluster)
        except (OSError, TimeoutError) as exc:
            if self.cluster is not None:
                self.cluster.close()
            where = f"the Dask scheduler at {scheduler}" if scheduler else "a local Dask cluster"
            raise EngineError(f"could not connect to {where} ({exc}); check the address "
                              "(dask scheduler prints it, e.g. tcp://10.0.0.5:8786)") from None
        self.scheduler = scheduler or self.cluster.scheduler_address

    def map(self, fn, items, on_done=None):
        from distributed import as_completed
        from distributed.scheduler import KilledWorker

        items = list(items)
        if not items:
            return []
        futures = self.client.map(_call, [fn] * len(items), items, pure=False)
        try:
            for fut in as_completed(futures):
                if fut.status == "error":
                    fut.result()  # raises the task's own exception
                if on_done:
                    on_done()
            return self.client.gather(futures)
        except KilledWorker as exc:
            raise EngineError(f"Dask workers died repeatedly running one task ({exc}); finished work is kept: "
                              "check the workers' logs (memory limit?) and rerun the same command") from None
        finally:
            self.client.cancel([f for f in futures if not f.done()])

    def close(self):
        self.client.close()
        if self.cluster is not None:
            self.cluster.close()

    def describe(self):
        n = len(self.client.scheduler_info(n_workers=-1).get("workers", {}))
        return f"dask ({self.scheduler}, {n} worker{'s' if n != 1 else ''})"


def _ray_env() -> None:
    """No usage reporting: a local Ray must not reach out to the network."""
    os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")


#: the ``address`` that starts a local Ray instance (Ray's own name for it)
RAY_LOCAL = "local"

RAY_LOCAL_REFUSED = (
    "--backend ray without --address does not start a local Ray instance: its gRPC servers listen on all "
    "network interfaces, not only 127.0.0.1 (docs/scaling.md). Use --backend loky or dask on one machine "
    "(loopback only), join a cluster with --address HOST:6379, or pass --address local to start a local "
    "instance anyway (it gets its own auth token and temp folder)")


def listening_sockets(pids: Iterable[int]) -> list[tuple[str, int, int]]:
    """``(ip, port, pid)`` of every TCP socket in LISTEN state owned by one of ``pids``."""
    import psutil

    pids = set(pids)
    return sorted((c.laddr.ip, c.laddr.port, c.pid) for c in psutil.net_connections(kind="tcp")
                  if c.status == psutil.CONN_LISTEN and c.pid in pids)


class RayEngine(Engine):
    name = "ray"

    def __init__(self, jobs: int, address: str | None = None):
        super().__init__(jobs)
        _ray_env()
        try:
            import ray
        except ImportError:
            raise EngineError("--backend ray needs the ray package: pip install ray "
                              "(or pip install 'artuv-bench[scale]')") from None
        self.ray = ray
        self.owned = False
        self.temp_dir: str | None = None
        self._saved_env: dict[str, str | None] = {}
        if not ray.is_initialized():
            if not address:
                raise EngineError(RAY_LOCAL_REFUSED)
            try:
                if address == RAY_LOCAL:
                    self._start_local(jobs)
                else:
                    ray.init(address=address, log_to_driver=False, configure_logging=False)
            except (ConnectionError, RuntimeError, ValueError) as exc:
                self._restore()
                where = f"the Ray cluster at {address}" if address != RAY_LOCAL else "a local Ray instance"
                raise EngineError(f"could not start or join {where} ({str(exc).splitlines()[0][:300]}); "
                                  "check the address (`ray start --head` prints it, e.g. 10.0.0.5:6379)") from None
            self.owned = True
        self.remote = ray.remote(num_cpus=1, max_retries=RAY_MAX_RETRIES, retry_exceptions=False)(_call)

    def _start_local(self, jobs: int) -> None:
        """A local instance whose files stay in a temp folder and whose token lives only in the
        environment of this process and its children (Ray would otherwise write ``~/.ray/auth_token``)."""
        self.temp_dir = tempfile.mkdtemp(prefix="artuv-ray-")
        for key, value in {"RAY_AUTH_TOKEN": secrets.token_hex(32), "RAY_AUTH_TOKEN_PATH": None}.items():
            self._saved_env[key] = os.environ.get(key)
            if value is None:
                os.environ.pop(key, None)
            else:
                os.environ[key] = value
        self.ray.init(address=RAY_LOCAL, num_cpus=jobs, include_dashboard=False, log_to_driver=False,
                      configure_logging=False, _node_ip_address="127.0.0.1", _temp_dir=self.temp_dir)

    def _restore(self) -> None:
        for key, value in self._saved_env.items():
            if value is None:
                os.environ.pop(key, None)
            else:
                os.environ[key] = value
        self._saved_env = {}
        if self.temp_dir:
            shutil.rmtree(self.temp_dir, ignore_errors=True)
            self.temp_dir = None

    def map(self, fn, items, on_done=None):
        ray = self.ray
        from ray.exceptions import RayError, RayTaskError, WorkerCrashedError

        items = list(items)
        if not items:
            return []
        fn_ref = ray.put(fn)
        refs = [self.remote.remote(fn_ref, item) for item in items]
        pending = list(refs)
        try:
            while pending:  # every finished task within a second at once: one pass over the list per wait
                ready, pending = ray.wait(pending, num_returns=len(pending), timeout=1.0, fetch_local=False)
                ray.get(ready)  # raises at the first failure
                for _ in ready:
                    if on_done:
                        on_done()
            return ray.get(refs)
        except RayTaskError as exc:
            cause = getattr(exc, "cause", None)
            if isinstance(cause, BaseException):
                raise cause from None
            raise
        except WorkerCrashedError:
            raise EngineError(f"a Ray worker process died {RAY_MAX_RETRIES + 1} times running one task; finished "
                              "work is kept: check `ray logs` (memory?) and rerun the same command") from None
        except RayError as exc:  # e.g. out of memory, a node lost for good
            first = (str(exc).strip().splitlines() or [""])[0][:300]
            raise EngineError(f"Ray could not run a task ({type(exc).__name__}: {first}); finished work is kept: "
                              "rerun the same command") from None
        finally:
            for r in pending:
                ray.cancel(r)

    def close(self):
        if self.owned:
            self.ray.shutdown()
            self._restore()

    def describe(self):
        cpus = int(self.ray.cluster_resources().get("CPU", 0))
        return f"ray ({cpus} CPU{'s' if cpus != 1 else ''})"


def check_engine(backend: str, jobs: int = 1, scheduler: str | None = None, address: str | None = None) -> None:
    """Refuse engine settings that do not go together, before anything starts."""
    if backend not in BACKENDS:
        raise EngineError(f"unknown backend {backend!r}: choose one of {', '.join(BACKENDS)}")
    if not isinstance(jobs, int) or jobs < 1:
        raise EngineError(f"--jobs must be at least 1 (got {jobs})")
    if scheduler and backend != "dask":
        raise EngineError("--scheduler is the address of a Dask scheduler: use it with --backend dask")
    if address and backend != "ray":
        raise EngineError("--address is the address of a Ray cluster: use it with --backend ray")


def open_engine(backend: str = "loky", jobs: int = 1, *, scheduler: str | None = None,
                address: str | None = None) -> Engine:
    """An engine to ``map`` over; close it (or use it as a context manager) when done."""
    check_engine(backend, jobs, scheduler, address)
    if backend == "dask":
        return DaskEngine(jobs, scheduler)
    if backend == "ray":
        return RayEngine(jobs, address)
    return LokyEngine(jobs)


def map_shards(fn: Callable, items: Iterable, backend: str = "loky", jobs: int = 1, *,
               scheduler: str | None = None, address: str | None = None,
               on_done: Callable[[], None] | None = None) -> list:
    """``[fn(item) for item in items]`` on ``backend``, in input order; ``on_done()`` after each item."""
    with open_engine(backend, jobs, scheduler=scheduler, address=address) as engine:
        return engine.map(fn, list(items), on_done)
