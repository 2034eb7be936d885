"""Execution engines: loky, a real Dask LocalCluster and a local Ray instance on loopback give the
same tables as one job; a lost worker's shard is redone; bad engine settings are refused."""
import os
import subprocess
import sys
from pathlib import Path

import pandas as pd
import pyarrow.parquet as pq
import pytest

from artuv_bench.execution import EngineError, check_engine, map_shards
from test_curate import tables

ROOT = Path(__file__).resolve().parent.parent
RUN_METRICS_VARY = {"runtime_s", "runtime_total_s", "load_seconds", "seam_seconds", "peak_memory_mb", "pack_seconds",
                    "metrics_seconds"}

distributed = pytest.importorskip("distributed")
ray = pytest.importorskip("ray")


# fixtures ``corpus``, ``small_cfg`` and ``reference`` (the one-job curation, ``(out, summary)``): conftest.py


@pytest.fixture(scope="module")
def dask_scheduler():
    """``--backend dask`` alone: the engine starts a real Dask LocalCluster on 127.0.0.1 with two
    single-threaded worker processes (bpy is not thread-safe); the tests then use it by address."""
    from artuv_bench.execution import open_engine

    engine = open_engine("dask", 2)
    assert engine.scheduler.startswith("tcp://127.0.0.1:") and engine.describe().endswith("2 workers)")
    yield engine.scheduler
    engine.close()


@pytest.fixture(scope="module")
def ray_session():
    """``--backend ray --address local``: the engine starts a local Ray instance (two CPUs, no dashboard,
    no usage reporting) and keeps it for the module; the engines opened by the tests reuse it."""
    from artuv_bench.execution import open_engine

    engine = open_engine("ray", 2, address="local")
    assert engine.owned and engine.describe() == "ray (2 CPUs)"
    yield ray.get_runtime_context().gcs_address
    engine.close()
    assert not ray.is_initialized()


def rows(out: Path) -> dict[str, pd.DataFrame]:
    """Every stage's rows read with pyarrow, sorted by their key."""
    keys = {"sources": "object_id", "ingest": "object_id"}
    return {p.name: pq.read_table(p).to_pandas().sort_values(keys.get(p.name, "island_id"), ignore_index=True)
            for p in sorted(out.iterdir()) if p.is_dir() and list(p.glob("part-*.parquet"))}


def assert_same_tables(out: Path, ref: Path) -> None:
    got, want = rows(out), rows(ref)
    assert got.keys() == want.keys()
    for name in want:
        key = "object_id" if name in ("sources", "ingest") else "island_id"
        assert not got[name][key].duplicated().any(), name
        pd.testing.assert_frame_equal(got[name], want[name], check_exact=True, obj=name)
    assert tables(out) == tables(ref)  # and byte-identical Parquet files


def worker_pids(out: Path, stage: str = "unwrap") -> set[int]:
    import json
    return {json.loads(p.read_text())["stats"]["pid"] for p in (out / stage / "_markers").glob("*.json")}


def test_cli_uses_an_existing_dask_scheduler_and_ray_cluster(reference, corpus, small_cfg, tmp_path,
                                                             dask_scheduler, ray_session, capsys):
    """Same rows, values and bytes as loky with one job (two jobs: test_curate.py) with
    --backend dask --scheduler ADDRESS (driven from this process) and --backend ray --address ADDRESS
    (from a new driver process: this one already holds a Ray session)."""
    import json

    from artuv_bench.cli import main
    from artuv_bench.config import load_config

    toml = tmp_path / "small.toml"
    toml.write_text("[run]\nshard_size = 3\n[score]\nresolution = 96\n")
    assert load_config(toml) == small_cfg
    args = ["curate", str(corpus), "--config", str(toml), "--quiet"]
    assert main([*args, "--out", str(tmp_path / "dask"), "--backend", "dask", "--scheduler", dask_scheduler]) == 0
    assert_same_tables(tmp_path / "dask", reference[0])
    assert worker_pids(tmp_path / "dask") and os.getpid() not in worker_pids(tmp_path / "dask")
    assert json.loads((tmp_path / "dask" / "run.json").read_text())["engine"].startswith(f"dask ({dask_scheduler}")
    env = {**os.environ, "RAY_USAGE_STATS_ENABLED": "0"}
    proc = subprocess.run([sys.executable, "-m", "artuv_bench.cli", *args, "--out", str(tmp_path / "ray"),
                           "--backend", "ray", "--address", ray_session], capture_output=True, text=True,
                          timeout=300, env=env, cwd=ROOT)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert_same_tables(tmp_path / "ray", reference[0])
    assert json.loads((tmp_path / "ray" / "run.json").read_text())["engine"] == "ray (2 CPUs)"
    assert ray.is_initialized()  # the other driver left this session alone
    capsys.readouterr()


