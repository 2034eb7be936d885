"""The core path without the heavy extras: an environment with no bpy, torch, torch-geometric,
pymeshlab, Dask or Ray evaluates xatlas on a mesh and builds a leaderboard; what needs an extra
fails naming it.

The environment is a real virtual environment (``python -m venv --without-pip``) whose
site-packages links every package of this one except the extras' (and the editable install of
this project, which goes on ``PYTHONPATH`` instead), so ``import bpy`` fails there exactly as on
a machine where it was never installed, in the evaluation's worker processes too.
"""
import os
import subprocess
import sys
import sysconfig
from pathlib import Path

import pyarrow.parquet as pq
import pytest

ROOT = Path(__file__).resolve().parent.parent
#: top-level names of what the extras install (packages, their metadata and bundled libraries)
HEAVY = ("bpy", "torch", "torchgen", "functorch", "torch_geometric", "pymeshlab", "dask", "distributed", "ray")


def _is_heavy(name: str) -> bool:
    base = name.split("-")[0].split(".")[0].lower()
    return base in HEAVY or name.startswith(("__editable__", "artuv_bench")) or base in ("torch_geometric",)


@pytest.fixture(scope="module")
def core_env(tmp_path_factory):
    """``(python, env)`` of a venv without the extras."""
    root = tmp_path_factory.mktemp("core-env")
    venv = root / "venv"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(venv)], check=True)
    site = Path(sysconfig.get_paths()["purelib"])
    target = next((venv / "lib").glob("python*/site-packages"))
    linked = 0
    for entry in site.iterdir():
        if _is_heavy(entry.name) or entry.name.endswith(".pth"):
            continue
        (target / entry.name).symlink_to(entry, target_is_directory=entry.is_dir())
        linked += 1
    assert linked > 20
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    env.update(PYTHONPATH=str(ROOT), ARTUV_BENCH_SANDBOX="off")  # the links point outside this venv
    return str(venv / "bin" / "python"), env


def run(core_env, *args, cwd=None, timeout=600):
    python, env = core_env
    return subprocess.run([python, *args], env=env, cwd=cwd, capture_output=True, text=True, timeout=timeout)


def test_the_environment_really_lacks_the_extras(core_env):
    for mod in ("bpy", "torch", "torch_geometric", "pymeshlab", "distributed", "ray"):
        r = run(core_env, "-c", f"import {mod}")
        assert r.returncode != 0 and "ModuleNotFoundError" in r.stderr, (mod, r.stderr[-300:])
    r = run(core_env, "-c", "import artuv_bench, xatlas, igl, trimesh, shapely; print(artuv_bench.__file__)")
    assert r.returncode == 0 and str(ROOT) in r.stdout, r.stderr[-1000:]


def test_core_path_evaluates_xatlas_and_builds_a_leaderboard(core_env, tmp_path):
    from artuv_bench.geometry.shapes import cylinder_three_islands
    from artuv_bench.io.writers import save

    save(cylinder_three_islands(16), tmp_path / "meshes" / "cyl.obj")
    cli = ["-m", "artuv_bench.cli"]
    r = run(core_env, *cli, "evaluate", "--method", "xatlas", "--benchmark", "custom", "--folder",
            str(tmp_path / "meshes"), "--out", str(tmp_path / "results"), "--quiet", cwd=tmp_path)
    assert r.returncode == 0, r.stderr[-2000:]
    [part] = (tmp_path / "results" / "custom" / "xatlas").rglob("cyl.parquet")
    rows = pq.read_table(part).to_pandas()
    assert set(rows["status"]) == {"ok"}
    assert 0 < rows.set_index("metric").loc["utilization", "value"] <= 100   # percent
    # a method that needs Blender: a failure row naming the extra, not a crash
    r = run(core_env, *cli, "evaluate", "--method", "blender-smart", "--benchmark", "custom", "--folder",
            str(tmp_path / "meshes"), "--out", str(tmp_path / "results"), "--quiet", cwd=tmp_path)
    assert r.returncode == 1 and "0 ok, 1 failed" in r.stdout, r.stderr[-2000:]   # 1: a mesh failed
    [part] = (tmp_path / "results" / "custom" / "blender-smart").rglob("cyl.parquet")
    failed = pq.read_table(part).to_pandas()
    assert set(failed["reason"]) == {"missing_extra"} and "artuv-bench[blender]" in failed["detail"].iloc[0]
    r = run(core_env, *cli, "leaderboard", "--results", str(tmp_path / "results"), "--out", str(tmp_path / "lb"),
            cwd=tmp_path)
    assert r.returncode == 0, r.stderr[-2000:]
    table = (tmp_path / "lb" / "custom.md").read_text()
    assert "xatlas" in table and "missing_extra" in table
    assert (tmp_path / "lb" / "report" / "index.html").is_file()


def test_what_needs_an_extra_says_which(core_env, tmp_path):
    cli = ["-m", "artuv_bench.cli"]
    r = run(core_env, *cli, "curate", "--out", str(tmp_path / "run"), cwd=tmp_path)
    assert r.returncode != 0 and "pip install 'artuv-bench[blender]'" in r.stderr, r.stderr[-2000:]
    r = run(core_env, "-c", "from artuv_bench.models.artuv.model import ArtUVNet", cwd=tmp_path)
    assert "pip install 'artuv-bench[models]'" in r.stderr, r.stderr[-2000:]
    r = run(core_env, "-c", "from artuv_bench.execution import open_engine; open_engine('dask', 1)", cwd=tmp_path)
    assert "artuv-bench[scale]" in r.stderr, r.stderr[-2000:]
    r = run(core_env, *cli, "methods", cwd=tmp_path)
    assert r.returncode == 0 and "xatlas" in r.stdout and "blender-smart" in r.stdout, r.stderr[-2000:]
