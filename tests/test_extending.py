"""docs/extending.md, step by step: its files are written as shown and its commands run."""
import json
import os
import re
import shlex
import subprocess
import sys
from pathlib import Path

import pandas as pd

from artuv_bench.geometry.shapes import bent_strip, cylinder_three_islands
from artuv_bench.io.writers import save

GUIDE = Path(__file__).resolve().parent.parent / "docs" / "extending.md"
BIN = Path(sys.executable).parent


def section(number):
    """The text of the guide's section ``## number. ...`` (up to the next ``## ``)."""
    return re.search(rf"\n## {number}\. .*?(?=\n## |\Z)", GUIDE.read_text(), flags=re.S).group(0)


def blocks(kind, text=None):
    return re.findall(rf"```{kind}\n(.*?)```", GUIDE.read_text() if text is None else text, flags=re.S)


def test_the_extension_guide_runs_as_written(tmp_path):
    meshes = tmp_path / "meshes"
    save(cylinder_three_islands(16), meshes / "cyl.obj")
    save(bent_strip(), meshes / "strip.glb")
    work = tmp_path / "work"
    work.mkdir()
    for code in blocks("python"):
        name = re.match(r"# file: (\S+)\n", code).group(1)
        (work / name).write_text(code)
    guide = "".join(section(n) for n in (1, 2, 3, 4))
    commands = [line for b in blocks("bash", guide) for line in b.splitlines() if line.strip()]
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
    from artuv_bench.publish.leaderboard import build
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


def test_the_curation_stage_walkthrough_runs_as_written(tmp_path):
    """Section 5: the stage and the config written as shown, the command run; the plugin's rows are
    each kept island's aspect (recomputed here), the built-in tables are byte-identical to a run
    without it, and a changed option redoes only its parts."""
    import numpy as np

    guide = section(5)
    meshes = tmp_path / "meshes"
    save(bent_strip(), meshes / "strip.glb")
    save(bent_strip(24, 6, 2.5), meshes / "wide.ply")
    save(cylinder_three_islands(16), meshes / "cyl.obj")
    work = tmp_path / "work"
    work.mkdir()
    files = [b for kind in ("python", "toml") for b in blocks(kind, guide) if b.startswith("# file: ")]
    for code in files:
        (work / re.match(r"# file: (\S+)\n", code).group(1)).write_text(code)
    assert {p.name for p in work.iterdir()} == {"mystage.py", "mycuration.toml"}
    commands = [line for b in blocks("bash", guide) for line in b.splitlines() if line.strip()]
    assert len(commands) == 1
    env = {**os.environ, "PATH": f"{BIN}{os.pathsep}{os.environ.get('PATH', '')}"}

    def run(line, *extra):
        # two shards, and the small renders of tests/conftest.py's small_cfg, at which the two strips
        # score inside the band (at the default 128 px no island of these three meshes is kept)
        extra = ("--quiet", "--shard-size", "2", "--set", "score.resolution=96", *extra)
        argv = [a.replace("MESHES", str(meshes)) for a in shlex.split(line)] + list(extra)
        r = subprocess.run(argv, cwd=work, env=env, capture_output=True, text=True, timeout=900)
        assert r.returncode == 0, (line, r.stdout[-1500:], r.stderr[-1500:])
        return r

    r = run(commands[0])
    assert "aspect" in r.stdout                                   # the summary table has its row
    out = work / "curated"
    aspect = pd.read_parquet(out / "aspect")
    select = pd.read_parquet(out / "select")
    kept = select[select["status"] == "ok"]
    assert len(kept) >= 1 and sorted(aspect["island_id"]) == sorted(kept["island_id"])
    uv = pd.read_parquet(out / "split").set_index("island_id")["uv"]
    for row in aspect.itertuples():
        w, h = np.ptp(np.asarray(uv[row.island_id]).reshape(-1, 2), axis=0)
        assert row.aspect == max(w, h) / min(w, h)
        assert row.status == ("dropped" if row.aspect > 4.0 else "ok")
        assert row.reason == ("elongated" if row.aspect > 4.0 else "")
    card = json.loads((out / "dataset_card.json").read_text())
    assert card["stages"]["aspect"]["rows"] == len(aspect)

    # without the plugin: every built-in table byte-identical
    run(commands[0].replace("--config mycuration.toml", "").replace("curated", "plain"))
    def parts(root):
        return {str(p.relative_to(root)): p.read_bytes() for p in sorted(root.glob("*/part-*.parquet"))}
    with_plugin, plain = parts(out), parts(work / "plain")
    assert {k: v for k, v in with_plugin.items() if not k.startswith("aspect/")} == plain

    # a changed option of the plugin redoes only its parts (in two worker processes, which import the
    # plugin from the folder the run was started in)
    run(commands[0], "--set", "stages.aspect.max_aspect=1.5", "--jobs", "2")
    stats = {d.name: json.loads((d / "_stats.json").read_text()) for d in out.iterdir() if (d / "_stats.json").is_file()}
    assert set(stats) == {"ingest", "split", "filter", "unwrap", "score", "select", "validate", "aspect"}
    assert stats["aspect"]["shards_run"] == stats["aspect"]["shards"] >= 2
    assert {s["shards_run"] for name, s in stats.items() if name != "aspect"} == {0}
    again = pd.read_parquet(out / "aspect")
    assert list(again["status"]) == ["dropped" if a > 1.5 else "ok" for a in again["aspect"]]


def test_a_stage_entry_point_is_loaded_by_name(tmp_path, monkeypatch):
    """The guide's entry point, installed the way pip leaves a package, named in [stages] extra."""
    from artuv_bench.config import load_config
    from artuv_bench.curate import plugins, runner

    toml = next(b for b in blocks("toml", section(5)) if "artuv_bench.stages" in b)
    name, value = [x.strip().strip('"') for x in toml.splitlines()[1].split("=")]
    site = tmp_path / "site"
    (site / "mypackage").mkdir(parents=True)
    (site / "mypackage" / "__init__.py").write_text("")
    (site / "mypackage" / "mystage.py").write_text(next(b for b in blocks("python", section(5))))
    dist = site / "mypackage-0.1.dist-info"
    dist.mkdir()
    (dist / "METADATA").write_text("Metadata-Version: 2.1\nName: mypackage\nVersion: 0.1\n")
    (dist / "entry_points.txt").write_text(f"[artuv_bench.stages]\n{name} = {value}\n")
    monkeypatch.syspath_prepend(str(site))
    cfg = load_config(overrides={"stages": {"extra": [name], "aspect.max_aspect": 3.0}})
    stages = plugins.pipeline(cfg, runner.STAGES)
    assert [s.name for s in stages] == [*runner.BY_NAME, "aspect"]
    assert plugins.stage_cfg(stages[-1], cfg)["stages"]["aspect"] == {"max_aspect": 3.0}
