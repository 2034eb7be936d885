"""Evaluation overhead on the FAM benchmark: for every built-in method, the time the evaluation
spends around the method (metrics; the common packer separately) against the method's own
unwrap time on the same mesh, measured in the same runs.

    python benchmarks/bench_evaluate.py [--results results] [--run [--methods xatlas ...] [--force]]
                                        [--write docs/performance.md]
    python benchmarks/bench_evaluate.py --compare OLD_CHECKOUT [--results results] [--rounds 3]

Without --run it reads the results folder that `make leaderboards` fills.  --run first evaluates the
methods on fam into --results (results already there are reused unless --force: use a fresh folder or
--force for timings of this code).  --compare times the metrics of xatlas's saved results on every FAM
mesh (:func:`artuv_bench.evaluation.evaluate.measure`, CPU time, best of a few) with the code of another checkout
and with this one, in alternating processes, and prints the ratio per mesh (written nowhere).
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

import pandas as pd

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from artuv_bench.publish.perfdoc import publish  # noqa: E402

METHODS = ["xatlas", "blender-smart", "blender-angle", "blender-conformal", "blender-minstretch", "igl-lscm",
           "igl-slim", "meshlab-voronoi"]

#: run in a process of its own with the code under test: CPU seconds of measure() per mesh, best of ``reps``
_TIME_MEASURE = r"""
import glob, json, sys, time
import numpy as np
from pathlib import Path
try:  # the package's layout since 2026-12-15
    from artuv_bench.evaluation.benchmarks import fam, load_mesh
    from artuv_bench.evaluation.evaluate import measure
    from artuv_bench.geometry.mesh import Mesh
except ImportError:  # an older checkout (flat root)
    from artuv_bench.benchmarks import fam, load_mesh
    from artuv_bench.evaluate import measure
    from artuv_bench.mesh import Mesh
results, root, reps = Path(sys.argv[1]), Path(sys.argv[2]), int(sys.argv[3])
only = set(sys.argv[4].split(",")) if len(sys.argv) > 4 and sys.argv[4] else None
out = {}
for bm in fam().meshes:
    if only and bm.name not in only:
        continue
    npz = sorted(results.glob(f"fam/xatlas/*/_uv/{bm.name}.npz"))
    if not npz or not (root / bm.file).is_file():
        continue
    z, m = np.load(npz[0]), load_mesh(root / bm.file)
    raw = Mesh(m.V, m.F, z["UV"], z["FUV"])
    packed = Mesh(m.V, m.F, z["UV_packed"], z["FUV_packed"])
    measure(raw, packed, None)
    best = float("inf")
    for _ in range(reps):
        t = time.process_time()
        measure(raw, packed, None)
        best = min(best, time.process_time() - t)
    out[bm.name] = best
