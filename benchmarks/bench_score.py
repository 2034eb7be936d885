"""The curation's score stage (render both UV islands, SSIM), old path against new, in one run.

    python benchmarks/bench_score.py [--data DIR] [--limit N] [--repeats R] [--check RUN] [--write docs/performance.md]
    python benchmarks/bench_score.py --stages RUN [RUN ...] --old CHECKOUT [--repeats R]

Curates the first N base meshes of the artist corpus once (the new code; its tables do not depend
on the scoring path), then, on the islands of that run, times the stage's ``process`` as it was
(kept below: pandas row lookups, the pixel-expanding silhouette rasteriser, scikit-image's SSIM on
the full images) and as it is, interleaved shard by shard, ``R`` times.  Every output row must be
identical (SSIM bit for bit), also with the ``normals`` style.  A second, instrumented pass
splits each path's time into its parts.  Not a test: it takes a minute or more and its absolute
numbers depend on the machine; the ratios are measured within the run.

``--stages``: the score and validate stages of kept curations (their split, unwrap and select parts,
their own configs), the package in ``CHECKOUT`` (imported beside this one as ``artuv_bench_old``)
against this code: each part's tables written by both and compared byte for byte (and with the
run's own), and each stage's CPU time, old and new interleaved part by part.
"""
from __future__ import annotations

import argparse
import os
import platform
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from artuv_bench.geometry.align import align  # noqa: E402
from artuv_bench.config import PIPELINES, load_config  # noqa: E402
from artuv_bench.curate import runner  # noqa: E402
from artuv_bench.curate import score as score_mod  # noqa: E402
from artuv_bench.curate.base import ok_rows, status  # noqa: E402
from artuv_bench.curate.split import island_arrays  # noqa: E402
from artuv_bench.publish.perfdoc import publish  # noqa: E402
from artuv_bench.geometry.render import frame, rasterize, render_uv  # noqa: E402

PARTS = ("inputs (row lookups, arrays)", "alignment (Horn)", "frame", "rasterising (2 renders)",
         "SSIM: uniform filters (scipy)", "SSIM: rest (map arithmetic, crop, mean)")


# ---------------------------------------------------------------- the old path, as it was
def reference_render(UV, F, resolution, *, style="silhouette", V=None, origin=None, scale=None):
    """render.render_uv before: every covered pixel listed, then written."""
    if style != "silhouette":
        return render_uv(UV, F, resolution, style=style, V=V, origin=origin, scale=scale)  # unchanged
    px = (UV - origin) * scale
    px[:, 1] = resolution - px[:, 1]
    _face, row, col = rasterize(px[F], resolution)
    img = np.zeros((resolution, resolution))
    img[row, col] = 1.0
    return img


def reference_ssim(a, b):
    from skimage.metrics import structural_similarity
    return structural_similarity(a, b, data_range=1.0, channel_axis=-1 if a.ndim == 3 else None)


def reference_score(V, F, uv_artist, uv_unwrap, *, resolution, style, allow_reflection, margin_px):
    al = align(uv_unwrap, uv_artist, F, allow_reflection=allow_reflection)
    origin, scale = frame(al.source, al.target, resolution=resolution, margin_px=margin_px)
    kw = dict(style=style, V=V, origin=origin, scale=scale)
    a = reference_render(al.target, F, resolution, **kw)
    b = reference_render(al.source, F, resolution, **kw)
    ssim = reference_ssim(a, b)
    return {"ssim": float(ssim), "l1_aligned": al.l1, "rotation_deg": al.angle_deg, "reflected": al.reflected}


def reference_process(inputs, cfg):
    """Score.process before (rows only)."""
    c = cfg["score"]
    unwrapped = ok_rows(inputs["unwrap"])
    if not len(unwrapped):
        return []
    geo = inputs["split"].set_index("island_id")
    rows = []
    for u in unwrapped.to_dict("records"):
        V, F, uv = island_arrays(geo.loc[u["island_id"]])
        uvm = np.asarray(u["uv_unwrap"], dtype=np.float64).reshape(-1, 2)
        row = {"island_id": u["island_id"], "object_id": u["object_id"]}
        try:
            row.update(reference_score(V, F, uv, uvm, resolution=c["resolution"], style=c["style"],
                                       allow_reflection=c["allow_reflection"], margin_px=c["margin_px"]))
            row.update(status())
        except Exception as exc:
            row.update(ssim=float("nan"), l1_aligned=float("nan"), rotation_deg=float("nan"), reflected=False)
            row.update(status("score_exception", f"{type(exc).__name__}: {exc}"[:400], dropped=False))
        rows.append(row)
    return rows


