"""docs/extending.md, step by step: its files are written as shown and its commands run."""
import os
import re
import shlex
import subprocess
import sys
from pathlib import Path

import pandas as pd

from artuv_bench.shapes import bent_strip, cylinder_three_islands
from artuv_bench.writers import save

GUIDE = Path(__file__).resolve().parent.parent / "docs" / "extending.md"
BIN = Path(sys.executable).parent


def blocks(kind):
    return re.findall(rf"```{kind}\n(.*?)```", GUIDE.read_text(), flags=re.S)


def test_the_extension_guide_runs_as_written(tmp_path):
    meshes = tmp_path / "meshes"
    save(cylinder_three_islands(16), meshes / "cyl.obj")
    save(bent_strip(), meshes / "strip.glb")
    work = tmp_path / "work"
    work.mkdir()
    for code in blocks("python"):
        name = re.match(r"# file: (\S+)\n", code).group(1)
        (work / name).write_text(code)
    commands = [line for b in blocks("bash") for line in b.splitlines() if line.strip()]
    assert len(commands) == 5
    env = {**os.environ, "PATH": f"{BIN}{os.pathsep}{os.environ.get('PATH', '')}"}
    for line in commands:
        argv = [a.replace("MESHES", str(meshes)) for a in shlex.split(line)]
        r = subprocess.run(argv, cwd=work, env=env, capture_output=True, text=True, timeout=600)
        assert r.returncode == 0, (line, r.stdout[-1500:], r.stderr[-1500:])
    mine = pd.concat(pd.read_parquet(p) for p in (work / "results" / "custom" / "mymethod:Planar").rglob("*.parquet")
                     if not p.name.startswith("_"))
    assert set(mine["status"]) == {"ok"} and set(mine["mesh"]) == {"cyl", "strip"}
    assert (work / "leaderboards" / "custom.md").is_file()
    sharp = pd.concat(pd.read_parquet(p) for p in (work / "results" / "custom" / "blender-minstretch").rglob("*.parquet")
                      if not p.name.startswith("_"))
    assert set(sharp["seam_provider"]) == {"myseams:Sharp"} and set(sharp["status"]) == {"ok"}
    v = sharp.set_index(["mesh", "metric"]).value
    assert v["cyl", "fragments"] == 3          # the cylinder's two rims are cut at 90 degrees: wall + 2 caps
    boxed = pd.concat(pd.read_parquet(p) for p in (work / "results" / "custom" / "xatlas").rglob("*.parquet")
                      if not p.name.startswith("_"))
    fill = boxed[boxed["metric"] == "box_fill"].set_index("mesh")["value"]
    assert set(fill.index) == {"cyl", "strip"} and ((fill > 0) & (fill <= 1)).all()
    assert (work / "results" / "custom" / "blender-angle").is_dir()
    # the extra metric is a column of the leaderboard, with its direction
    from artuv_bench.leaderboard import build
    build(work / "results", work / "lb2", report=False)
    assert "box_fill ↑" in (work / "lb2" / "custom.md").read_text()


def test_a_benchmark_entry_point_is_listed_and_selected(tmp_path):
    """The guide's entry point and factory, installed the way pip leaves a package (a dist-info with
    entry_points.txt on the path): listed by `artuv-bench benchmarks`, evaluated by name."""
    toml = next(b for b in re.findall(r"```toml\n(.*?)```", GUIDE.read_text(), flags=re.S) if "benchmarks" in b)
    name, value = [x.strip().strip('"') for x in toml.splitlines()[1].split("=")]
    code = next(b for b in blocks("python") if b.startswith("# file: mybench.py"))
    pkg = tmp_path / "site" / "mypackage"
    pkg.mkdir(parents=True)
    (pkg / "__init__.py").write_text("")
    (pkg / "mybench.py").write_text(code)
    save(cylinder_three_islands(16), pkg / "meshes" / "cyl.obj")
    dist = tmp_path / "site" / "mypackage-0.1.dist-info"
    dist.mkdir()
    (dist / "METADATA").write_text("Metadata-Version: 2.1\nName: mypackage\nVersion: 0.1\n")
    (dist / "entry_points.txt").write_text(f"[artuv_bench.benchmarks]\n{name} = {value}\n")
    env = {**os.environ, "PATH": f"{BIN}{os.pathsep}{os.environ.get('PATH', '')}",
           "PYTHONPATH": f"{tmp_path / 'site'}{os.pathsep}{os.environ.get('PYTHONPATH', '')}"}
    r = subprocess.run(["artuv-bench", "benchmarks"], env=env, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0 and "my-strips" in r.stdout and "distortion_scale_free" in r.stdout, r.stderr[-1500:]
    r = subprocess.run(["artuv-bench", "evaluate", "--method", "xatlas", "--benchmark", "my-strips", "--out",
                        str(tmp_path / "results"), "--quiet"], env=env, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-1500:]
    assert list((tmp_path / "results" / "my-strips" / "xatlas").rglob("cyl.parquet"))
