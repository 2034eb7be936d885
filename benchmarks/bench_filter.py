"""The curation's filter stage (degenerate, fragment, disk and overlap checks per UV island): the
code as it was at a git revision against the code as it is, on the same split tables, in one run.

    python benchmarks/bench_filter.py [--data DIR] [--corpus realistic|base-meshes|DIR] [--limit N]
                                      [--split RUN] [--ref REV] [--repeats R] [--jobs J] [--keep DIR]
                                      [--write docs/performance.md]

Runs the ingest and split stages once (the current code, ``--jobs`` worker processes) on the corpus
(the first N model files with ``--limit``; or takes the split tables of a curation folder ``RUN``
with ``--split``), then times ``Filter.process`` shard by shard in two fresh processes: one
importing the package as it is at ``--ref`` (extracted with ``git archive``; default: ``BASELINE``,
the last commit before the filter speed-up of issue 15), one importing it as it is here; ``R``
rounds, alternating, so both see the same machine load.  Prints CPU seconds (``time.process_time``
around each shard's ``process``), islands per second and the ratio, and checks that every filter part
written by the two is identical byte for byte (sha256); with ``--write``, publishes that as the
``filter`` section of docs/performance.md (only when identical).  With ``--ref none`` it times the
current code alone.  Not a test: it takes minutes, and its absolute numbers depend on the machine and
its load.
"""
from __future__ import annotations

import argparse
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
#: the filter and overlap code before the speed-up (issue 15): the default reference
BASELINE = "da4f01a"


# ---------------------------------------------------------------- the timed worker (either code)

def worker(split: Path, out: Path) -> dict:
    """Filter every split part with the ``artuv_bench`` first on ``sys.path``; write the parts."""
    from artuv_bench.config import PIPELINES, load_config
    from artuv_bench.curate.filter import Filter
    try:
        from artuv_bench.io.store import read_part, rows_to_table, write_table
    except ImportError:  # a checkout before the layout of 2026-12-15 (the baseline)
        from artuv_bench.store import read_part, rows_to_table, write_table

    cfg = load_config(PIPELINES / "artuv200k.toml")
    stage = Filter()
    parts = sorted(split.glob("part-*.parquet"))
    cpu, wall, rows = [], [], 0
    for p in parts:
        shard = int(p.stem.split("-")[1])
        df = read_part(split, shard).to_pandas()
        t0, c0 = time.perf_counter(), time.process_time()
        res = stage.process({"split": df}, cfg)
        cpu.append(time.process_time() - c0)
        wall.append(time.perf_counter() - t0)
        rows += len(res.rows)
        write_table(out / p.name, rows_to_table(res.rows, stage.schema), stage.schema)
    import artuv_bench
    return {"cpu": cpu, "wall": wall, "rows": rows, "package": str(Path(artuv_bench.__file__).parent)}


# ---------------------------------------------------------------- the input: ingest + split

def subset(source: Path, limit: int, tmp: Path) -> Path:
    """A folder of links to the first ``limit`` model files (a glTF's or OBJ's folder comes with it)."""
    from artuv_bench.io.loaders import FORMATS
    from artuv_bench.io.sources import discover
    sub = tmp / "subset"
    loadable = set(FORMATS.values())
    for rec in [r for r in discover(source) if r.format in loadable][:limit]:
        dst = sub / rec.object_id
        dst.parent.mkdir(parents=True, exist_ok=True)
        folder = rec.format in ("gltf", "obj")
        dst.symlink_to(Path(rec.path).parent if folder else Path(rec.path), target_is_directory=folder)
    return sub