def new_process(inputs, cfg):
    return score_mod.Score().process(inputs, cfg).rows


# ---------------------------------------------------------------- instrumented breakdown
class FilterClock:
    """Adds up the time inside scipy.ndimage.uniform_filter while installed (both paths call it)."""

    def __init__(self):
        import scipy.ndimage
        import skimage.metrics._structural_similarity as sk
        self.targets = [(scipy.ndimage, "uniform_filter"), (sk, "uniform_filter")]
        self.seconds = 0.0

    def __enter__(self):
        self.saved = [getattr(m, n) for m, n in self.targets]
        original = self.saved[0]

        def timed(*args, **kw):
            t = time.perf_counter()
            try:
                return original(*args, **kw)
            finally:
                self.seconds += time.perf_counter() - t
        for m, n in self.targets:
            setattr(m, n, timed)
        return self

    def __exit__(self, *exc):
        for (m, n), f in zip(self.targets, self.saved):
            setattr(m, n, f)


def _inputs(inputs, new: bool) -> list:
    """Each ok island's ``((V, F, uv), uv_unwrap)``, looked up as each path does."""
    unwrapped = ok_rows(inputs["unwrap"])
    if new:
        split = inputs["split"]
        at = pd.Index(split["island_id"]).get_indexer(unwrapped["island_id"].to_numpy())
        geometry = zip(*(split[k].to_numpy()[at] for k in ("vertices", "faces", "uv")))
        return [(island_arrays({"vertices": v, "faces": f, "uv": u}), uvu)
                for (v, f, u), uvu in zip(geometry, unwrapped["uv_unwrap"].to_numpy())]
    geo = inputs["split"].set_index("island_id")
    return [(island_arrays(geo.loc[u["island_id"]]), u["uv_unwrap"]) for u in unwrapped.to_dict("records")]


def _island(item, c, new: bool, clock: "FilterClock") -> list[float]:
    """One island's work on one path: seconds per part (``PARTS[1:]``)."""
    (V, F, uv), uv_unwrap = item
    t0 = time.perf_counter()
    uvm = np.asarray(uv_unwrap, dtype=np.float64).reshape(-1, 2)
    al = align(uvm, uv, F, allow_reflection=c["allow_reflection"])
    _ = al.l1, al.angle_deg
    t1 = time.perf_counter()
    origin, scale = frame(al.source, al.target, resolution=c["resolution"], margin_px=c["margin_px"])
    t2 = time.perf_counter()
    kw = dict(style=c["style"], V=V, origin=origin, scale=scale)
    if new:
        a, b = render_uv(np.stack([al.target, al.source]), F, c["resolution"], **kw)
    else:
        a, b = (reference_render(U, F, c["resolution"], **kw) for U in (al.target, al.source))
    t3 = time.perf_counter()
    f0 = clock.seconds
    if new:
        score_mod.structural_similarity(a, b, data_range=1.0, channel_axis=-1 if a.ndim == 3 else None)
    else:
        reference_ssim(a, b)
    t4 = time.perf_counter()
    filt = clock.seconds - f0
    return [t1 - t0, t2 - t1, t3 - t2, filt, t4 - t3 - filt]


