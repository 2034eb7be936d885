"""End-to-end curation, a baseline commit's code against this checkout's, in one run.

    python benchmarks/bench_speedup.py [--baseline REV] [--corpus base,realistic] [--limit N]
                                       [--settings today,default] [--write docs/performance.md]
                                       [--keep-new DIR]

For each corpus the same curation runs twice on one core (``--jobs 1``), the baseline first and
then this checkout, each in a fresh Python process whose import path holds only that code (the
baseline is a ``git worktree`` of ``REV`` in a temporary folder).  It prints and publishes:

- wall time and islands per second per core of each, and their ratio (the speed-up);
- the CPU seconds of each stage, and the time inside Blender's ``bpy.ops.uv.unwrap``;
- whether the tables are identical: every Parquet part of every stage compared byte for byte
  (the timing sidecars, ``<stage>/_timings/``, are the only files that record time and are
  not compared).

``--settings today`` is the configuration the baseline commit curated with, restated for
both: Minimum Stretch at exactly 10 iterations (``tolerance = 0``), the default scoring.
``--settings default`` runs only this checkout at its own default (converged Minimum Stretch),
and reports the share of the time spent inside the solver.

Not a test: it takes many minutes, and its numbers depend on the machine (run it on a quiet one).
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from artuv_bench.publish.perfdoc import publish  # noqa: E402

#: the last commit before the issue-15 speed work ("today's code" of that issue)
BASELINE = "da4f01a"

#: what runs in the child process: one curation with the code on its import path
CHILD = r"""
import json, sys, time
from pathlib import Path
from artuv_bench.config import PIPELINES, load_config
from artuv_bench.curate import runner
source, manifest, out, settings, limit = sys.argv[1:6]
cfg = load_config(PIPELINES / "artuv200k.toml")
if settings == "today":
    cfg["unwrap"]["iterations"] = 10
    cfg["unwrap"]["tolerance"] = 0.0
t0 = time.perf_counter()
summary = runner.curate(source, out, cfg, jobs=1, manifest=manifest or None, progress=False, log=lambda *a: None)
wall = time.perf_counter() - t0
stages = {s: {"seconds": v.get("seconds", 0.0), "rows": v.get("rows", 0),
              "call_seconds": v.get("call_seconds", 0.0) or 0.0} for s, v in summary.items()}