def prepare(source: Path, out: Path, jobs: int) -> int:
    """The split tables of ``source`` in ``out/split`` (as the runner writes them); returns the shards."""
    from concurrent.futures import ProcessPoolExecutor

    from artuv_bench.config import PIPELINES, load_config
    from artuv_bench.curate import runner
    from artuv_bench.curate.ingest import SOURCE_SCHEMA
    from artuv_bench.io.sources import discover
    from artuv_bench.io.store import part_name, rows_to_table, write_table

    cfg = load_config(PIPELINES / "artuv200k.toml")
    records = discover(source)
    size = cfg["run"]["shard_size"]
    shards = [records[i:i + size] for i in range(0, len(records), size)]
    for i, recs in enumerate(shards):
        write_table(out / "sources" / f"{part_name(i)}.parquet",
                    rows_to_table([r.as_row() for r in recs], SOURCE_SCHEMA), SOURCE_SCHEMA)
    n = len(shards)
    with ProcessPoolExecutor(max(1, jobs)) as pool:
        for stage in ("ingest", "split"):
            list(pool.map(runner.run_shard, [str(out)] * n, [stage] * n, range(n), [cfg] * n, ["bench"] * n))
    return n


# ---------------------------------------------------------------- the reference code

def extract(ref: str, dest: Path) -> str:
    """The package as it is at ``ref``, under ``dest``; returns the commit."""
    commit = subprocess.run(["git", "rev-parse", "--verify", f"{ref}^{{commit}}"], cwd=ROOT, capture_output=True,
                            text=True, check=True).stdout.strip()
    dest.mkdir(parents=True)
    archive = subprocess.run(["git", "archive", commit, "artuv_bench"], cwd=ROOT, capture_output=True, check=True)
    subprocess.run(["tar", "-x", "-C", str(dest)], input=archive.stdout, check=True)
    return commit


def run_worker(package_root: Path, split: Path, out: Path) -> dict:
    out.mkdir(parents=True, exist_ok=True)
    env = {**os.environ, "PYTHONPATH": str(package_root)}
    code = ("import json, sys; sys.path.insert(0, sys.argv[1]); from pathlib import Path; "
            "import importlib.util as u; s = u.spec_from_file_location('bench_filter', sys.argv[2]); "
            "m = u.module_from_spec(s); s.loader.exec_module(m); "
            "print(json.dumps(m.worker(Path(sys.argv[3]), Path(sys.argv[4]))))")
    res = subprocess.run([sys.executable, "-c", code, str(package_root), __file__, str(split), str(out)],
                         env=env, capture_output=True, text=True)
    if res.returncode:
        raise SystemExit(f"the filter run with {package_root} failed:\n{res.stderr[-3000:]}")
    info = json.loads(res.stdout.strip().splitlines()[-1])
    if Path(info["package"]).resolve() != (package_root / "artuv_bench").resolve():
        raise SystemExit(f"expected the package under {package_root}, the run imported {info['package']}")
    return info