def breakdown(shards, cfg, repeats: int) -> tuple[dict, dict]:
    """Both paths' work, part by part, island by island (alternating which path goes first);
    each island's and shard's least time over the repeats, summed."""
    c = cfg["score"]
    inputs_s = np.full((2, repeats, len(shards)), np.inf)
    per_island: dict[bool, list] = {False: [], True: []}
    flip = False
    with FilterClock() as clock:
        for r in range(repeats):
            k = 0
            for j, inputs in enumerate(shards):
                items = {}
                for new in (flip, not flip):
                    t = time.perf_counter()
                    items[new] = _inputs(inputs, new)
                    inputs_s[int(new), r, j] = time.perf_counter() - t
                for a, b in zip(items[False], items[True]):
                    for new in (flip, not flip):
                        parts = _island(a if not new else b, c, new, clock)
                        if r == 0:
                            per_island[new].append(np.full((repeats, len(parts)), np.inf))
                        per_island[new][k][r] = parts
                    flip = not flip
                    k += 1
    out = []
    for new in (False, True):
        best = np.sum([t.min(axis=0) for t in per_island[new]], axis=0)
        out.append({PARTS[0]: float(inputs_s[int(new)].min(axis=0).sum()), **dict(zip(PARTS[1:], best.tolist()))})
    return out[0], out[1]


# ---------------------------------------------------------------- main
def same_rows(r1: list[dict], r2: list[dict]) -> tuple[bool, float, int]:
    """(identical, max |ssim difference|, rows compared); floats compared bit for bit."""
    if len(r1) != len(r2):
        return False, float("inf"), 0
    ok, worst = True, 0.0
    for a, b in zip(r1, r2):
        if a.keys() != b.keys():
            return False, float("inf"), len(r1)
        for k in a:
            x, y = a[k], b[k]
            if isinstance(x, float):
                ok &= np.float64(x).tobytes() == np.float64(y).tobytes()
            else:
                ok &= x == y
        if np.isfinite(a["ssim"]) and np.isfinite(b["ssim"]):
            worst = max(worst, abs(a["ssim"] - b["ssim"]))
    return bool(ok), worst, len(r1)


def check_run(run: Path) -> tuple[int, int, int, float]:
    """Recompute ``run``'s score parts from its split and unwrap parts, with its config:
    ``(parts, byte-identical parts, rows, max |ssim difference|)``."""
    import json

    from artuv_bench.io.store import rows_to_table, write_table
    cfg = json.loads((run / "run.json").read_text())["config"]
    parts = sorted((run / "score").glob("part-*.parquet"))
    same, n_rows, worst = 0, 0, 0.0
    with tempfile.TemporaryDirectory() as tmp:
        for p in parts:
            rows = new_process({k: pq.read_table(run / k / p.name).to_pandas() for k in ("split", "unwrap")}, cfg)
            mine = Path(tmp) / p.name
            write_table(mine, rows_to_table(rows, score_mod.Score.schema), score_mod.Score.schema)
            same += mine.read_bytes() == p.read_bytes()
            old = pq.read_table(p).column("ssim").to_numpy(zero_copy_only=False)
            new = np.array([r["ssim"] for r in rows])
            if len(old) == len(new):
                fin = np.isfinite(old) & np.isfinite(new)
                worst = max(worst, float(np.abs(old[fin] - new[fin]).max(initial=0.0)))
            else:
                worst = float("inf")
            n_rows += len(rows)
    return len(parts), same, n_rows, worst


def load_old(root: Path):
    """The package in checkout ``root`` imported under another name (``artuv_bench_old``), beside the new one.

    The package imports itself only relatively, so the old modules see only each other."""
    import importlib.util
    spec = importlib.util.spec_from_file_location("artuv_bench_old", Path(root) / "artuv_bench" / "__init__.py",
                                                  submodule_search_locations=[str(Path(root) / "artuv_bench")])
    module = importlib.util.module_from_spec(spec)
    sys.modules["artuv_bench_old"] = module
    spec.loader.exec_module(module)
    import importlib
    return {name: getattr(importlib.import_module(f"artuv_bench_old.curate.{name}"), name.capitalize())
            for name in ("score", "validate")}


