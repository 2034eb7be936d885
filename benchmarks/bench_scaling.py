"""Per-object and per-island cost of every curation stage on this machine, and what it projects to
for 350,000 objects and for Objaverse-XL (10M objects): CPU time, wall time on a cluster, storage,
shard counts, and the driver's own share (planning and checking the parts on a rerun).

    python benchmarks/bench_scaling.py [--data DIR] [--objects 40] [--cores 1024] [--write docs/scaling.md]

The sample is every k-th object of the artist corpus (sorted by id), so it is spread over the
alphabet rather than the first N.  Projections use CPU seconds (the stage's process time), which a
busy machine inflates much less than wall time; both are reported.  Not a test.
"""
from __future__ import annotations

import argparse
import json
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
from artuv_bench.publish.perfdoc import update_section  # noqa: E402
from artuv_bench.io.sources import discover  # noqa: E402

TARGETS = {"350,000 objects": 350_000, "Objaverse-XL (10M objects)": 10_000_000}
ISLAND_STAGES = ("split", "filter", "unwrap", "score", "select")


def sample(source: Path, n: int, into: Path) -> tuple[Path, int, int]:
    recs = discover(source)
    step = max(1, len(recs) // n)
    for rec in recs[::step][:n]:
        dst = into / rec.object_id
        dst.parent.mkdir(parents=True, exist_ok=True)
        folder = rec.format in ("gltf", "obj")  # these may reference files beside them
        dst.symlink_to(Path(rec.path).parent if folder else Path(rec.path), target_is_directory=folder)
    return into, step, len(recs)


def stage_bytes(out: Path, stage: str) -> int:
    total = 0
    for m in (out / stage / "_markers").glob("*.json"):
        total += sum(f["bytes"] for f in json.loads(m.read_text())["files"].values())
    return total


def fmt_h(seconds: float) -> str:
    if seconds < 600:
        return f"{seconds / 60:.1f} min"
    if seconds < 3600:
        return f"{seconds / 60:,.0f} min"
    h = seconds / 3600
    return f"{h:,.1f} h" if h < 48 else f"{h / 24:,.1f} days"


def hash_throughput(mb: int = 256) -> float:
    """sha256 bytes per second (the driver checks every completed part with it on each run)."""
    import hashlib
    data = os.urandom(1 << 20) * mb
    t0 = time.perf_counter()
    hashlib.sha256(data).hexdigest()
    return len(data) / (time.perf_counter() - t0)


def _noop(i):
    return i


def task_overhead(n: int = 400) -> dict[str, float]:
    """Seconds per trivial task through each engine (2 local workers), after a warm-up map."""
    from artuv_bench.execution import open_engine

    out = {}
    for backend in ("loky", "dask", "ray"):
        with open_engine(backend, 2, address="local" if backend == "ray" else None) as engine:
            engine.map(_noop, range(20))
            t0 = time.perf_counter()
            engine.map(_noop, range(n))
            out[backend] = (time.perf_counter() - t0) / n
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--data", default=os.environ.get("ARTUV_BENCH_DATA", str(ROOT.parent / "shared" / "data")))
    ap.add_argument("--objects", type=int, default=40)
    ap.add_argument("--shard-size", type=int, default=4)
    ap.add_argument("--cores", default="64,1024", help="cluster sizes for the wall-time projection (comma-separated)")
    ap.add_argument("--write", default=str(ROOT / "docs" / "scaling.md"))
    ap.add_argument("--no-engines", action="store_true", help="skip the per-task overhead of loky, Dask and Ray")
    args = ap.parse_args()
    cores = [int(c) for c in str(args.cores).split(",")]
    tmp = Path(tempfile.mkdtemp(prefix="artuv-scaling-"))
    src, step, corpus = sample(Path(args.data) / "artist", args.objects, tmp / "sample")
    cfg = load_config(PIPELINES / "artuv200k.toml", {"run": {"shard_size": args.shard_size}})
    out = tmp / "out"
    t0 = time.perf_counter()
    s = runner.curate(src, out, cfg, jobs=1, progress=False)
    wall = time.perf_counter() - t0
    t0 = time.perf_counter()
    runner.curate(src, out, cfg, jobs=1, progress=False)  # nothing to do: planning + checking every part
    rerun = time.perf_counter() - t0
    n_obj = s["ingest"]["rows"]
    islands = s["split"]["rows"]
    bytes_by = {st: stage_bytes(out, st) for st in (*runner.BY_NAME, "sources")}
    total_bytes = sum(bytes_by.values()) + sum(p.stat().st_size for p in (out / "dataset").glob("*.parquet"))
    shutil.rmtree(tmp, ignore_errors=True)
    sha = hash_throughput()
    overhead = {} if args.no_engines else task_overhead()

    cpu = {st: s[st]["cpu_seconds"] for st in runner.BY_NAME}
    cpu_total = sum(cpu.values())
    dominant = max(cpu, key=cpu.get)
    lines = [
        f"Sample: {n_obj} objects (every {step}th of the {corpus} in `artist/`), {islands} split rows, "
        f"{s['unwrap']['rows']} islands unwrapped, {s['select']['status'].get('ok', 0)} kept; "
        f"shard size {args.shard_size}, 1 job.",
        "",
        "| stage | rows | CPU s | wall s | CPU ms / object | CPU ms / row | share of CPU | bytes / object |",
        "|---|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for st in runner.BY_NAME:
        r = s[st]["rows"]
        lines.append(f"| {st} | {r} | {cpu[st]:.2f} | {s[st]['seconds']:.2f} | {1000 * cpu[st] / n_obj:.1f} | "
                     f"{1000 * cpu[st] / r if r else float('nan'):.2f} | {100 * cpu[st] / cpu_total:.0f}% | "
                     f"{bytes_by[st] / n_obj:,.0f} |")
    per_obj = cpu_total / n_obj
    lines += [
        f"| **all** | | **{cpu_total:.2f}** | {sum(s[st]['seconds'] for st in runner.BY_NAME):.2f} | "
        f"**{1000 * per_obj:.1f}** | | | {total_bytes / n_obj:,.0f} |",
        "",
        f"- Dominant stage: **{dominant}** ({100 * cpu[dominant] / cpu_total:.0f}% of CPU); inside Blender's unwrap "
        f"call: {s['unwrap']['call_seconds']:.2f} s of the unwrap stage's {s['unwrap']['seconds']:.2f} s wall.",
        f"- Islands per object in this sample: {islands / n_obj:.1f} (split rows); "
        f"{s['unwrap']['rows'] / n_obj:.1f} reach the unwrap stage.",
        f"- Whole run: {wall:.1f} s wall; a rerun with nothing to do (planning, reading every marker, hashing "
        f"every part: {total_bytes / 1e6:.1f} MB) took {rerun:.2f} s, "
        f"{1000 * rerun / (n_obj / args.shard_size) / 7:.1f} ms per part; sha256 runs at {sha / 1e9:.2f} GB/s here.",
        *([("- Engine overhead per task (trivial tasks, 2 local workers): " +
            ", ".join(f"{k} {1000 * v:.1f} ms" for k, v in overhead.items()) + ".")] if overhead else []),
        f"- Machine: {platform.processor() or platform.machine()}, {os.cpu_count()} CPUs, Python "
        f"{platform.python_version()}; load average at the end {os.getloadavg()[0]:.1f} "
        "(the machine was shared: wall times are inflated, CPU times much less).",
        "",
        "Projection (CPU time scales with objects and islands as in this sample; cores as fast as one here, "
        "perfect scaling across shards):",
        "",
        "| target | CPU time (all stages) | of which {} | {} | output size | "
        "shards at size 16 / 256 | driver check on rerun (size 256) |".format(
            dominant, " | ".join(f"wall on {c:,} cores" for c in cores)),
        "|---|---:|---:|" + "---:|" * len(cores) + "---:|---:|---:|",
    ]
    per_part = rerun / (n_obj / args.shard_size) / 7 - (total_bytes / (n_obj / args.shard_size) / 7) / sha
    for name, n in TARGETS.items():
        cpu_s = n * per_obj
        parts = 7 * -(-n // 256)
        check = parts * max(per_part, 0.0) + n * total_bytes / n_obj / sha
        walls = " | ".join(fmt_h(cpu_s / c) for c in cores)
        lines.append(f"| {name} | {fmt_h(cpu_s)} | {fmt_h(n * cpu[dominant] / n_obj)} | {walls} | "
                     f"{n * total_bytes / n_obj / 1e9:,.0f} GB | {-(-n // 16):,} / {-(-n // 256):,} | {fmt_h(check)} |")
    body = "\n".join(lines)
    cmd = f"python benchmarks/bench_scaling.py --objects {args.objects} --cores {','.join(map(str, cores))}"
    from artuv_bench.evaluation.evaluate import git_commit
    body += f"\n\nCommand: `{cmd}` (commit {git_commit()[:7] or '?'}, {time.strftime('%Y-%m-%d')})."
    print(body)
    if args.write:
        update_section(Path(args.write), "projection", "Measured here, projected", body)
    return 0


if __name__ == "__main__":
    sys.exit(main())
