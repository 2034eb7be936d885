"""Evaluation end to end on a custom benchmark built in code: results, skipping, containment."""
import sys
import textwrap

import numpy as np
import pandas as pd
import pytest

from artuv_bench.evaluation.benchmarks import custom
from artuv_bench.evaluation.evaluate import ALL_METRICS, EvalConfig, evaluate
from artuv_bench.geometry.shapes import bent_strip, cylinder_three_islands
from artuv_bench.io.writers import save


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    root = tmp_path_factory.mktemp("bench")
    save(cylinder_three_islands(16), root / "cyl.obj")
    save(bent_strip(), root / "strip.glb")
    return root


def run(folder, out, method, protocol="full", **kw):
    cfg = EvalConfig(method, custom(folder, protocol=protocol), None, out=out, timeout=kw.pop("timeout", 120), **kw)
    rec = evaluate(cfg, progress=False)
    return rec, pd.read_parquet(rec["results"])


def test_results_are_long_format_with_a_run_record(folder, tmp_path):
    rec, df = run(folder, tmp_path, "xatlas")
    assert rec["counts"] == {"ok": 2, "failed": 0, "skipped": 0}
    assert set(df.columns) >= {"method", "method_version", "benchmark", "benchmark_version", "mesh", "metric", "value"}
    assert set(df.mesh) == {"cyl", "strip"} and (df.status == "ok").all()
    assert set(df.metric) <= set(ALL_METRICS)
    v = df.set_index(["mesh", "metric"]).value
    assert 0 < v["cyl", "utilization"] <= 100 and v["cyl", "runtime_s"] > 0 and v["cyl", "fragments"] >= 1
    assert v["strip", "flipped_pct"] == 0
    assert rec["versions"]["xatlas"] and rec["benchmark"]["mesh_sha256"]["cyl"]
    assert rec["packer"]["packer"] == "xatlas"
    assert (tmp_path / "runs").is_dir() and len(list((tmp_path / "runs").glob("*.json"))) == 1
    uv = list((tmp_path / "custom" / "xatlas").glob("*/_uv/cyl.npz"))
    assert uv  # every number can be recomputed from the saved UVs
    rec2, _ = run(folder, tmp_path, "xatlas")
    assert rec2["counts"] == {"ok": 0, "failed": 0, "skipped": 2}


def test_given_seams_protocol_uses_the_artist_charts(folder, tmp_path):
    rec, df = run(folder, tmp_path, "blender-minstretch", protocol="given_seams")
    assert rec["counts"]["ok"] == 2
    v = df.set_index(["mesh", "metric"]).value
    assert v["cyl", "fragments"] == 3 and set(df.seam_provider) == {"artist"}
    assert 0 < v["cyl", "ssim_artist"] <= 1
    _, art = run(folder, tmp_path, "artist", protocol="given_seams")
    a = art.set_index(["mesh", "metric"]).value
    assert a["cyl", "ssim_artist"] == pytest.approx(1.0) and a["cyl", "l1_artist"] == pytest.approx(0.0, abs=1e-9)
    assert a["cyl", "ssim_artist_oriented"] == pytest.approx(1.0) and a["cyl", "ssim_artist_placed"] == pytest.approx(1.0)
    assert 0 < v["cyl", "ssim_artist_oriented"] <= v["cyl", "ssim_artist"] + 1e-9


def test_seam_methods_on_a_full_benchmark_take_a_declared_provider(folder, tmp_path):
    _, df = run(folder, tmp_path, "igl-lscm")
    assert set(df.seam_provider) == {"xatlas"}
    v = df.set_index(["mesh", "metric"]).value
    # the pipeline's total time includes the seams it needed
    assert v["cyl", "runtime_total_s"] == pytest.approx(v["cyl", "runtime_s"] + v["cyl", "seam_seconds"])
    assert v["cyl", "seam_seconds"] > 0
    _, df = run(folder, tmp_path / "b", "igl-lscm", seams="blender-smart")
    assert set(df.seam_provider) == {"blender-smart"}