def compare_stages(runs: list[Path], old_root: Path, repeats: int) -> tuple[list[str], bool]:
    """Score and Validate ``process`` of the old checkout and of this code on every part of ``runs``
    (their own split, unwrap and select parts and configs): the tables written by both, compared byte
    for byte (and with the run's own), and each stage's CPU time, old and new interleaved part by part,
    alternating which goes first; each part's least time over ``repeats`` passes, summed."""
    import json

    from artuv_bench.curate.validate import Validate
    from artuv_bench.io.store import rows_to_table, write_table
    old = load_old(old_root)
    new = {"score": score_mod.Score, "validate": Validate}
    lines, ok = [], True
    for run in runs:
        cfg = json.loads((run / "run.json").read_text())["config"]
        for stage in ("score", "validate"):
            cls = new[stage]
            parts = sorted((run / stage).glob("part-*.parquet"))
            shards = [{k: pq.read_table(run / k / p.name).to_pandas() for k in cls.inputs} for p in parts]
            same = same_run = n_rows = 0
            with tempfile.TemporaryDirectory() as tmp:
                for p, inputs in zip(parts, shards):
                    files = []
                    for which, c in (("old", old[stage]), ("new", cls)):
                        rows = c().process(inputs, cfg).rows
                        f = Path(tmp) / f"{which}-{p.name}"
                        write_table(f, rows_to_table(rows, cls.schema), cls.schema)
                        files.append(f.read_bytes())
                        if which == "new":
                            n_rows += len(rows)
                    same += files[0] == files[1]
                    same_run += files[1] == p.read_bytes()
            best = np.full((2, repeats, len(shards)), np.inf)
            for k in range(repeats):
                for j, inputs in enumerate(shards):
                    for is_new in ((False, True) if (k + j) % 2 == 0 else (True, False)):
                        c = cls if is_new else old[stage]
                        t = time.process_time()
                        c().process(inputs, cfg)
                        best[int(is_new), k, j] = time.process_time() - t
            t_old, t_new = best.min(axis=1).sum(axis=1)
            line = (f"- `{run}`, {stage}: {len(parts)} parts, {n_rows} rows; old and new tables byte-identical in "
                    f"**{same} of {len(parts)}** parts ({same_run} of {len(parts)} also equal the run's own); CPU s "
                    f"old {t_old:.2f}, new {t_new:.2f}: **{t_old / t_new:.2f}x** (least of {repeats}, interleaved)")
            print(line, flush=True)
            lines.append(line)
            if same != len(parts):
                ok = False
                print(f"ERROR: the new {stage} stage changed a table", file=sys.stderr)
    return lines, ok


def import_seconds(statement: str) -> float:
    """Seconds to run an import ``statement`` in a fresh interpreter (what each worker process pays once)."""
    code = f"import time; t = time.perf_counter(); {statement}; print(time.perf_counter() - t)"
    return float(subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout)


def subset(source: Path, limit: int, tmp: Path) -> Path:
    from artuv_bench.io.sources import discover
    recs = [r for r in discover(source) if "base-meshes" in Path(r.path).parts]
    sub = tmp / "subset"
    for rec in recs[:limit]:
        dst = sub / rec.object_id
        dst.parent.mkdir(parents=True, exist_ok=True)
        dst.symlink_to(Path(rec.path).parent if rec.format in ("gltf", "obj") else Path(rec.path),
                       target_is_directory=rec.format in ("gltf", "obj"))
    return sub