def digests(folder: Path) -> dict[str, str]:
    from artuv_bench.io.store import sha256_file
    return {p.name: sha256_file(p) for p in sorted(folder.glob("part-*.parquet"))}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", default=os.environ.get("ARTUV_BENCH_DATA", str(ROOT.parent / "shared" / "data")))
    ap.add_argument("--corpus", default="realistic", help="realistic, base-meshes (under DATA/artist) or a folder")
    ap.add_argument("--limit", type=int, default=0, help="only the first N model files (0: all)")
    ap.add_argument("--split", default="", help="a curation folder whose split tables to filter (no ingest + split)")
    ap.add_argument("--ref", default=BASELINE, help="git revision of the reference code ('none': time this code alone)")
    ap.add_argument("--repeats", type=int, default=1, help="rounds of (reference, current)")
    ap.add_argument("--jobs", type=int, default=2, help="worker processes for ingest + split (not for the filter)")
    ap.add_argument("--keep", default="", help="keep the split and filter tables in this folder")
    ap.add_argument("--write", default=None, help="rewrite this file's 'filter' section (docs/performance.md)")
    args = ap.parse_args()

    sys.path.insert(0, str(ROOT))
    from artuv_bench.publish.perfdoc import publish

    tmp = Path(args.keep) if args.keep else Path(tempfile.mkdtemp(prefix="bench-filter-"))
    if args.keep:
        shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir(parents=True, exist_ok=True)
    try:
        if args.split:
            split = Path(args.split) / "split"
            n_shards = len(list(split.glob("part-*.parquet")))
            if not n_shards:
                raise SystemExit(f"no split tables in {split}")
            what = f"the split tables of {args.split}: {n_shards} shards"
        else:
            source = Path(args.corpus)
            if not source.is_dir():
                source = Path(args.data) / "artist" / args.corpus
            if not source.is_dir():
                raise SystemExit(f"no corpus folder {source}")
            src = subset(source, args.limit, tmp) if args.limit else source
            t0 = time.perf_counter()
            n_shards = prepare(src, tmp / "run", args.jobs)
            what = f"corpus {source}{f' (first {args.limit} model files)' if args.limit else ''}: {n_shards} shards"
            print(f"{what}, ingest + split in {time.perf_counter() - t0:.0f} s wall ({args.jobs} jobs)", flush=True)
            split = tmp / "run" / "split"

        old = None
        if args.ref != "none":
            try:
                commit = extract(args.ref, tmp / "reference")
                old = tmp / "reference"
                print(f"reference: {args.ref} = {commit[:12]} (git archive); current: {ROOT} (working tree)")
            except (OSError, subprocess.CalledProcessError) as exc:
                print(f"no reference code ({exc}): timing the current code alone")

        runs = {"reference": [], "current": []}
        for r in range(args.repeats):
            if old is not None:
                runs["reference"].append(run_worker(old, split, tmp / f"filter-reference-{r}"))
            runs["current"].append(run_worker(ROOT, split, tmp / f"filter-current-{r}"))
            print(f"round {r + 1}/{args.repeats} done", flush=True)

        islands = runs["current"][0]["rows"]
        lines = [f"Filter stage on {what}, {islands} islands; `Filter.process` shard by shard in one process "
                 f"per code, CPU seconds (`time.process_time`) summed over the shards, the reference code "
                 f"(`{args.ref}`) and this code alternating round by round.", "",
                 "| round | reference CPU s | current CPU s | ratio | reference islands/s | current islands/s |",
                 "|---:|---:|---:|---:|---:|---:|"]
        ratios = []
        for r in range(args.repeats):
            new = sum(runs["current"][r]["cpu"])
            if old is None:
                lines.append(f"| {r + 1} | | {new:.2f} | | | {islands / new:.0f} |")
                continue
            ref_s = sum(runs["reference"][r]["cpu"])
            ratios.append(ref_s / new)
            lines.append(f"| {r + 1} | {ref_s:.2f} | {new:.2f} | {ref_s / new:.1f} | {islands / ref_s:.0f} | "
                         f"{islands / new:.0f} |")
        same = True
        if old is not None:
            first_ref, first_new = runs["reference"][0]["cpu"], runs["current"][0]["cpu"]
            worst = sorted(range(n_shards), key=lambda i: -first_ref[i])[:3]
            want = digests(tmp / "filter-reference-0")
            same = all(digests(tmp / f"filter-{who}-{r}") == want
                       for who in ("reference", "current") for r in range(args.repeats))
            lines += ["", f"Speed-up (reference CPU / current CPU): median {statistics.median(ratios):.1f}x over "
                          f"{len(ratios)} round(s). Slowest shards of the reference (round 1): " + ", ".join(
                              f"part {i}: {first_ref[i]:.1f} s -> {first_new[i]:.2f} s" for i in worst) + ".",
                      f"Filter tables: {len(want)} parts, "
                      f"{'identical byte for byte (sha256)' if same else 'DIFFERENT'} across both codes and "
                      f"all rounds."]
        cmd = "python benchmarks/bench_filter.py " + " ".join(sys.argv[1:])
        publish(args.write if same else None, "filter", "Filter stage (degenerate, fragment, disk, overlap checks)",
                "\n".join(lines), f"`{cmd.strip()}`")
        return 0 if same else 1
    finally:
        if not args.keep:
            shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    sys.exit(main())
