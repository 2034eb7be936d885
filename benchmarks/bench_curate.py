"""Curation speed on the shared artist corpus: islands per second per stage, the share of time
inside Blender's unwrap call, and the speed-up of 2 jobs over 1, all measured in one run.

    python benchmarks/bench_curate.py [--data DIR] [--limit N] [--write docs/performance.md]

Not a test: it takes minutes and its numbers depend on the machine.
"""
from __future__ import annotations

import argparse
import os
import platform
import shutil
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from artuv_bench.config import PIPELINES, load_config  # noqa: E402
from artuv_bench.curate import runner  # noqa: E402
from artuv_bench.publish.perfdoc import publish  # noqa: E402


def run(source: Path, manifest: Path | None, jobs: int, cfg: dict, out: Path) -> tuple[float, dict]:
    shutil.rmtree(out, ignore_errors=True)
    t0 = time.perf_counter()
    summary = runner.curate(source, out, cfg, jobs=jobs, manifest=manifest, progress=False)
    return time.perf_counter() - t0, summary


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--data", default=os.environ.get("ARTUV_BENCH_DATA", str(ROOT.parent / "shared" / "data")))
    ap.add_argument("--limit", type=int, default=0,
                    help="only the first N model files (0: all); a glTF's or OBJ's folder comes with it")
    ap.add_argument("--write", default=str(ROOT / "docs" / "performance.md"))
    args = ap.parse_args()
    data = Path(args.data)
    source = data / "artist"
    manifest = data / "MANIFEST.csv"
    cfg = load_config(PIPELINES / "artuv200k.toml")
    tmp = Path(tempfile.mkdtemp(prefix="artuv-bench-"))
    if args.limit:
        from artuv_bench.io.loaders import FORMATS
        from artuv_bench.io.sources import discover
        sub = tmp / "subset"
        # the folder source lists every file (buffers, materials, READMEs too): count model files only
        loadable = set(FORMATS.values())
        models = [rec for rec in discover(source) if rec.format in loadable]
        for rec in models[: args.limit]:
            dst = sub / rec.object_id
            dst.parent.mkdir(parents=True, exist_ok=True)
            dst.symlink_to(Path(rec.path).parent if rec.format in ("gltf", "obj") else Path(rec.path),
                           target_is_directory=rec.format in ("gltf", "obj"))
        source = sub
    wall1, s1 = run(source, manifest, 1, cfg, tmp / "jobs1")
    wall2, s2 = run(source, manifest, 2, cfg, tmp / "jobs2")
    shutil.rmtree(tmp, ignore_errors=True)

    stages = list(s1)
    cpu_total = sum(s1[s]["seconds"] for s in stages)
    u = s1["unwrap"]
    ing = s1["ingest"]
    others = sum(ing["reasons"].get(r, 0) for r in ("companion_file", "unsupported_format"))
    lines = [
        f"Corpus: `{source}` ({ing['rows'] - others} model files and {others} other files, "
        f"{ing['objects_ok']} objects ingested, {s1['split']['rows']} split rows, "
        f"{u['rows']} islands unwrapped, {s1['select']['status'].get('ok', 0)} kept).",
        "",
        "| stage | rows | seconds (1 job, CPU in stage) | rows / s |",
        "|---|---:|---:|---:|",
    ]
    for s in stages:
        secs = s1[s]["seconds"]
        lines.append(f"| {s} | {s1[s]['rows']} | {secs:.1f} | {s1[s]['rows'] / secs if secs else float('nan'):.0f} |")
    inside = u["call_seconds"]
    lines += [
        "",
        f"- Time inside Blender's `bpy.ops.uv.unwrap` call: {inside:.1f} s.",
        f"- Unwrap stage overhead (its time outside that call, over the stage's time): "
        f"**{100 * (u['seconds'] - inside) / u['seconds']:.0f}%** (aim: at most 30%).",
        f"- Whole pipeline: {100 * inside / cpu_total:.0f}% of all stage time is inside the unwrap call; "
        f"the rest is loading, island splitting, overlap tests, scoring (rendering + SSIM) and I/O.",
        f"- Wall time, 1 job: {wall1:.1f} s; 2 jobs: {wall2:.1f} s; **speed-up {wall1 / wall2:.2f}x** (aim: at least 1.7x).",
        f"- Machine: {platform.processor() or platform.machine()}, {os.cpu_count()} CPUs, Python {platform.python_version()}.",
    ]
    cmd = "python benchmarks/bench_curate.py" + (f" --limit {args.limit}" if args.limit else "")
    publish(args.write, "curation", "Curation (`artuv-bench curate`)", "\n".join(lines), f"`{cmd}`")
    return 0


if __name__ == "__main__":
    sys.exit(main())