def table(T_old: dict, T_new: dict) -> list[str]:
    tot_old, tot_new = sum(T_old.values()), sum(T_new.values())
    lines = ["| part | before s | before share | after s | after share | speed-up |", "|---|---:|---:|---:|---:|---:|"]
    for p in PARTS:
        o, n = T_old.get(p, 0.0), T_new.get(p, 0.0)
        lines.append(f"| {p} | {o:.2f} | {100 * o / tot_old:.0f}% | {n:.2f} | {100 * n / tot_new:.0f}% | "
                     f"{o / n if n else float('inf'):.1f}x |")
    lines.append(f"| **total** | {tot_old:.2f} | 100% | {tot_new:.2f} | 100% | **{tot_old / tot_new:.2f}x** |")
    return lines


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--data", default=os.environ.get("ARTUV_BENCH_DATA", str(ROOT.parent / "shared" / "data")))
    ap.add_argument("--limit", type=int, default=100, help="the first N base meshes (0: the whole corpus)")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--write", default=None, help="rewrite this file's 'score' section (docs/performance.md)")
    ap.add_argument("--check", default=None, metavar="RUN",
                    help="also recompute every score part of this earlier curation (its own config) with the new "
                         "code and compare the files byte for byte")
    ap.add_argument("--stages", nargs="+", default=None, metavar="RUN",
                    help="instead: the score and validate stages of these curations (kept with their split, unwrap "
                         "and select parts), the checkout --old against this code: tables byte for byte, CPU time")
    ap.add_argument("--old", default=None, help="with --stages: a checkout of the code to compare against")
    args = ap.parse_args()
    if args.stages:
        if not args.old:
            ap.error("--stages needs --old")
        _lines, ok = compare_stages([Path(r) for r in args.stages], Path(args.old), args.repeats)
        return 0 if ok else 1
    data = Path(args.data)
    cfg = load_config(PIPELINES / "artuv200k.toml")
    tmp = Path(tempfile.mkdtemp(prefix="artuv-bench-score-"))
    try:
        source = subset(data / "artist", args.limit, tmp) if args.limit else data / "artist"
        out = tmp / "out"
        t0 = time.perf_counter()
        summary = runner.curate(source, out, cfg, jobs=1, manifest=data / "MANIFEST.csv", progress=False)
        curate_s = time.perf_counter() - t0
        parts = sorted(p.name for p in (out / "unwrap").glob("part-*.parquet"))
        t0 = time.perf_counter()
        shards = [{n: pq.read_table(out / n / p).to_pandas() for n in ("split", "unwrap")} for p in parts]
        read_s = time.perf_counter() - t0
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    n_islands = sum(len(ok_rows(s["unwrap"])) for s in shards)
    print(f"{len(shards)} shards, {n_islands} unwrapped islands; curation {curate_s:.1f} s; reading the "
          f"split and unwrap parts {read_s:.2f} s", flush=True)

    imports = {"scipy.ndimage": import_seconds("import scipy.ndimage"),
               "skimage": import_seconds("from skimage.metrics import structural_similarity")}
    reference_process(shards[0], cfg), new_process(shards[0], cfg)  # warm both paths

    # equality: every row, SSIM bit for bit, with the configured style and with "normals"
    checks = []
    for style in (cfg["score"]["style"], "normals" if cfg["score"]["style"] != "normals" else "silhouette"):
        c2 = {**cfg, "score": {**cfg["score"], "style": style}}
        ref = [r for s in shards for r in reference_process(s, c2)]
        new = [r for s in shards for r in new_process(s, c2)]
        checks.append((style, *same_rows(ref, new)))
        _style, ok, worst, n = checks[-1]
        print(f"{style}: identical {ok}, max |ssim difference| {worst:.3g} over {n} rows", flush=True)
    if not all(c[1] for c in checks):
        print("ERROR: the new path changed the scores", file=sys.stderr)
        return 1

    # speed: the whole process(), old and new interleaved shard by shard, alternating which goes first;
    # each shard's least time over the repeats (the machine is shared), summed
    best = np.full((2, args.repeats, len(shards)), np.inf)
    for k in range(args.repeats):
        for j, s in enumerate(shards):
            for new in ((False, True) if (k + j) % 2 == 0 else (True, False)):
                t = time.perf_counter()
                (new_process if new else reference_process)(s, cfg)
                best[int(new), k, j] = time.perf_counter() - t
    t_old, t_new = best.min(axis=1).sum(axis=1)
    total_old, total_new = best.sum(axis=(1, 2))
    speedup = t_old / t_new
    print(f"process(): old {t_old:.2f} s, new {t_new:.2f} s over {n_islands} islands (least of {args.repeats}): "
          f"speed-up {speedup:.2f}x (all passes summed: {total_old / total_new:.2f}x)", flush=True)
    out_rows = [new_process(s, cfg) for s in shards]
    t = time.perf_counter()
    for rows in out_rows:  # as the store writes a part
        pq.write_table(pa.Table.from_pylist(rows, schema=score_mod.Score.schema), pa.BufferOutputStream(),
                       compression="zstd")
    write_s = time.perf_counter() - t

    # where the time goes: each path instrumented, island by island, alternating which goes first
    T_old, T_new = breakdown(shards, cfg, args.repeats)
    rows = table(T_old, T_new)
    print("\n".join(rows))

    check_line = []
    if args.check:
        n_parts, same, n_rows, worst = check_run(Path(args.check))
        check_line = [f"- Equality against an earlier curation, `{args.check}` (written by the code of its day): its "
                      f"{n_parts} score parts recomputed with the new code, **{same} of {n_parts} byte-identical** "
                      f"({n_rows} islands, max abs SSIM difference {worst:.0e})."]
        print(check_line[0], flush=True)
        if same != n_parts:
            print("ERROR: an earlier run's score table changed", file=sys.stderr)
            return 1

    c = cfg["score"]
    lines = [
        f"The score stage's `process` on the islands of one curation of the first {args.limit or 'all'} base meshes "
        f"({n_islands} unwrapped islands in {len(shards)} shards; {c['style']} renders at {c['resolution']} px, "
        f"SSIM with a 7-pixel uniform window). It was the slowest stage of the full curation (section above).",
        "",
        f"- **Speed-up of the stage's `process`: {speedup:.2f}x** (old {t_old:.2f} s, new {t_new:.2f} s: each "
        f"shard's least time over {args.repeats} passes, old and new interleaved shard by shard; all passes "
        f"summed instead: {total_old / total_new:.2f}x).",
        *(f"- Equality, `{style}` style: every output row identical, SSIM bit for bit "
          f"(max abs difference {worst:.0e} over {n} islands)." for style, _ok, worst, n in checks),
        *check_line,
        "",
        f"Where the time goes (both paths instrumented, island by island, alternating which runs first; "
        f"each island's least time over {args.repeats} passes, summed):",
        "",
        *rows,
        "",
        "Not in the table, outside `process`: reading its inputs (split and unwrap parts, parquet to pandas) "
        f"took {read_s:.2f} s for all shards and writing its rows (pyarrow table, zstd parquet) about "
        f"{write_s:.2f} s; once per worker process, importing scipy.ndimage takes "
        f"{imports['scipy.ndimage']:.2f} s and scikit-image's metrics (scipy.ndimage included) "
        f"{imports['skimage']:.2f} s "
        "(the new path imports scikit-image only if it falls back to it).",
        "",
        "What changed (outputs unchanged: this run compares every row of both paths, and "
        "`tests/test_align_score.py` checks each new piece against the old one bit for bit):",
        "",
        "- SSIM (`artuv_bench.metrics.similarity.structural_similarity`): scikit-image's value bit for bit, but the "
        "uniform filters and the SSIM map are computed only on the bounding box of both silhouettes grown by "
        "4 pixels. scipy's uniform filter is a running sum, so outside that box the filtered images are "
        "exactly 0 (above, left) or repeat the box's last row or column (below, right); the SSIM map is "
        "exactly 1 or repeats the box's edges there. The full map is rebuilt from the box and averaged as "
        "scikit-image does (same values, same summation order). For 0/1 silhouettes `x * x == x`, so "
        "3 filters instead of 5.",
        "- Silhouettes (`artuv_bench.geometry.render.silhouette`): the rasteriser's row spans (unchanged) are merged "
        "into runs of the flattened image and the image is laid out run by run (`np.repeat`), instead of "
        "listing and writing every covered pixel; both layouts of an island go through one rasteriser call "
        "(`render_uv` takes a stack of layouts).",
        "- SSIM map arithmetic: in place, and `ux * ux` is shared by `vx` and `ux ** 2` (the same product).",
        "- `Score.process`: positional look-ups into the split table instead of a `DataFrame.loc` per island.",
        "",
        f"- Curation of this subset took {curate_s:.1f} s (stage seconds: "
        + ", ".join(f"{k} {v['seconds']:.1f}" for k, v in summary.items()) + ").",
        f"- Machine: {platform.processor() or platform.machine()}, {os.cpu_count()} CPUs, Python "
        f"{platform.python_version()}; shared with other work, so only the ratios mean much.",
    ]
    cmd = ("python benchmarks/bench_score.py" + (f" --limit {args.limit}" if args.limit != 100 else "")
           + (f" --check {args.check}" if args.check else ""))
    publish(args.write, "score", "Scoring stage profile", "\n".join(lines), f"`{cmd}`")
    return 0


if __name__ == "__main__":
    sys.exit(main())
