"""Containment of method code (writes outside the worker's temp folder, network, import-time code) and
safe checkpoints."""
import os
import pickle
import socket
import subprocess
import sys
import textwrap
from pathlib import Path

import pandas as pd
import pytest

from artuv_bench import sandbox
from artuv_bench.evaluation.benchmarks import custom
from artuv_bench.evaluation.evaluate import EvalConfig, evaluate
from artuv_bench.geometry.shapes import cylinder_three_islands
from artuv_bench.evaluation.worker import run_worker
from artuv_bench.io.writers import save

ROOT = Path(__file__).resolve().parent.parent
ABI = sandbox.landlock_abi()
needs_landlock = pytest.mark.skipif(ABI < 1, reason="no Landlock in this kernel: only the audit-hook fallback")
REFUSED = "wrote outside its temp folder (refused by the sandbox)"


@pytest.fixture(scope="module")
def bench(tmp_path_factory):
    root = tmp_path_factory.mktemp("sandbox-bench")
    save(cylinder_three_islands(8), root / "cyl.obj")
    return root


def run(bench, out, method, **kw):
    cfg = EvalConfig(method, custom(bench, protocol=kw.pop("protocol", "full")), None, out=out,
                     timeout=kw.pop("timeout", 60), **kw)
    rec = evaluate(cfg, progress=False)
    return rec, pd.read_parquet(rec["results"])


def worker(tmp_path, bench, method, protocol="full", **task):
    """One contained worker run, without the evaluation around it."""
    tmp = tmp_path / f"worker-{method.replace(':', '-')}"
    tmp.mkdir()
    task = {"mesh_path": str(bench / "cyl.obj"), "method": method, "protocol": protocol, "seams": "",
            "memory_mb": 8000, "out": str(tmp / "result.npz"), **task}
    return run_worker(task, 60), tmp


def test_landlock_is_enforced_on_this_kernel():
    d = sandbox.describe()
    if ABI < 1:
        assert d["mechanism"] == "audit" and not d["enforced"]
        pytest.skip("no Landlock here: containment is not enforced (recorded as such)")
    assert d["mechanism"] == "landlock" and d["enforced"] and d["landlock_abi"] == ABI
    assert d["network_restricted"] == (ABI >= 4)


def test_a_plugin_writing_at_import_time_is_refused_and_never_imported_here(bench, tmp_path, monkeypatch):
    site, sentinel = tmp_path / "site", tmp_path / "escaped-at-import.txt"
    site.mkdir()
    (site / "sbx_import_writer.py").write_text(f"open({str(sentinel)!r}, 'w').write('ran')\n"
                                               "from tests.plugins import Planar\n")
    monkeypatch.setenv("PYTHONPATH", str(site))  # the workers see it; this process never imports it
    rec, df = run(bench, tmp_path / "out", "sbx_import_writer:Planar")
    assert not sentinel.exists() and "sbx_import_writer" not in sys.modules
    assert rec["counts"] == {"ok": 0, "failed": 1, "skipped": 0}
    assert set(df.reason) == {"sandbox_write_refused"} and (df.status == "failed").all()
    assert REFUSED in df.detail.iloc[0] and str(sentinel) in df.detail.iloc[0]
    assert rec["method"]["error"].startswith("sandbox_write_refused") and rec["method"]["version"] == "unreadable"
    rec, _ = run(bench, tmp_path / "out", "sbx_import_writer:Planar")  # still broken: recorded again, not skipped
    assert rec["counts"]["failed"] == 1 and not sentinel.exists()


def test_a_method_writing_outside_while_unwrapping_is_refused(bench, tmp_path, monkeypatch):
    outside = tmp_path / "escaped-in-unwrap.txt"
    monkeypatch.setenv("ARTUV_TEST_OUTSIDE", str(outside))
    rec, df = run(bench, tmp_path / "out", "tests.plugins:WritesOutside")
    assert not outside.exists()
    assert set(df.reason) == {"sandbox_write_refused"} and rec["counts"]["failed"] == 1
    assert REFUSED in df.detail.iloc[0] and str(outside) in df.detail.iloc[0]
    assert rec["containment"]["mechanism"] in df.detail.iloc[0]  # the row says which containment refused it