print("RESULT " + json.dumps({"wall": wall, "stages": stages}))
"""


def git(*args: str) -> str:
    return subprocess.run(["git", "-C", str(ROOT), *args], check=True, capture_output=True, text=True).stdout.strip()


def curate(code: Path, source: Path, manifest: Path | None, out: Path, settings: str) -> dict:
    shutil.rmtree(out, ignore_errors=True)
    env = dict(os.environ, PYTHONPATH=str(code))
    p = subprocess.run([sys.executable, "-c", CHILD, str(source), str(manifest or ""), str(out), settings, "0"],
                       env=env, cwd=str(code), capture_output=True, text=True)
    lines = [ln for ln in p.stdout.splitlines() if ln.startswith("RESULT ")]
    if p.returncode or not lines:
        raise SystemExit(f"curation with {code} failed ({p.returncode}):\n{p.stderr[-4000:]}")
    return json.loads(lines[-1][len("RESULT "):])


def compare_tables(a: Path, b: Path) -> tuple[int, list[str]]:
    """``(parts compared, parts that differ or exist on one side only)``; timing sidecars skipped."""
    def parts(root: Path) -> dict[str, Path]:
        return {str(p.relative_to(root)): p for p in root.rglob("*.parquet") if "_timings" not in p.parts}

    pa_, pb = parts(a), parts(b)
    differ = sorted(set(pa_) ^ set(pb))
    for k in sorted(set(pa_) & set(pb)):
        if pa_[k].read_bytes() != pb[k].read_bytes():
            differ.append(k)
    return len(set(pa_) | set(pb)), differ


def subset(source: Path, limit: int, into: Path) -> Path:
    """The first ``limit`` model files of ``source`` (with their folders), as symlinks."""
    from artuv_bench.io.loaders import FORMATS
    from artuv_bench.io.sources import discover

    loadable = set(FORMATS.values())
    for rec in [r for r in discover(source) if r.format in loadable][:limit]:
        dst = into / rec.object_id
        dst.parent.mkdir(parents=True, exist_ok=True)
        folder = rec.format in ("gltf", "obj")
        dst.symlink_to(Path(rec.path).parent if folder else Path(rec.path), target_is_directory=folder)
    return into


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", default=os.environ.get("ARTUV_BENCH_DATA", str(ROOT.parent / "shared" / "data")))
    ap.add_argument("--baseline", default=BASELINE, help=f"the commit to compare against (default {BASELINE})")
    ap.add_argument("--corpus", default="realistic,base", help="comma-separated: base, realistic")
    ap.add_argument("--settings", default="today,default", help="comma-separated: today, default")
    ap.add_argument("--limit", type=int, default=0, help="only the first N model files of each corpus (0: all)")
    ap.add_argument("--write", default=str(ROOT / "docs" / "performance.md"))
    ap.add_argument("--keep", action="store_true", help="keep the curated runs (printed)")
    ap.add_argument("--keep-new", metavar="DIR", default="",
                    help="move this checkout's 10-iteration curation of each corpus to DIR/<corpus> "
                         "(the input of bench_unwrap_stage.py)")
    ap.add_argument("--compare-default", action="store_true",
                    help="also curate with the baseline at its default settings and compare those tables")
    args = ap.parse_args()
    data = Path(args.data)
    corpora = {"base": (data / "artist" / "base-meshes", data / "MANIFEST.csv"),
               "realistic": (data / "artist" / "realistic", data / "artist" / "realistic" / "MANIFEST.csv")}
    names = [c for c in args.corpus.split(",") if c]
    settings = [s for s in args.settings.split(",") if s]
    tmp = Path(tempfile.mkdtemp(prefix="artuv-speedup-"))
    old = tmp / "baseline"
    rev = git("rev-parse", "--short", args.baseline)
    git("worktree", "add", "--detach", str(old), rev)
    lines = [f"Baseline: commit `{rev}` (the code before the issue-15 speed work); new: this checkout. "
             "Each curation on one core (`--jobs 1`), baseline first, in fresh processes, same machine, same run."
             if "today" in settings or args.compare_default else
             "This checkout at its default settings (converged Minimum Stretch), one core (`--jobs 1`).", ""]
    try:
        for name in names:
            source, manifest = corpora[name]
            if args.limit:
                source = subset(source, args.limit, tmp / f"subset-{name}")
            res = {}
            if "today" in settings:
                res["old"] = curate(old, source, manifest, tmp / f"{name}-old", "today")
                res["new"] = curate(ROOT, source, manifest, tmp / f"{name}-new", "today")
                n_parts, differ = compare_tables(tmp / f"{name}-old", tmp / f"{name}-new")
                if args.keep_new:
                    dest = Path(args.keep_new) / name
                    shutil.rmtree(dest, ignore_errors=True)
                    dest.parent.mkdir(parents=True, exist_ok=True)
                    shutil.move(str(tmp / f"{name}-new"), str(dest))
            if "default" in settings:
                if args.compare_default:
                    res["default-old"] = curate(old, source, manifest, tmp / f"{name}-default-old", "default")
                res["default"] = curate(ROOT, source, manifest, tmp / f"{name}-default", "default")
            lines += report(name, res, n_parts if "today" in settings else 0,
                            differ if "today" in settings else [])
            if "default-old" in res:
                n, d = compare_tables(tmp / f"{name}-default-old", tmp / f"{name}-default")
                lines += [f"- Tables at the default settings, baseline against new: {n - len(d)} of {n} Parquet parts "
                          "byte-identical" + (f"; differ: {', '.join(d[:10])}" if d else "") + ".", ""]
    finally:
        if not args.keep:
            subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force", str(old)], capture_output=True)
            shutil.rmtree(tmp, ignore_errors=True)
        else:
            print(f"kept: {tmp}")
    lines += ["", f"Machine: {platform.processor() or platform.machine()}, {os.cpu_count()} CPUs, "
              f"Python {platform.python_version()}."]
    cmd = "python benchmarks/bench_speedup.py" + (f" --limit {args.limit}" if args.limit else "") + \
        (f" --corpus {args.corpus}" if args.corpus != "realistic,base" else "") + \
        (f" --settings {args.settings}" if args.settings != "today,default" else "") + \
        (" --compare-default" if args.compare_default else "")
    # one section per kind of run: the baseline comparison at today's settings, and this code at its default
    key, title = (("speedup", "End-to-end curation: before and after") if "today" in settings else
                  ("speedup-default", "End-to-end curation at the default settings"))
    publish(Path(args.write) if args.write else None, key, title, "\n".join(lines), f"`{cmd}`")
    return 0


def report(name: str, res: dict, n_parts: int, differ: list[str]) -> list[str]:
    def islands(r):
        return r["stages"]["split"]["rows"]

    out = [f"### {name} corpus", ""]
    cols = [k for k in ("old", "new", "default-old", "default") if k in res]
    label = {"old": "baseline, 10 it.", "new": "new, 10 it.", "default-old": "baseline, default",
             "default": "new, default (converged)"}
    out += ["| | " + " | ".join(label[c] for c in cols) + " |", "|---|" + "---:|" * len(cols)]
    out.append("| wall s (1 core) | " + " | ".join(f"{res[c]['wall']:.1f}" for c in cols) + " |")
    out.append("| islands / s / core | " + " | ".join(f"{islands(res[c]) / res[c]['wall']:.0f}" for c in cols) + " |")
    for s in res[cols[0]]["stages"]:
        out.append(f"| {s} s | " + " | ".join(f"{res[c]['stages'].get(s, {}).get('seconds', 0.0):.1f}"
                                                for c in cols) + " |")
    out.append("| inside `uv.unwrap` s | " + " | ".join(
        f"{res[c]['stages']['unwrap']['call_seconds']:.1f}" for c in cols) + " |")
    out.append("")
    if "old" in res:
        out.append(f"- **Speed-up, {name}: {res['old']['wall'] / res['new']['wall']:.2f}x** "
                   f"({islands(res['new'])} split rows).")
        out.append(f"- Tables: {n_parts - len(differ)} of {n_parts} Parquet parts byte-identical"
                   + (f"; differ: {', '.join(differ[:10])}" if differ else "") + ".")
    if "default-old" in res:
        out.append(f"- **Speed-up at the default settings, {name}: "
                   f"{res['default-old']['wall'] / res['default']['wall']:.2f}x** ({islands(res['default'])} split rows).")
    for c in cols:
        u = res[c]["stages"]["unwrap"]
        if u["seconds"]:
            out.append(f"- Unwrap stage over time inside the solver ({label[c]}): "
                       f"{u['seconds'] / max(u['call_seconds'], 1e-9):.2f}x.")
    if "default" in res:
        total = sum(v["seconds"] for v in res["default"]["stages"].values())
        out.append(f"- At the default settings, {100 * res['default']['stages']['unwrap']['call_seconds'] / total:.0f}% "
                   "of all stage time is inside the solver.")
    return out + [""]


if __name__ == "__main__":
    sys.exit(main())
