"""Evaluation overhead on the FAM benchmark: for every built-in method, the time the evaluation
spends around the method (metrics; the common packer separately) against the method's own
unwrap time on the same mesh, measured in the same runs.

    python benchmarks/bench_evaluate.py [--results results] [--run] [--write docs/performance.md]

With --run it first evaluates every built-in method on fam (results already computed are reused);
otherwise it reads the results folder that `make leaderboards` fills.
"""
from __future__ import annotations

import argparse
import subprocess
import sys
from pathlib import Path

import pandas as pd

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from artuv_bench.perfdoc import publish  # noqa: E402

METHODS = ["xatlas", "blender-smart", "blender-angle", "blender-conformal", "blender-minstretch", "igl-lscm",
           "igl-slim", "meshlab-voronoi"]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--results", default=str(ROOT / "results"))
    ap.add_argument("--run", action="store_true")
    ap.add_argument("--write", default=str(ROOT / "docs" / "performance.md"))
    args = ap.parse_args()
    if args.run:
        for m in METHODS:
            subprocess.run([sys.executable, "-m", "artuv_bench.cli", "evaluate", "--method", m, "--benchmark", "fam",
                            "--out", args.results, "--quiet"], check=False)
    df = pd.read_parquet(Path(args.results) / "fam")
    ok = df[df.status == "ok"]
    piv = ok.pivot_table(index=["method", "mesh"], columns="metric", values="value")
    x = piv.loc["xatlas"]
    faces = {}
    from artuv_bench.benchmarks import fam, load_mesh
    import os
    root = Path(os.environ.get("ARTUV_BENCH_DATA", ROOT.parent / "shared" / "data"))
    for m in fam().meshes:
        p = root / m.file
        if p.is_file():
            faces[m.name] = len(load_mesh(p).F)
    lines = ["Per FAM mesh, from the same runs: xatlas's unwrap time, the evaluation's metric time and the "
             "common packer's time (xatlas pack-only), and their ratios to the unwrap time.", "",
             "| mesh | faces | xatlas unwrap s | metrics s | metrics / unwrap | packing s | packing / unwrap | metric throughput (faces/s) |",
             "|---|---:|---:|---:|---:|---:|---:|---:|"]
    for mesh, r in x.sort_values("runtime_s").iterrows():
        f = faces.get(mesh, 0)
        lines.append(f"| {mesh} | {f} | {r.runtime_s:.2f} | {r.metrics_seconds:.2f} | "
                     f"{100 * r.metrics_seconds / r.runtime_s:.0f}% | {r.pack_seconds:.2f} | "
                     f"{100 * r.pack_seconds / r.runtime_s:.0f}% | {f / r.metrics_seconds:,.0f} |")
    worst = (x.metrics_seconds / x.runtime_s).max()
    total = x.metrics_seconds.sum() / x.runtime_s.sum()
    lines += ["", f"- Metrics over unwrap time: worst mesh {100 * worst:.0f}%, all meshes together "
              f"{100 * total:.0f}% (aim: under 10% on every mesh).",
              "", "Every method (sums over the 15 meshes it completed):", "",
              "| method | meshes | unwrap s | seams s | packing s | metrics s | metrics / (unwrap + seams) |",
              "|---|---:|---:|---:|---:|---:|---:|"]
    for method, g in piv.groupby(level=0):
        u, s_, p, m = g.runtime_s.sum(), g.get("seam_seconds", pd.Series([0])).sum(), g.pack_seconds.sum(), g.metrics_seconds.sum()
        lines.append(f"| {method} | {len(g)} | {u:.1f} | {s_:.1f} | {p:.1f} | {m:.1f} | {100 * m / max(u + s_, 1e-9):.0f}% |")
    lines += ["", "The worker process start (Python, bpy import, mesh load) is not in either figure."]
    publish(args.write, "evaluation", "Evaluation (`artuv-bench evaluate`)", "\n".join(lines),
            "`python benchmarks/bench_evaluate.py` over the results of `make leaderboards`")
    return 0


if __name__ == "__main__":
    sys.exit(main())
