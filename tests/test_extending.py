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
    assert len(commands) == 3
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
