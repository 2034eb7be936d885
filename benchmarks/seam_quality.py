"""Seam quality of every seam provider against the artist's seams on held-out curated objects.

    python benchmarks/seam_quality.py [--n 30] [--n-real 20] [--tol 0.01] [--providers xatlas,vsa,...] [--out leaderboards]

The objects are the first ``n`` of the artuv test split (base meshes) and the first ``n-real``
of the artuv-real test split (realistic models), each table apart (per source); all are in
:func:`artuv_bench.benchmarks.all_test_objects`, so never trained on.  Per provider
and mesh: precision, recall and F1 of seam edges within ``tol`` x the bounding-box diagonal
(:mod:`artuv_bench.metrics.seam_quality`), the same at tolerance 0, the chart count against
the artist's, whether every chart is a disk, and the provider's time.  A provider that cannot
run at all (``seamgpt`` without its module or checkpoint) is left out with a note; a failure
on one mesh is a failure row.  Writes ``seams.md``, ``seams.csv`` (per provider) and
``seams_per_mesh.csv`` under ``--out``.
"""
from __future__ import annotations

import argparse
import csv
import os
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

import bpy  # noqa: E402,F401  (imported first, as everywhere: bpy and pymeshlab both ship Embree)

from artuv_bench.benchmarks import all_test_objects, get_benchmark, load_mesh  # noqa: E402
from artuv_bench.cutgraph import chart_topology  # noqa: E402
from artuv_bench.loaders import weld  # noqa: E402
from artuv_bench.methods import MethodError  # noqa: E402
from artuv_bench.methods.charts import cut, uv_seams  # noqa: E402
from artuv_bench.metrics.seam_quality import DEFAULT_TOL, seam_quality  # noqa: E402
from artuv_bench.seams import PROVIDERS, get_provider, provide  # noqa: E402

FIELDS = ["benchmark", "provider", "mesh", "status", "reason", "precision", "recall", "f1", "f1_exact", "charts_pred",
          "charts_ref", "all_disks", "ref_all_disks", "edges_pred", "edges_ref", "seconds"]


def all_disks(mesh, seams) -> bool:
    index, W = weld(mesh.V)
    Fc, vert_of, labels = cut(index[mesh.F], len(W), seams)
    return bool(chart_topology(Fc, len(vert_of), labels)["is_disk"].all())


def evaluate(providers: list[str], n: int, tol: float, root: Path, benchmark: str = "artuv"
             ) -> tuple[list[dict], dict[str, str], dict[str, str]]:
    bench = get_benchmark(benchmark, n=n)          # the n objects first in the salted-hash order
    test = all_test_objects()
    assert all(m.sha256 in test for m in bench.meshes), "not a held-out object"
    skipped, versions = {}, {}
    usable = []
    for name in providers:
        try:
            versions[name] = get_provider(name).info.version  # the instance's (seamgpt: checkpoint, decoding)
            usable.append(name)
        except MethodError as exc:
            skipped[name] = f"{exc.reason}: {exc.detail}"
    rows = []
    for bm in bench.meshes:
        mesh = load_mesh(bench.path(bm, root))
        ref = uv_seams(mesh)
        ref_disks = all_disks(mesh, ref)
        for name in usable:
            row = {"benchmark": benchmark, "provider": name, "mesh": bm.name, "status": "ok", "reason": ""}
            t0 = time.perf_counter()
            try:
                pred = provide(name, mesh)
            except Exception as exc:  # a provider failing on one mesh is a result
                row.update(status="failed", reason=getattr(exc, "reason", type(exc).__name__),
                           seconds=time.perf_counter() - t0)
                rows.append(row)
                continue
            row["seconds"] = time.perf_counter() - t0
            q = seam_quality(mesh.V, mesh.F, pred, ref, tol)
            row.update({k: q[k] for k in ("precision", "recall", "f1", "charts_pred", "charts_ref", "edges_pred",
                                          "edges_ref")})
            row["f1_exact"] = seam_quality(mesh.V, mesh.F, pred, ref, 0.0)["f1"]
            row["all_disks"] = all_disks(mesh, pred)
            row["ref_all_disks"] = ref_disks
            rows.append(row)
        print(f"{bm.name}: {len(mesh.F)} faces", flush=True)
    return rows, skipped, versions


def summarise(rows: list[dict], providers: list[str], versions: dict[str, str] | None = None) -> list[dict]:
    versions = versions or {}
    out = []
    for name in providers:
        r = [x for x in rows if x["provider"] == name]
        ok = [x for x in r if x["status"] == "ok"]
        if not r:
            continue

        def mean(k, rr=ok):
            v = np.array([x[k] for x in rr], float)
            return float(np.nanmean(v)) if len(v) and np.isfinite(v).any() else float("nan")
        ratio = np.array([x["charts_pred"] / x["charts_ref"] for x in ok if x["charts_ref"] > 0], float)
        version = versions.get(name) or (PROVIDERS[name].version if name in PROVIDERS else "")
        out.append({"provider": name, "version": version,
                    "repaired": PROVIDERS[name].repaired if name in PROVIDERS else "",
                    "meshes_ok": len(ok), "failed": len(r) - len(ok),
                    "failures": ";".join(sorted({x["reason"] for x in r if x["status"] != "ok"})),
                    "precision": mean("precision"), "recall": mean("recall"), "f1": mean("f1"),
                    "f1_exact": mean("f1_exact"), "charts_pred": mean("charts_pred"), "charts_ref": mean("charts_ref"),
                    "charts_ratio_median": float(np.median(ratio)) if len(ratio) else float("nan"),
                    "all_disks_pct": 100 * mean("all_disks"), "seconds": mean("seconds")})
    return out


