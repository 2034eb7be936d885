"""The unwrap stage against the time inside Blender's solver, old code against new, in one run.

    python benchmarks/bench_unwrap_stage.py CURATION [CURATION ...] [--old REV] [--settings fixed,default]
                                            [--write docs/performance.md]

CURATION: a curation output folder with ``split`` and ``filter`` parts (``artuv-bench curate``;
``bench_speedup.py`` leaves one per corpus).  For each curation and setting, one child process per
code (``REV`` checked out in a temporary git worktree, and this checkout) runs ``Unwrap.process``
on every shard, after one unwarmed shard that is not counted (``import bpy`` and the scene reset).
Printed: the stage's seconds, the seconds inside ``bpy.ops.uv.unwrap``, their ratio (issue 15's
aim: the stage within 1.3x of the solver), the seconds inside the per-chart Blender round trip
(``solvers.blender.uv_operator`` per chart, or ``loop_uvs_each`` per shard: mesh build, mode
switches or BMesh loads, read-back) and the rest of the stage
(Python around the calls), and whether the two codes' rows are the same bit for bit.

Not a test: it takes minutes and its timings depend on the machine; only the ratios within one
run carry over.
"""
from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from artuv_bench.publish.perfdoc import publish  # noqa: E402

#: the commit before this benchmark's changes to the stage (the start of stop 23)
OLD = "f20c6e3"

CHILD = r"""
import bpy  # before anything that might import pymeshlab
import hashlib, json, pickle, sys, time
from pathlib import Path
import numpy as np
from artuv_bench.config import PIPELINES, load_config
from artuv_bench.curate.runner import BY_NAME
from artuv_bench.io.store import read_part
from artuv_bench.solvers import blender
out, setting = Path(sys.argv[1]), sys.argv[2]
cfg = load_config(PIPELINES / "artuv200k.toml")
if setting == "fixed":
    cfg["unwrap"]["iterations"], cfg["unwrap"]["tolerance"] = 10, 0.0
stage = BY_NAME["unwrap"]
shards = sorted(int(p.stem.split("-")[1]) for p in (out / "filter").glob("part-*.parquet"))
inputs = [{n: read_part(out / n, s).to_pandas() for n in stage.inputs} for s in shards]
stage.process(inputs[0], cfg)  # the unwarmed shard: bpy's import and the scene reset, not counted
inner = [0.0]
def timed(real):
    def call(*a, **k):
        t = time.perf_counter()
        try:
            return real(*a, **k)
        finally:
            inner[0] += time.perf_counter() - t
    return call
# the Blender side: one chart per call (uv_operator), or a shard's charts in one edit session
# (loop_uvs_each, where the code has it); neither calls the other
for name in ("uv_operator", "loop_uvs_each"):
    if hasattr(blender, name):
        setattr(blender, name, timed(getattr(blender, name)))
digest, stage_s, call_s, rows = hashlib.sha256(), 0.0, 0.0, 0
for i in inputs:
    t0 = time.perf_counter()
    res = stage.process(i, cfg)
    stage_s += time.perf_counter() - t0
    call_s += sum(t["call_seconds"] or 0.0 for t in res.timings)
    rows += len(res.rows)
    for r in res.rows:
        digest.update(pickle.dumps({k: (np.asarray(v).tobytes() if isinstance(v, (list, np.ndarray)) else v)
                                    for k, v in r.items()}))
print("RESULT " + json.dumps({"stage": stage_s, "solver": call_s, "round_trip": inner[0], "rows": rows,
                              "digest": digest.hexdigest()}))
"""


def run(code: Path, curation: Path, setting: str) -> dict:
    env = dict(os.environ, PYTHONPATH=str(code))
    p = subprocess.run([sys.executable, "-c", CHILD, str(curation), setting], env=env, cwd=str(code),
                       capture_output=True, text=True)
    lines = [ln for ln in p.stdout.splitlines() if ln.startswith("RESULT ")]
    if p.returncode or not lines:
        raise SystemExit(f"the stage failed with {code}:\n{p.stderr[-3000:]}")
    return json.loads(lines[-1][len("RESULT "):])


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("curations", nargs="+", type=lambda p: Path(p).resolve())
    ap.add_argument("--old", default=OLD, help="the code to compare with (a git revision)")
    ap.add_argument("--settings", default="fixed", help="fixed (10 iterations, tolerance 0), default")
    ap.add_argument("--write", default=None, help="rewrite this file's section (docs/performance.md)")
    args = ap.parse_args()
    tmp = Path(tempfile.mkdtemp(prefix="artuv-stage-"))
    old = tmp / "old"
    subprocess.run(["git", "-C", str(ROOT), "worktree", "add", "--detach", str(old), args.old], check=True,
                   capture_output=True)
    try:
        lines = ["| curation | setting | code | stage s | inside uv.unwrap s | stage / solver | Blender round trip s "
                 "| rest of the stage s | rows |", "|---|---|---|---:|---:|---:|---:|---:|---|"]
        for c in args.curations:
            for setting in args.settings.split(","):
                res = {"old": run(old, c, setting), "new": run(ROOT, c, setting)}
                same = res["old"]["digest"] == res["new"]["digest"]
                for name, r in res.items():
                    lines.append(f"| {c.name} | {setting} | {name} ({args.old if name == 'old' else 'this'}) | "
                                 f"{r['stage']:.1f} | {r['solver']:.1f} | {r['stage'] / r['solver']:.2f}x | "
                                 f"{r['round_trip'] - r['solver']:.1f} | {r['stage'] - r['round_trip']:.1f} | "
                                 f"{r['rows']}{', identical' if same else ', DIFFERENT'} |")
        body = ("One child process per code and curation, one after the other; the first shard is run once "
                "before the timing (bpy's import). \"Blender round trip\": inside `solvers.blender.uv_operator` "
                "(one chart per call) or `loop_uvs_each` (a shard's charts in one edit session) but outside "
                "`uv.unwrap` (mesh build, mode switches or BMesh loads, select-all, read-back). \"Rest of the "
                "stage\": everything else in `Unwrap.process` (the split rows, the checks, the energies, the "
                "rows). \"identical\": every row field of every island, bit for bit, old against new.\n\n"
                + "\n".join(lines))
        publish(Path(args.write) if args.write else None, "unwrap-stage", "Unwrap stage against its solver", body,
                "python benchmarks/bench_unwrap_stage.py " + " ".join(sys.argv[1:]))
    finally:
        subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force", str(old)], capture_output=True)
        shutil.rmtree(tmp, ignore_errors=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