@pytest.mark.parametrize("plugin,reason", [
    ("tests.plugins:Crash", "crashed"), ("tests.plugins:NaNs", "nan_uv"), ("tests.plugins:Garbage", "bad_output"),
])
def test_misbehaving_methods_become_failure_rows(folder, tmp_path, plugin, reason):
    rec, df = run(folder, tmp_path, plugin)
    assert rec["counts"] == {"ok": 0, "failed": 2, "skipped": 0}
    assert set(df.reason) == {reason} and (df.status == "failed").all()


def test_a_hanging_method_is_killed_at_the_timeout(folder, tmp_path):
    rec, df = run(folder, tmp_path, "tests.plugins:Hang", timeout=5)
    assert set(df.reason) == {"timeout"} and rec["counts"]["failed"] == 2


def test_a_memory_hog_is_stopped_by_the_limit(folder, tmp_path):
    rec, df = run(folder, tmp_path, "tests.plugins:Hog", memory_mb=3000)
    assert set(df.reason) == {"memory_limit"}


def test_external_command_method(folder, tmp_path):
    script = tmp_path / "planar.py"
    script.write_text(textwrap.dedent("""
        import sys
        src, dst = sys.argv[1], sys.argv[2]
        v, f = [], []
        for line in open(src):
            p = line.split()
            if p and p[0] == "v": v.append(p[1:4])
            if p and p[0] == "f": f.append(p[1:4])
        with open(dst, "w") as out:
            for x in v: out.write("v %s %s %s\\n" % tuple(x))
            for x in v: out.write("vt %s %s\\n" % (x[0], x[2]))
            for a, b, c in f: out.write("f %s/%s %s/%s %s/%s\\n" % (a, a, b, b, c, c))
    """))
    rec, df = run(folder, tmp_path, "cmd", options={"cmd": f"{sys.executable} {script} {{input}} {{output}}"})
    assert rec["counts"]["ok"] == 2
    bad, df2 = run(folder, tmp_path / "bad", "cmd", options={"cmd": f"{sys.executable} -c 'import sys; sys.exit(3)' {{input}} {{output}}"})
    assert set(df2.reason) == {"cmd_failed"}


def test_entry_point_plugins_are_found(folder, tmp_path, monkeypatch):
    site = tmp_path / "site"
    dist = site / "fakeunwrap-1.0.dist-info"
    dist.mkdir(parents=True)
    (dist / "METADATA").write_text("Metadata-Version: 2.1\nName: fakeunwrap\nVersion: 1.0\n")
    (dist / "entry_points.txt").write_text("[artuv_bench.methods]\nfake-planar = tests.plugins:Planar\n")
    monkeypatch.syspath_prepend(str(site))
    monkeypatch.setenv("PYTHONPATH", str(site))
    from artuv_bench.evaluation.catalog import method_infos
    assert "planar" in {m.name for m in method_infos()}
    rec, df = run(folder, tmp_path / "ep", "fake-planar")
    assert rec["counts"]["ok"] == 2


def test_packing_keeps_mirrored_and_tiny_charts_apart():
    from artuv_bench.metrics import compute_metrics
    from artuv_bench.geometry.mesh import Mesh
    from artuv_bench.evaluation.packer import PackSettings, pack
    from artuv_bench.geometry.shapes import grid
    P, F = grid(2)
    charts, faces = [], []
    for k in range(40):  # 40 tiny charts (1e-4 wide), every other one mirrored
        uv = P * 1e-4 + [k * 2e-4, 0]
        if k % 2:
            uv = uv * [-1, 1] + [2 * (k * 2e-4) + 1e-4, 0]
        charts.append(uv)
        faces.append(F + 9 * k)
    UV, FF = np.concatenate(charts), np.concatenate(faces)
    V = np.c_[UV * 1e4, np.zeros(len(UV))]
    mesh = Mesh(V, FF, UV, FF)
    for packer in ("xatlas", "blender-concave"):
        packed, _ = pack(mesh, PackSettings(packer=packer))
        m = compute_metrics(packed, names=["overlap_pct", "fragments", "utilization"])
        assert m["overlap_pct"] == 0 and m["fragments"] == 40, packer
        assert 20 < m["utilization"] <= 100
        assert packed.UV.min() >= -1e-9 and packed.UV.max() <= 1 + 1e-9