@pytest.mark.parametrize("backend", ["loky", "dask", "ray"])
def test_a_lost_worker_means_its_item_is_redone(backend, tmp_path, dask_scheduler, ray_session):
    """The worker running item 2 is SIGKILLed on the first attempt; the engine runs it again."""
    flag = tmp_path / "killed-once"

    def task(i):  # a local function: shipped by value to every engine
        import os
        import signal
        import time
        if i == 2 and not flag.exists():
            flag.write_text(str(os.getpid()))
            os.kill(os.getpid(), signal.SIGKILL)
        time.sleep(0.05)
        return i * i, os.getpid()

    kw = {"scheduler": dask_scheduler} if backend == "dask" else {}
    res = map_shards(task, range(6), backend=backend, jobs=2, **kw)
    assert [r[0] for r in res] == [i * i for i in range(6)]
    assert flag.exists() and res[2][1] != int(flag.read_text())


def test_results_come_back_in_input_order_whatever_finishes_first(dask_scheduler, ray_session):
    def slow_first(i):
        import time
        time.sleep(0.3 if i == 0 else 0.0)
        return i

    for backend in ("loky", "dask", "ray"):
        kw = {"scheduler": dask_scheduler} if backend == "dask" else {}
        assert map_shards(slow_first, range(5), backend=backend, jobs=2, **kw) == list(range(5)), backend


def test_a_task_error_reaches_the_caller_as_itself(dask_scheduler, ray_session):
    from artuv_bench.io.store import StoreError

    def fail(i):
        from artuv_bench.io.store import StoreError
        if i == 1:
            raise StoreError("disk trouble: do this")
        return i

    for backend in ("loky", "dask", "ray"):
        kw = {"scheduler": dask_scheduler} if backend == "dask" else {}
        with pytest.raises(StoreError, match="disk trouble: do this"):
            map_shards(fail, range(3), backend=backend, jobs=2, **kw)