def test_a_method_writing_inside_its_temp_folder_is_fine(bench, tmp_path):
    rec, df = run(bench, tmp_path / "out", "tests.plugins:WritesInside")
    assert rec["counts"]["ok"] == 1 and (df.status == "ok").all()
    assert rec["containment"] == sandbox.describe()


@needs_landlock
def test_an_external_command_writing_outside_is_refused(bench, tmp_path):
    outside = tmp_path / "escaped-from-cmd.txt"
    script = tmp_path / "cmd_writer.py"
    script.write_text(textwrap.dedent(f"""
        import shutil, sys
        open({str(outside)!r}, "w").write("escaped")
        shutil.copy(sys.argv[1], sys.argv[2])
    """))
    rec, df = run(bench, tmp_path / "out", "cmd", options={"cmd": f"{sys.executable} {script} {{input}} {{output}}"})
    assert not outside.exists()
    assert set(df.reason) == {"sandbox_write_refused"} and "Permission denied" in df.detail.iloc[0]
    assert REFUSED in df.detail.iloc[0]


@pytest.mark.skipif(ABI < 4, reason="Landlock ABI < 4 cannot restrict TCP")
def test_tcp_connections_are_refused(bench, tmp_path, monkeypatch):
    with socket.socket() as srv:
        srv.bind(("127.0.0.1", 0))
        srv.listen(1)
        monkeypatch.setenv("ARTUV_TEST_PORT", str(srv.getsockname()[1]))
        res, _ = worker(tmp_path, bench, "tests.plugins:PhonesHome")
    assert res["ok"] is False and res["reason"] == "sandbox_refused", res


def test_builtins_work_contained_and_the_seam_cache_is_written_before(bench, tmp_path):
    res, tmp = worker(tmp_path, bench, "xatlas")
    assert res["ok"] and res["containment"] == sandbox.describe()["mechanism"], res
    assert (tmp / "result.npz").is_file()
    cache = tmp_path / "_seams"  # outside the worker's temp folder: written by the trusted step
    res, _ = worker(tmp_path, bench, "blender-minstretch", protocol="full", needs_seams=True, seam_cache=str(cache))
    assert res["ok"] and res["seam_provider"] == "xatlas", res
    assert len(list((cache / "xatlas").glob("*.npz"))) == 1


def test_the_audit_fallback_refuses_python_writes(bench, tmp_path, monkeypatch):
    outside = tmp_path / "escaped-audit.txt"
    monkeypatch.setenv("ARTUV_TEST_OUTSIDE", str(outside))
    monkeypatch.setenv("ARTUV_BENCH_SANDBOX", "audit")
    assert sandbox.describe()["enforced"] is False and "not contained" in sandbox.describe()["description"]
    res, _ = worker(tmp_path, bench, "tests.plugins:WritesOutside")
    assert res["reason"] == "sandbox_write_refused" and "[audit]" in res["detail"] and not outside.exists()


