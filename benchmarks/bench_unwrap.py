"""Per-island against batched Blender Minimum Stretch in the unwrap stage, in one run, interleaved.

    python benchmarks/bench_unwrap.py CURATION [CURATION ...] [--shards N] [--seed 0]

CURATION: a curation output folder with ``split`` and ``filter`` parts (``artuv-bench curate``).
A sample of its shards goes through ``Unwrap.process`` with ``[unwrap] batch`` false and true,
shard by shard alternately, at iterations=10/tolerance=0 and at the default config.  Printed per
setting and path: the stage's seconds, the seconds inside ``bpy.ops.uv.unwrap``, their ratio
(issue 15's aim: the stage within 1.3x of the solver), and how far the batched rows are from the
per-island ones (status and reason, iterations, converged, relative energy difference).

Not a test: it takes minutes and its timings depend on the machine.
"""
from __future__ import annotations

import argparse
import copy
import random
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

import bpy  # noqa: E402,F401  (before anything that might import pymeshlab)
import numpy as np  # noqa: E402

from artuv_bench.config import PIPELINES, load_config  # noqa: E402
from artuv_bench.curate.unwrap import Unwrap  # noqa: E402
from artuv_bench.io.store import part_name, read_part  # noqa: E402


def shards_of(folder: Path) -> list[int]:
    return sorted(int(p.stem.split("-")[1]) for p in (folder / "filter").glob("part-*.parquet"))


def compare(a: list[dict], b: list[dict]) -> dict:
    """How the batched rows ``b`` differ from the per-island rows ``a`` (same islands, same order)."""
    assert [r["island_id"] for r in a] == [r["island_id"] for r in b]
    out = {"islands": len(a), "status": 0, "iterations": 0, "converged": 0, "energy_rel": []}
    for x, y in zip(a, b):
        out["status"] += (x["status"], x["reason"]) != (y["status"], y["reason"])
        out["iterations"] += x["iterations"] != y["iterations"]
        out["converged"] += x["converged"] != y["converged"]
        if np.isfinite(x["energy"]) and np.isfinite(y["energy"]) and x["iterations"] == y["iterations"]:
            out["energy_rel"].append(abs(x["energy"] - y["energy"]) / x["energy"])
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("curations", nargs="+", type=Path)
    ap.add_argument("--shards", type=int, default=4, help="shards sampled per curation (0: all)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--settings", default="fixed,default", help="fixed (10 iterations, tolerance 0), default")
    args = ap.parse_args()
    rng = random.Random(args.seed)
    sample = []
    for c in args.curations:
        ids = shards_of(c)
        sample += [(c, i) for i in (sorted(rng.sample(ids, min(args.shards, len(ids)))) if args.shards else ids)]
    base = load_config(PIPELINES / "artuv200k.toml")
    settings = {"fixed": {"iterations": 10, "tolerance": 0.0}, "default": {}}
    stage = Unwrap()
    for name in args.settings.split(","):
        totals = {p: {"seconds": 0.0, "call": 0.0, "rows": []} for p in ("per-island", "batched")}
        for c, i in sample:
            inputs = {n: read_part(c / n, i).to_pandas() for n in stage.inputs}
            for path in (("per-island", "batched") if i % 2 == 0 else ("batched", "per-island")):
                cfg = copy.deepcopy(base)
                cfg["unwrap"].update(settings[name], batch=path == "batched")
                t0 = time.perf_counter()
                res = stage.process(inputs, cfg)
                totals[path]["seconds"] += time.perf_counter() - t0
                if path == "batched":
                    totals[path]["call"] += sum(b["call_seconds"] for b in res.extra["unwrap/_batches"][1])
                else:
                    totals[path]["call"] += sum(t["call_seconds"] or 0.0 for t in res.timings)
                totals[path]["rows"] += res.rows
        cmp = compare(totals["per-island"]["rows"], totals["batched"]["rows"])
        e = np.array(cmp["energy_rel"]) if cmp["energy_rel"] else np.zeros(1)
        print(f"\n## {name}: {dict(base['unwrap'], **settings[name])}")
        print(f"{len(sample)} shards ({', '.join(f'{c.name}/{part_name(i)}' for c, i in sample)}), "
              f"{cmp['islands']} islands")
        print("| path | stage s | inside uv.unwrap s | stage / solver | islands / s |")
        print("|---|---:|---:|---:|---:|")
        for p, t in totals.items():
            print(f"| {p} | {t['seconds']:.2f} | {t['call']:.2f} | {t['seconds'] / max(t['call'], 1e-12):.2f} | "
                  f"{cmp['islands'] / t['seconds']:.0f} |")
        print(f"stage speed-up, batched over per-island: {totals['per-island']['seconds'] / totals['batched']['seconds']:.2f}x")
        print(f"batched against per-island: status or reason differs {cmp['status']}, iterations differ "
              f"{cmp['iterations']}, converged differs {cmp['converged']}; relative energy difference "
              f"(same iterations, {len(cmp['energy_rel'])} islands): median {np.median(e):.1e}, "
              f"99% {np.quantile(e, 0.99):.1e}, max {e.max():.1e}, over 1e-6: {(e > 1e-6).sum()}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