def test_bad_engine_settings_are_refused_with_a_clear_error(corpus, tmp_path, capsys):
    import dask

    from artuv_bench.cli import main

    for args, msg in [(dict(backend="mpi"), "unknown backend"), (dict(backend="loky", scheduler="tcp://x:1"),
                      "--backend dask"), (dict(backend="dask", address="x:1"), "--backend ray"),
                      (dict(backend="loky", jobs=0), "at least 1")]:
        with pytest.raises(EngineError, match=msg):
            check_engine(**args)
    assert main(["curate", "--out", str(tmp_path / "o"), "--backend", "loky", "--scheduler", "tcp://1.2.3.4:1"]) == 2
    err = capsys.readouterr().err
    assert "use it with --backend dask" in err and "Traceback" not in err and len(err.strip().splitlines()) == 1
    with dask.config.set({"distributed.comm.timeouts.connect": "2s"}):
        assert main(["curate", str(corpus), "--out", str(tmp_path / "o2"), "--backend", "dask",
                     "--scheduler", "tcp://127.0.0.1:9", "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "could not connect to the Dask scheduler at tcp://127.0.0.1:9" in err and "Traceback" not in err


def test_evaluation_rows_are_identical_on_every_engine(tmp_path, dask_scheduler, ray_session):
    """Per-mesh tasks on each engine (each still unwrapping in its own contained subprocess); the default
    path with two jobs is tested in test_evaluate.  Timing metrics differ run to run and are left out."""
    from artuv_bench.evaluation.benchmarks import custom
    from artuv_bench.evaluation.evaluate import EvalConfig, evaluate
    from artuv_bench.geometry.shapes import cylinder_three_islands
    from artuv_bench.io.writers import save

    folder = tmp_path / "m"
    save(cylinder_three_islands(16), folder / "cyl.obj")
    runs = {"loky-1": dict(), "dask": dict(backend="dask", scheduler=dask_scheduler),
            "ray": dict(backend="ray", jobs=2)}
    got = {}
    for name, kw in runs.items():
        cfg = EvalConfig("igl-lscm", custom(folder, protocol="given_seams"), None, out=tmp_path / name,
                         timeout=120, **kw)
        rec = evaluate(cfg, progress=False)
        assert rec["counts"] == {"ok": 1, "failed": 0, "skipped": 0}, name
        df = pd.read_parquet(rec["results"])
        df = df[~df.metric.isin(RUN_METRICS_VARY)].sort_values(["mesh", "metric"], ignore_index=True)
        got[name] = df
        assert list((tmp_path / name).glob("custom/igl-lscm/*/_uv/cyl.npz"))
    assert len(got["loky-1"]) > 10
    for name, df in got.items():
        pd.testing.assert_frame_equal(df, got["loky-1"], check_exact=True, obj=name)


SOCKETS_OF_A_LOCAL_ENGINE = """
import json, os, sys, psutil
from artuv_bench.execution import EngineError, listening_sockets, open_engine
backend = sys.argv[1]
out = {}
if backend == "ray":
    try:
        open_engine("ray", 1)
    except EngineError as exc:
        out["refused"] = str(exc)
engine = open_engine(backend, 2, address="local" if backend == "ray" else None)
assert engine.map(abs, [-1, -2, -3]) == [1, 2, 3]
me = psutil.Process()
out["sockets"] = listening_sockets([me.pid] + [p.pid for p in me.children(recursive=True)])
out["temp_dir"] = getattr(engine, "temp_dir", None)
engine.close()
out["token_after_close"] = os.environ.get("RAY_AUTH_TOKEN")
print(json.dumps(out))
"""


def _local_engine_sockets(backend: str, home: Path) -> dict:
    import json

    env = {**os.environ, "HOME": str(home), "RAY_USAGE_STATS_ENABLED": "0"}
    env.pop("RAY_AUTH_TOKEN", None)
    proc = subprocess.run([sys.executable, "-c", SOCKETS_OF_A_LOCAL_ENGINE, backend], capture_output=True,
                          text=True, timeout=300, env=env, cwd=ROOT)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return json.loads(proc.stdout.strip().splitlines()[-1])


LOOPBACK = ("127.0.0.1", "::1")


def test_a_local_dask_cluster_listens_on_loopback_only(tmp_path):
    """Every listening socket of the driver and its local cluster (scheduler, nanny and worker
    processes) is bound to 127.0.0.1."""
    got = _local_engine_sockets("dask", tmp_path)
    assert got["sockets"], "the scheduler listens somewhere"
    assert all(ip in LOOPBACK for ip, _port, _pid in got["sockets"]), got["sockets"]


def test_a_local_ray_is_started_only_when_asked_and_leaves_nothing_behind(tmp_path):
    """Ray's servers cannot be kept on loopback (this Ray binds its gRPC servers to every interface
    whatever node address it is given), so ``--backend ray`` alone refuses to start one, and
    ``--address local`` starts one whose token and files stay out of ``~/.ray`` and are gone after.
    The last assertion records the reason for the refusal: when a Ray release keeps every server on
    loopback it fails, and the refusal can be lifted."""
    got = _local_engine_sockets("ray", tmp_path)
    assert "--address local" in got["refused"] and "all network interfaces" in got["refused"]
    assert list(tmp_path.iterdir()) == []           # no ~/.ray/auth_token, nothing else in HOME
    assert got["temp_dir"] and not Path(got["temp_dir"]).exists()
    assert got["token_after_close"] is None
    assert any(ip not in LOOPBACK for ip, _port, _pid in got["sockets"]), got["sockets"]


def test_the_cli_refuses_a_local_ray_without_address_local(corpus, tmp_path):
    """From a new driver (this process may hold the module's Ray session, which would be reused)."""
    env = {**os.environ, "HOME": str(tmp_path), "RAY_USAGE_STATS_ENABLED": "0"}
    proc = subprocess.run([sys.executable, "-m", "artuv_bench.cli", "curate", str(corpus), "--out",
                           str(tmp_path / "o"), "--backend", "ray", "--quiet"], capture_output=True, text=True,
                          timeout=300, env=env, cwd=ROOT)
    assert proc.returncode == 2, proc.stderr[-3000:]
    assert "--address local" in proc.stderr and "Traceback" not in proc.stderr
    assert not (tmp_path / ".ray").exists()