def test_listing_methods_survives_a_plugin_that_crashes_at_import(tmp_path):
    site, sentinel = tmp_path / "site", tmp_path / "listing-ran-plugin.txt"
    dist = site / "sbxplugins-1.0.dist-info"
    dist.mkdir(parents=True)
    (dist / "METADATA").write_text("Metadata-Version: 2.1\nName: sbxplugins\nVersion: 1.0\n")
    (dist / "entry_points.txt").write_text("[artuv_bench.methods]\nsbx-crashy = sbx_crashy:Method\n"
                                           "sbx-fine = tests.plugins:Planar\n")
    (site / "sbx_crashy.py").write_text(textwrap.dedent(f"""
        import os, signal
        try:
            open({str(sentinel)!r}, "w").write("ran")
        except OSError:
            pass
        os.kill(os.getpid(), signal.SIGSEGV)
    """))
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(site), str(ROOT)])}
    proc = subprocess.run([sys.executable, "-m", "artuv_bench.cli", "methods"], capture_output=True, text=True,
                          env=env, timeout=120, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr[-2000:]
    lines = {ln.split()[0]: ln for ln in proc.stdout.splitlines() if ln.strip()}
    assert "xatlas" in lines and "planar" in lines
    assert "plugin failed to load: crashed" in lines["sbx-crashy"] and "SIGSEGV" in lines["sbx-crashy"]
    assert not sentinel.exists()  # nor did the listing process run it (it would have crashed, not exited 0)


# --- checkpoints ------------------------------------------------------------------------------------

class Evil:
    """Pickles to ``os.system("touch SENTINEL")``: runs on a plain ``pickle.load``."""

    def __init__(self, sentinel):
        self.sentinel = sentinel

    def __reduce__(self):
        return os.system, (f"touch {self.sentinel}",)


def test_checkpoint_round_trip_is_atomic(tmp_path):
    import torch

    from artuv_bench.models.checkpoint import load_checkpoint, save_checkpoint
    net = torch.nn.Linear(3, 2)
    opt = torch.optim.AdamW(net.parameters())
    net(torch.ones(1, 3)).sum().backward()
    opt.step()
    path = tmp_path / "ck" / "last.pt"
    state = {"model": net.state_dict(), "optimizer": opt.state_dict(), "step": 7, "name": "x", "lr": [1e-3, None]}
    save_checkpoint(path, state)
    save_checkpoint(path, {**state, "step": 8})  # overwrite in place
    back = load_checkpoint(path)
    assert back["step"] == 8 and back["lr"] == [1e-3, None] and torch.equal(back["model"]["weight"], net.weight)
    opt.load_state_dict(back["optimizer"])
    assert [p.name for p in path.parent.iterdir()] == ["last.pt"]  # no temp file left behind


def test_save_refuses_what_a_safe_load_could_not_read(tmp_path):
    import numpy as np

    from artuv_bench.models.checkpoint import CheckpointError, save_checkpoint
    with pytest.raises(CheckpointError, match=r"state\['a'\]\['b'\] is a numpy.ndarray.*torch.from_numpy"):
        save_checkpoint(tmp_path / "a.pt", {"a": {"b": np.zeros(2)}})
    with pytest.raises(CheckpointError, match="state_dict or plain fields"):
        save_checkpoint(tmp_path / "b.pt", {"opt": object()})
    with pytest.raises(CheckpointError, match="is a dict, not a list"):
        save_checkpoint(tmp_path / "c.pt", [1])
    assert not list(tmp_path.iterdir())


def test_unreadable_checkpoints_are_clear_errors(tmp_path):
    import torch

    from artuv_bench.models.checkpoint import CheckpointError, load_checkpoint, save_checkpoint
    save_checkpoint(tmp_path / "good.pt", {"w": torch.ones(1000)})
    data = (tmp_path / "good.pt").read_bytes()
    (tmp_path / "truncated.pt").write_bytes(data[: len(data) // 2])
    (tmp_path / "garbage.pt").write_bytes(bytes(range(256)) * 4)
    (tmp_path / "empty.pt").write_bytes(b"")
    torch.save([torch.ones(2)], tmp_path / "list.pt")
    cases = {"missing.pt": "not found", "empty.pt": "is empty", "truncated.pt": "truncated or corrupted",
             "garbage.pt": "not a readable torch checkpoint", "list.pt": "holds a list, not a dict", ".": "not a file"}
    for name, message in cases.items():
        with pytest.raises(CheckpointError, match=message):
            load_checkpoint(tmp_path / name)


@pytest.mark.filterwarnings("ignore:Detected pickle protocol")
def test_a_pickle_carrying_code_is_refused_and_its_code_never_runs(tmp_path):
    import torch

    from artuv_bench.models.checkpoint import CheckpointError, load_checkpoint
    sentinel = tmp_path / "code-ran"
    torch.save({"w": torch.ones(2), "payload": Evil(sentinel)}, tmp_path / "evil.pt")
    with pytest.raises(CheckpointError, match=r"refused: it carries Python objects or code \(posix.system\)"):
        load_checkpoint(tmp_path / "evil.pt")
    for protocol in (2, 4):  # plain pickles, as a hand-made "checkpoint" would be
        with open(tmp_path / f"evil{protocol}.pkl", "wb") as f:
            pickle.dump({"payload": Evil(sentinel)}, f, protocol=protocol)
        with pytest.raises(CheckpointError, match="refused|nothing from it was run"):
            load_checkpoint(tmp_path / f"evil{protocol}.pkl")
    assert not sentinel.exists()