print(json.dumps(out))
"""


def _time_metrics(code: Path, results: Path, root: Path, reps: int, meshes: str) -> dict[str, float]:
    env = {**os.environ, "PYTHONPATH": str(code), "OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1"}
    out = subprocess.run([sys.executable, "-c", _TIME_MEASURE, str(results), str(root), str(reps), meshes], env=env,
                         capture_output=True, text=True, check=True, cwd=str(code))
    return json.loads(out.stdout.strip().splitlines()[-1])


def compare(old: Path, results: Path, root: Path, rounds: int, reps: int, meshes: str = "") -> int:
    """Metric CPU time of ``old``'s code and this checkout's on xatlas's saved FAM results, interleaved."""
    times = {"old": [], "new": []}
    for _ in range(rounds):
        times["old"].append(_time_metrics(old, results, root, reps, meshes))
        times["new"].append(_time_metrics(ROOT, results, root, reps, meshes))
    best = {k: {m: min(r[m] for r in v) for m in v[0]} for k, v in times.items()}
    print(f"metrics CPU time (best of {rounds} x {reps}), {old} vs {ROOT}")
    print("| mesh | old ms | new ms | new / old |\n|---|---:|---:|---:|")
    for m in sorted(best["new"], key=best["new"].get):
        print(f"| {m} | {1000 * best['old'][m]:.1f} | {1000 * best['new'][m]:.1f} | "
              f"{best['new'][m] / best['old'][m]:.2f} |")
    tot_o, tot_n = sum(best["old"].values()), sum(best["new"].values())
    print(f"all meshes: {tot_n / tot_o:.2f}")
    return 0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--results", default=str(ROOT / "results"))
    ap.add_argument("--run", action="store_true", help="evaluate the methods on fam first")
    ap.add_argument("--methods", nargs="+", default=METHODS, help="with --run: the methods (default: all built-in)")
    ap.add_argument("--force", action="store_true", help="with --run: recompute results already in --results")
    ap.add_argument("--write", default=str(ROOT / "docs" / "performance.md"), help="'' to print only")
    ap.add_argument("--compare", metavar="OLD_CHECKOUT", help="time the metrics against another checkout's code")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--reps", type=int, default=5)
    ap.add_argument("--meshes", default="", help="with --compare: only these FAM meshes (comma-separated)")
    args = ap.parse_args()
    root = Path(os.environ.get("ARTUV_BENCH_DATA", ROOT.parent / "shared" / "data"))
    if args.compare:
        return compare(Path(args.compare).resolve(), Path(args.results), root, args.rounds, args.reps, args.meshes)
    if args.run:
        for m in args.methods:
            subprocess.run([sys.executable, "-m", "artuv_bench.cli", "evaluate", "--method", m, "--benchmark", "fam",
                            "--out", args.results, "--quiet"] + (["--force"] if args.force else []), check=False)
    df = pd.read_parquet(Path(args.results) / "fam")
    ok = df[df.status == "ok"]
    piv = ok.pivot_table(index=["method", "mesh"], columns="metric", values="value")
    x = piv.loc["xatlas"]
    faces = {}  # from the saved layouts: no mesh file is read again
    import numpy as np
    for npz in Path(args.results).glob("fam/xatlas/*/_uv/*.npz"):
        faces[npz.stem] = len(np.load(npz)["FUV"])
    lines = ["Per FAM mesh, from the same runs: xatlas's unwrap time, the evaluation's metric time and the "
             "common packer's time (xatlas pack-only), and their ratios to the unwrap time.", "",
             "| mesh | faces | xatlas unwrap s | metrics s | metrics / unwrap | packing s | packing / unwrap | metric throughput (faces/s) |",
             "|---|---:|---:|---:|---:|---:|---:|---:|"]
    for mesh, r in x.sort_values("runtime_s").iterrows():
        f = faces.get(mesh, 0)
        lines.append(f"| {mesh} | {f} | {r.runtime_s:.2f} | {r.metrics_seconds:.3f} | "
                     f"{100 * r.metrics_seconds / r.runtime_s:.0f}% | {r.pack_seconds:.2f} | "
                     f"{100 * r.pack_seconds / r.runtime_s:.0f}% | {f / r.metrics_seconds:,.0f} |")
    worst = (x.metrics_seconds / x.runtime_s).max()
    total = x.metrics_seconds.sum() / x.runtime_s.sum()
    lines += ["", f"- Metrics over unwrap time: worst mesh {100 * worst:.0f}%, all meshes together "
              f"{100 * total:.0f}% (aim: under 10% on every mesh).",
              "", "Every method (sums over the meshes it completed):", "",
              "| method | meshes | unwrap s | seams s | packing s | metrics s | metrics / (unwrap + seams) |",
              "|---|---:|---:|---:|---:|---:|---:|"]
    for method, g in piv.groupby(level=0):
        u, s_, p, m = g.runtime_s.sum(), g.get("seam_seconds", pd.Series([0])).sum(), g.pack_seconds.sum(), g.metrics_seconds.sum()
        lines.append(f"| {method} | {len(g)} | {u:.1f} | {s_:.1f} | {p:.1f} | {m:.1f} | {100 * m / max(u + s_, 1e-9):.0f}% |")
    lines += ["", "The worker process start (Python, bpy import, mesh load) is not in either figure."]
    cmd = "`python benchmarks/bench_evaluate.py" + (f" --run --methods {' '.join(args.methods)}" if args.run else "") + "`"
    publish(Path(args.write) if args.write else None, "evaluation", "Evaluation (`artuv-bench evaluate`)",
            "\n".join(lines), cmd + ("" if args.run else " over the results of `make leaderboards`"))
    return 0


if __name__ == "__main__":
    sys.exit(main())