def test_retry_failed_recomputes_only_failures(folder, tmp_path):
    rec, _ = run(folder, tmp_path, "tests.plugins:NaNs")
    assert rec["counts"]["failed"] == 2
    rec, _ = run(folder, tmp_path, "tests.plugins:NaNs", retry_failed=("timeout",))
    assert rec["counts"] == {"ok": 0, "failed": 0, "skipped": 2}
    rec, _ = run(folder, tmp_path, "tests.plugins:NaNs", retry_failed=("nan_uv",))
    assert rec["counts"] == {"ok": 0, "failed": 2, "skipped": 0}


def test_two_jobs_with_blenders_packer_exit_cleanly(folder, tmp_path):
    """Blender's packer is not thread-safe: two jobs used to crash the evaluating process."""
    import subprocess
    for k in range(4):
        save(bent_strip(8 + k, 3), tmp_path / "m" / f"s{k}.glb")
    proc = subprocess.run([sys.executable, "-m", "artuv_bench.cli", "evaluate", "--method", "igl-lscm",
                           "--benchmark", "custom", "--folder", str(tmp_path / "m"), "--protocol", "given_seams",
                           "--packer", "blender-concave", "--jobs", "2", "--out", str(tmp_path / "r"), "--quiet"],
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "4 ok, 0 failed" in proc.stdout


def test_seam_cache_lands_in_a_relative_results_folder(folder, tmp_path, monkeypatch):
    """Workers run in their own temp folder: a relative --out must still get its seam cache."""
    monkeypatch.chdir(tmp_path)
    from pathlib import Path
    rec, df = run(folder, Path("rel-results"), "igl-lscm")
    assert (df.status == "ok").all()
    cached = list((tmp_path / "rel-results" / "_seams" / "xatlas").glob("*.npz"))
    assert len(cached) == 2


def test_a_plugin_module_in_the_current_folder_is_found_by_the_worker(folder, tmp_path, monkeypatch):
    # a user's mymethod.py beside their shell, not installed: the worker runs in a temp folder
    # but imports from the folder the evaluation was started in
    work = tmp_path / "work"
    work.mkdir()
    (work / "mymethod_local.py").write_text(textwrap.dedent('''
        import numpy as np
        from artuv_bench.methods import MethodInfo
        from artuv_bench.geometry.mesh import Mesh

        class Mine:
            info = MethodInfo("mine", "7", False, "a user's method", "MIT")

            def unwrap(self, mesh, seams=None):
                C = mesh.V - mesh.V.mean(0)
                _, _, vt = np.linalg.svd(C, full_matrices=False)
                return Mesh(mesh.V, mesh.F, C @ vt[:2].T, mesh.F)
    '''))
    monkeypatch.chdir(work)
    rec, df = run(folder, tmp_path / "res", "mymethod_local:Mine")
    assert rec["counts"]["ok"] == 2, df[df.status != "ok"][["reason", "detail"]].to_dict("records")
    assert set(df.method_version) == {"7"}


def test_seam_providers_are_evaluated_like_methods_through_the_results_folder(folder, tmp_path):
    rec, df = run(folder, tmp_path, "seams:xatlas", protocol="given_seams")
    assert rec["counts"]["ok"] == 2 and rec["method"]["version"] == "0.0.11"
    v = df.set_index(["mesh", "metric"]).value
    assert 0 <= v["cyl", "seam_precision"] <= 1 and 0 <= v["cyl", "seam_recall"] <= 1
    assert v["cyl", "charts_artist"] == 3 and v["cyl", "seam_seconds"] >= 0
    assert set(df.seam_provider) == {"xatlas"}
    assert (tmp_path / "runs").is_dir() and list(tmp_path.glob("custom/seams:xatlas/*/_run.json"))
    # VSA repairs its cut: every chart is a disk
    _, art = run(folder, tmp_path / "b", "seams:vsa", protocol="given_seams")
    assert set(art.set_index(["mesh", "metric"]).value.loc[:, "all_disks"]) == {1.0}
    with pytest.raises(ValueError, match="built-in provider"):
        run(folder, tmp_path / "c", "seams:nonsense", protocol="given_seams")
    # the leaderboard writes seams.md from these entries and keeps them out of the method tables
    from artuv_bench.publish.leaderboard import build
    run(folder, tmp_path, "xatlas", protocol="given_seams")
    written = build(tmp_path, tmp_path / "lb", report=False)
    md = written["seams"].read_text()
    assert "| 1 | xatlas | 0.0.11 | 2 / 0 |" in md and "seams:" not in written["custom"].read_text().split("## Provenance")[0]


#: installed in every process of the evaluation below (``sitecustomize``): logs each call of the mesh
#: loader and of the file hash, with the process id, to ``$ARTUV_TEST_READ_LOG``
_COUNT_READS = '''
import importlib.abc, importlib.machinery, os, sys

def _wrap(module, attr, kind):
    fn = getattr(module, attr)
    def logged(path, *a, **kw):
        with open(os.environ["ARTUV_TEST_READ_LOG"], "a") as fh:
            fh.write(f"{os.getpid()} {kind} {os.path.basename(str(path))}\\n")
        return fn(path, *a, **kw)
    setattr(module, attr, logged)

class _Finder(importlib.abc.MetaPathFinder):
    targets = {"artuv_bench.io.loaders": ("load_object", "load"), "artuv_bench.io.store": ("sha256_file", "hash")}

    def find_spec(self, name, path, target=None):
        if name not in self.targets:
            return None
        spec = importlib.machinery.PathFinder.find_spec(name, path)
        run = spec.loader.exec_module
        def exec_module(module):
            run(module)
            _wrap(module, *self.targets[name])
        spec.loader.exec_module = exec_module
        return spec

sys.meta_path.insert(0, _Finder())
'''


def test_each_process_reads_each_mesh_once(folder, tmp_path):
    """One evaluation reads a mesh file once per process: the evaluating process hashes it (the
    custom benchmark and its validation share that read), the worker loads it (the seam cache takes
    the validated hash instead of hashing again), the packing process loads it."""
    import os
    import subprocess
    from collections import Counter

    hook = tmp_path / "hook"
    hook.mkdir()
    (hook / "sitecustomize.py").write_text(_COUNT_READS)
    log = tmp_path / "reads.log"
    code = textwrap.dedent(f"""
        from pathlib import Path
        from artuv_bench.evaluation.benchmarks import custom
        from artuv_bench.evaluation.evaluate import EvalConfig, evaluate
        for method in ("igl-lscm", "xatlas"):  # igl-lscm needs seams: the worker's seam cache is keyed by the hash
            rec = evaluate(EvalConfig(method, custom({str(folder)!r}, protocol="given_seams"), None,
                                      out=Path({str(tmp_path / "res")!r}) / method, timeout=120), progress=False)
            assert rec["counts"]["ok"] == 2, rec["counts"]
            print("EVAL", method, flush=True)
    """)
    env = {**os.environ, "ARTUV_TEST_READ_LOG": str(log),
           "PYTHONPATH": os.pathsep.join([str(hook), os.environ.get("PYTHONPATH", "")])}
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr[-2000:]
    rows = [line.split() for line in log.read_text().splitlines()]
    meshes = [r for r in rows if r[2] in ("cyl.obj", "strip.glb")]
    per_process = Counter((pid, name) for pid, _kind, name in meshes)
    assert per_process and max(per_process.values()) == 1, sorted(per_process.items())
    kinds = Counter(kind for _pid, kind, _name in meshes)
    # per mesh: 1 hash (evaluating process, both evaluations), and per evaluation 1 worker load + 1 packing load
    assert kinds == {"hash": 2, "load": 2 * 2 * 2}, kinds
    hashing = {pid for pid, kind, _ in meshes if kind == "hash"}
    assert len(hashing) == 1 and not hashing & {pid for pid, kind, _ in meshes if kind == "load"}