def fmt(v) -> str:
    if isinstance(v, float):
        return "–" if not np.isfinite(v) else f"{v:.3g}" if abs(v) < 1000 else f"{v:.0f}"
    return str(v)


def write(out: Path, rows, summaries: dict, skipped, ns: dict, tol, command) -> None:
    from artuv_bench.evaluate import git_commit

    out.mkdir(parents=True, exist_ok=True)
    with open(out / "seams_per_mesh.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, FIELDS)
        w.writeheader()
        w.writerows(rows)
    flat = [{"benchmark": b, **s} for b, summ in summaries.items() for s in summ]
    with open(out / "seams.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, list(flat[0]) if flat else ["benchmark", "provider"])
        w.writeheader()
        w.writerows(flat)
    cols = ["provider", "version", "repaired", "meshes_ok", "failed", "precision", "recall", "f1", "f1_exact",
            "charts_pred", "charts_ref", "charts_ratio_median", "all_disks_pct", "seconds"]
    head = ["provider", "version", "repaired", "ok", "failed", "precision ↑", "recall ↑", "F1 ↑", "F1 exact ↑",
            "charts", "artist charts", "charts / artist (median)", "all disks %", "seconds"]
    source = {"artuv": "base meshes (the artuv test split)", "artuv-real": "realistic models (the artuv-real test split)"}
    lines = ["# Seam quality against the artist's seams", "",
             "Generated by `benchmarks/seam_quality.py`; do not edit by hand.", "",
             "- Objects: per source, the first objects of a benchmark's test split in its salted-hash order "
             "(held out from every training), artist seams = the edges where the artist's UV islands meet "
             "(`uv_seams`).",
             f"- A seam edge is correct when its midpoint is within {tol:g} x the bounding-box diagonal of the "
             "other set, by shortest edge path (`artuv_bench.metrics.seam_quality`); F1 exact uses tolerance 0. "
             "Means over the meshes a provider completed.",
             "- *Repaired*: the provider's seams go through `repair_cuts`, so every chart is a disk; "
             "*all disks %*: meshes whose charts are all disks (the artist's own islands are not always).", ""]
    for bench, summary in summaries.items():
        lines += [f"## {source.get(bench, bench)}: {ns[bench]} objects", "",
                  "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
        for s in summary:
            lines.append("| " + " | ".join(fmt(s[c]) for c in cols) + " |")
        ok = [x for x in rows if x["status"] == "ok" and x["benchmark"] == bench]
        if ok:
            ref = {x["mesh"]: (x["charts_ref"], x["ref_all_disks"]) for x in ok}
            undefined = sorted({x["mesh"] for x in ok if not np.isfinite(x["f1"])})
            lines += ["", f"The artist's islands: {np.mean([c for c, _ in ref.values()]):.3g} charts per mesh on "
                      f"average; all of them disks on {100 * np.mean([d for _, d in ref.values()]):.0f}% of the meshes."]
            if undefined:
                lines += ["", "F1 is undefined (no seam edge in a set) and left out of the means on: "
                          f"{', '.join(undefined)}."]
        failures = [f"{s['provider']}: {s['failures']}" for s in summary if s["failed"]]
        if failures:
            lines += ["", "Failures (reason): " + "; ".join(failures) + "."]
        lines += [""]
    for name, why in skipped.items():
        lines += ["", f"Not run: `{name}` ({why})."]
    lines += ["", f"Command: `{command}` (commit {git_commit()[:7] or '?'}, {time.strftime('%Y-%m-%d')})."]
    (out / "seams.md").write_text("\n".join(lines) + "\n", encoding="utf-8")
    print("\n".join(lines))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--n", type=int, default=30, help="artuv (base) test objects")
    ap.add_argument("--n-real", type=int, default=20, help="artuv-real (realistic) test objects; 0: none")
    ap.add_argument("--tol", type=float, default=DEFAULT_TOL)
    ap.add_argument("--providers", default=",".join(p for p in PROVIDERS if p != "artist"))
    ap.add_argument("--data", default=os.environ.get("ARTUV_BENCH_DATA", str(ROOT.parent / "shared" / "data")))
    ap.add_argument("--out", default=str(ROOT / "leaderboards"))
    args = ap.parse_args()
    providers = [p for p in args.providers.split(",") if p]
    ns = {b: k for b, k in (("artuv", args.n), ("artuv-real", args.n_real)) if k > 0}
    rows, summaries, skipped = [], {}, {}
    for bench, k in ns.items():
        r, sk, versions = evaluate(providers, k, args.tol, Path(args.data), bench)
        rows += r
        skipped.update(sk)
        summaries[bench] = summarise(r, providers, versions)
    command = "python benchmarks/seam_quality.py " + " ".join(sys.argv[1:])
    write(Path(args.out), rows, summaries, skipped, ns, args.tol, command.strip())
    return 0


if __name__ == "__main__":
    sys.exit(main())
