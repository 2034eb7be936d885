"""Parse once (issue 15): the CPU time of ingest + split with ingest's parse handed to split, against
both stages parsing every file, measured in one run (interleaved) on the realistic corpus.

    python benchmarks/bench_parse.py [--data DIR] [--repeats 2] [--limit N] [--write docs/performance.md]

"Before" runs the stages' ``process`` (which sees no run folder: split parses every file again, the
code of main da4f01a); "after" runs ``process_shard`` as the runner does (ingest writes
``ingest/_parsed/``, split reads it and removes it).  Both write the same parts; the split parts are
compared byte for byte.  CPU is this process's (``time.process_time``): the realistic corpus has no
format read through Blender's importer, whose CPU would be in its child process.  Not a test: its
numbers depend on the machine and on what else runs on it.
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

import bpy  # noqa: E402,F401  (before pymeshlab, as in every process)

from artuv_bench.config import PIPELINES, load_config  # noqa: E402
from artuv_bench.curate import parsed, runner  # noqa: E402
from artuv_bench.curate.base import Shard  # noqa: E402
from artuv_bench.publish.perfdoc import publish  # noqa: E402
from artuv_bench.io.sources import discover  # noqa: E402
from artuv_bench.io.store import read_part, rows_to_table, write_json, write_table  # noqa: E402


def ingest_split(records, cfg: dict, out: Path, hand_over: bool) -> dict:
    """CPU seconds of ingest and split over every shard, the hand-over's peak size and the split parts."""
    shutil.rmtree(out, ignore_errors=True)
    shards, source_fps = runner._plan_sources(records, cfg["run"]["shard_size"])
    fps = runner._plan(cfg, source_fps)
    runner._write_sources(out, shards, source_fps, [False] * len(shards))
    cpu = {"ingest": 0.0, "split": 0.0}
    peak, split_parts = 0, []
    for name in ("ingest", "split"):
        stage = runner.BY_NAME[name]
        for i in range(len(shards)):
            inputs = {n: read_part(out / n, i).to_pandas() for n in stage.inputs}
            shard = Shard(out, i, fps[name][i])
            c0 = time.process_time()
            res = stage.process_shard(inputs, cfg, shard) if hand_over else stage.process(inputs, cfg)
            cpu[name] += time.process_time() - c0
            part = out / name / f"part-{i:05d}.parquet"
            write_table(part, rows_to_table(res.rows, stage.schema), stage.schema)
            write_json(out / name / "_markers" / f"part-{i:05d}.json", {"fingerprint": shard.fingerprint})
            if name == "split":
                split_parts.append(part.read_bytes())
                c0 = time.process_time()
                if hand_over:
                    stage.shard_done(shard)
                cpu[name] += time.process_time() - c0
        if name == "ingest":
            peak = sum(p.stat().st_size for p in (out / "ingest" / parsed.FOLDER).glob("*.npz")) \
                if (out / "ingest" / parsed.FOLDER).is_dir() else 0
    left = list((out / "ingest" / parsed.FOLDER).glob("*.npz")) if (out / "ingest" / parsed.FOLDER).is_dir() else []
    return {**cpu, "total": cpu["ingest"] + cpu["split"], "peak_bytes": peak, "left": len(left),
            "split_parts": split_parts}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--data", default=os.environ.get("ARTUV_BENCH_DATA", str(ROOT.parent / "shared" / "data")))
    ap.add_argument("--repeats", type=int, default=2, help="before/after pairs, interleaved (ABBA ...)")
    ap.add_argument("--limit", type=int, default=0, help="only the first N source records (0: all)")
    ap.add_argument("--write", default=None, help="also rewrite this section of a Markdown file "
                                                  "(docs/performance.md); by default it is only printed")
    args = ap.parse_args()
    src = Path(args.data) / "artist" / "realistic"
    records = discover(src, manifest=src / "MANIFEST.csv")
    records = records[: args.limit] if args.limit else records
    cfg = load_config(PIPELINES / "artuv200k.toml")
    tmp = Path(tempfile.mkdtemp(prefix="bench-parse-"))
    runs = {False: [], True: []}
    try:  # warm-up, not counted: imports (trimesh's readers, pycollada, Draco) on one file of each format
        firsts = list({r.format: r for r in reversed(records)}.values())
        for hand_over in (False, True):
            ingest_split(firsts, cfg, tmp / "warm-up", hand_over)
        for r in range(args.repeats):
            for hand_over in ((False, True) if r % 2 == 0 else (True, False)):
                runs[hand_over].append(ingest_split(records, cfg, tmp / f"{int(hand_over)}-{r}", hand_over))
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    before, after = runs[False], runs[True]
    same = all(a["split_parts"] == before[0]["split_parts"] for a in before + after)
    total = {k: sum(x["total"] for x in v) for k, v in (("before", before), ("after", after))}
    lines = [f"Corpus: `{src}` ({len(records)} source records), {args.repeats} before/after pairs, interleaved; "
             f"CPU seconds of this process in each stage's processing.", "",
             "| run | ingest CPU s | split CPU s | ingest + split CPU s |", "|---|---:|---:|---:|"]
    for label, v in (("before (split parses again)", before), ("after (ingest's parse handed over)", after)):
        lines += [f"| {label} | {x['ingest']:.2f} | {x['split']:.2f} | {x['total']:.2f} |" for x in v]
    ratio = {k: sum(x[k] for x in after) / sum(x[k] for x in before) for k in ("ingest", "split")}
    lines += ["",
              f"- **Ratio after / before, ingest + split CPU: {total['after'] / total['before']:.3f}** "
              f"(ingest {ratio['ingest']:.3f}, split {ratio['split']:.3f}).",
              f"- Hand-over on disk after ingest: {after[0]['peak_bytes'] / 1e6:.1f} MB; left after split: "
              f"{after[0]['left']} files.",
              f"- Split parts byte-identical before and after: {same}.",
              f"- Machine: {platform.processor() or platform.machine()}, {os.cpu_count()} CPUs, "
              f"Python {platform.python_version()}."]
    cmd = "`python benchmarks/bench_parse.py" + (f" --repeats {args.repeats}" if args.repeats != 2 else "") + \
        (f" --limit {args.limit}" if args.limit else "") + "`"
    publish(args.write, "parse", "Parse once (ingest hands its parse to split)", "\n".join(lines), cmd)
    return 0 if same else 1


if __name__ == "__main__":
    sys.exit(main())
