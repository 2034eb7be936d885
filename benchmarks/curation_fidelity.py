"""What the curation's SSIM band holds: Minimum Stretch iterations, backends and scoring variants.

    python benchmarks/curation_fidelity.py --run base=RUN --run realistic=RUN [--per-corpus 800]
                                           [--jobs 2] [--cache runs/fidelity] [--write docs/curation.md]

Not a speed benchmark: a validation of the dataset's meaning (issue 11).  From each curation run
(its ``split`` and ``filter`` tables) it draws a deterministic sample of the islands the filter
kept (ranked by the sha256 of the island id), and for every sampled island computes

- Blender's Minimum Stretch at 10, 25, 50 and 100 iterations and to convergence (the stopping
  rule of :mod:`artuv_bench.solvers`), libigl's SLIM to convergence, and libigl's LSCM (two
  boundary pins), with the time inside each solver, the scale-free symmetric Dirichlet energy
  and the scale-free ArtUV distortion of each layout;
- the SSIM to the artist UV of these layouts under every scoring variant of :data:`VARIANTS`
  (alignment, mirroring, render style, resolution: the ``[score]`` config);

caches one row per island (``--cache``) and writes three tables into ``docs/curation.md``
(sections between ``<!-- fidelity-...:start/end -->`` markers): iterations, backends, variants.

The band is the paper's: 0.5 <= SSIM <= 0.8.  "Reproduced": an automatic layout (converged
Minimum Stretch or LSCM) scores above the band's upper bound against the artist UV, i.e. the
island needs no artist to look like that.  A band that holds artist edits has a low reproduced share.
"""
from __future__ import annotations

import argparse
import hashlib
import json
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

LO, HI = 0.5, 0.8
FIXED = (10, 25, 50, 100)
BUDGET, TOL = 640, 1e-5
#: name -> (alignment, allow_reflection, style, resolution); the first is the old default
VARIANTS: dict[str, tuple[str, bool, str, int]] = {
    "rotate+mirror, silhouette, 256 (old default)": ("rotate", True, "silhouette", 256),
    "rotate+mirror, normals, 256": ("rotate", True, "normals", 256),
    "rotate+mirror, both, 256": ("rotate", True, "both", 256),
    "rotate+mirror, silhouette, 64": ("rotate", True, "silhouette", 64),
    "rotate+mirror, normals, 128": ("rotate", True, "normals", 128),
    "rotate+mirror, silhouette, 128": ("rotate", True, "silhouette", 128),
    "rotate+mirror, both, 128": ("rotate", True, "both", 128),
    "rotate+mirror, normals, 64": ("rotate", True, "normals", 64),
    "axis+mirror, silhouette, 256": ("axis", True, "silhouette", 256),
    "axis+mirror, normals, 256": ("axis", True, "normals", 256),
    "axis+mirror, both, 256": ("axis", True, "both", 256),
    "axis+mirror, silhouette, 64": ("axis", True, "silhouette", 64),
    "axis+mirror, silhouette, 128": ("axis", True, "silhouette", 128),
    "axis+mirror, normals, 128": ("axis", True, "normals", 128),
    "axis+mirror, both, 128": ("axis", True, "both", 128),
    "axis+mirror, normals, 64": ("axis", True, "normals", 64),
    "axis, no mirror, silhouette, 256": ("axis", False, "silhouette", 256),
    "translate_scale+mirror, silhouette, 256": ("translate_scale", True, "silhouette", 256),
    "box+mirror, silhouette, 256": ("box", True, "silhouette", 256),
    "none, silhouette, 256": ("none", False, "silhouette", 256),
}
#: variants whose SSIM is also computed for every iteration setting and the libigl backend
FULL = ("rotate+mirror, silhouette, 256 (old default)", "axis+mirror, both, 128",
        "axis+mirror, silhouette, 256", "axis+mirror, normals, 256", "axis+mirror, both, 256")
#: the default of artuv_bench/pipelines/artuv200k.toml (chosen from the variants table)
CHOSEN = "axis+mirror, both, 128"
BASE_LAYOUTS = ("ms10", "ms_conv", "lscm")
ALL_LAYOUTS = ("ms10", "ms25", "ms50", "ms100", "ms_conv", "slim_conv", "lscm")


def key(v: str) -> str:
    return hashlib.sha1(v.encode()).hexdigest()[:8]


def sample(run: Path, n: int, prefix: str = "") -> pd.DataFrame:
    """``n`` filter-kept islands of a run (of the objects whose id starts with ``prefix``)."""
    parts = sorted((run / "split").glob("part-*.parquet"))
    split = pd.concat([pd.read_parquet(p) for p in parts], ignore_index=True)
    filt = pd.concat([pd.read_parquet(p, columns=["island_id", "status"])
                      for p in sorted((run / "filter").glob("part-*.parquet"))], ignore_index=True)
    kept = split[split["island_id"].isin(set(filt.loc[filt["status"] == "ok", "island_id"]))
                 & split["object_id"].str.startswith(prefix)].copy()
    kept["rank"] = [hashlib.sha256(i.encode()).hexdigest() for i in kept["island_id"]]
    return kept.sort_values("rank").head(n).reset_index(drop=True)


def island_row(r: dict, only: tuple[str, ...] | None = None) -> dict:
    """Every layout and score of one island; with ``only``, just the base layouts' SSIMs under
    those variants (to extend a cache with new variants)."""
    from artuv_bench.metrics.similarity import ssim_score
    from artuv_bench.curate.split import island_arrays
    from artuv_bench.metrics.distortion import layout_distortion_scale_free as distortion_sf
    from artuv_bench.solvers import NotConverged, UnwrapError, sd_energy, unwrap_chart
    from artuv_bench.solvers.lscm import lscm

    V, F, uv_art = island_arrays(r)
    out = {"island_id": r["island_id"], "object_id": r["object_id"], "corpus": r["corpus"],
           "n_vertices": len(V), "energy_artist": sd_energy(V, F, uv_art),
           "distortion_artist": distortion_sf(V, F, uv_art)}
    layouts = {}
    solvers = [*[(f"ms{k}", (lambda k=k: unwrap_chart(V, F, "blender", k))) for k in FIXED],
               ("ms_conv", lambda: unwrap_chart(V, F, "blender", BUDGET, TOL)),
               ("slim_conv", lambda: unwrap_chart(V, F, "slim", BUDGET, TOL))]
    if only is not None:
        out = {"island_id": r["island_id"]}
        want = set(ALL_LAYOUTS) if any(v in FULL for v in only) else set(BASE_LAYOUTS)
        solvers = [x for x in solvers if x[0] in want]
    for name, call in solvers:
        try:
            res = call()
            ok = True
        except NotConverged as exc:
            res, ok = exc.result, False
        except UnwrapError as exc:
            out[f"{name}_error"] = exc.reason
            continue
        layouts[name] = res.uv
        out.update({f"{name}_seconds": res.call_seconds, f"{name}_iterations": res.iterations,
                    f"{name}_converged": ok, f"{name}_energy": res.energy,
                    f"{name}_distortion": distortion_sf(V, F, res.uv)})
    try:
        layouts["lscm"], out["lscm_seconds"] = lscm(V, F)  # artuv_bench.solvers.lscm
        out["lscm_energy"], out["lscm_distortion"] = sd_energy(V, F, layouts["lscm"]), distortion_sf(V, F, layouts["lscm"])
    except Exception as exc:  # noqa: BLE001 - a failed LSCM is a result
        out["lscm_error"] = type(exc).__name__
    for vname, (alignment, mirror, style, res_px) in VARIANTS.items():
        if only is not None and vname not in only:
            continue
        names = ALL_LAYOUTS if vname in FULL else BASE_LAYOUTS
        for lname in names:
            if lname in layouts:
                s = ssim_score(V, F, uv_art, layouts[lname], resolution=res_px, style=style,
                               allow_reflection=mirror, alignment=alignment)
                out[f"ssim_{key(vname)}_{lname}"] = s["ssim"]
                if lname == "ms_conv" and vname == next(iter(VARIANTS)):
                    out["rotation_deg"], out["reflected"] = s["rotation_deg"], s["reflected"]
    if "ms_conv" in layouts and only is None:
        for style in ("silhouette", "normals"):
            out[f"affine_{style}"] = ssim_score(V, F, uv_art, layouts["ms_conv"], resolution=256, style=style,
                                                alignment="affine")["ssim"]
    return out


def _chunk(rows: list[dict], only=None) -> list[dict]:
    import bpy  # noqa: F401  (before anything that loads pymeshlab)

    return [island_row(r, only) for r in rows]


def compute(runs: dict[str, tuple[Path, str]], per_corpus: int, jobs: int, cache: Path) -> pd.DataFrame:
    from joblib import Parallel, delayed

    cache.mkdir(parents=True, exist_ok=True)
    frames = []
    for corpus, (run, prefix) in runs.items():
        path = cache / f"{corpus}-{per_corpus}.parquet"
        if path.is_file():
            df = pd.read_parquet(path)
            new = tuple(v for v in VARIANTS
                        if any(f"ssim_{key(v)}_{lay}" not in df for lay in (ALL_LAYOUTS if v in FULL else BASE_LAYOUTS)))
            if new:  # variants added since the cache was written: their scores for the same islands
                s = sample(run, per_corpus, prefix)
                s = s[s["island_id"].isin(set(df["island_id"]))]
                s["corpus"] = corpus
                rows = s.to_dict("records")
                t0 = time.perf_counter()
                done = Parallel(n_jobs=jobs, backend="loky")(
                    delayed(_chunk)(rows[i:i + 20], new) for i in range(0, len(rows), 20))
                extra = pd.DataFrame([r for c in done for r in c])
                extra = extra[["island_id"] + [c for c in extra if c.startswith("ssim_") and c not in df]]
                df = df.merge(extra, on="island_id", how="left", validate="one_to_one")
                df.to_parquet(path)
                print(f"{corpus}: {len(new)} new variants in {time.perf_counter() - t0:.0f} s", flush=True)
            frames.append(df)
            continue
        s = sample(run, per_corpus, prefix)
        s["corpus"] = corpus
        rows = s.to_dict("records")
        chunks = [rows[i:i + 20] for i in range(0, len(rows), 20)]
        t0 = time.perf_counter()
        done = Parallel(n_jobs=jobs, backend="loky")(delayed(_chunk)(c) for c in chunks)
        df = pd.DataFrame([r for c in done for r in c])
        df.attrs["wall_s"] = time.perf_counter() - t0
        df.to_parquet(path)
        load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
        path.with_suffix(".json").write_text(json.dumps(
            {"wall_s": round(time.perf_counter() - t0, 1), "jobs": jobs, "load_at_end": round(load, 1),
             "machine": f"{platform.machine()}, {os.cpu_count()} cores"}))
        frames.append(df)
        print(f"{corpus}: {len(df)} islands in {time.perf_counter() - t0:.0f} s", flush=True)
    return pd.concat(frames, ignore_index=True)


def band(x: pd.Series) -> pd.Series:
    return (x >= LO) & (x <= HI)


def pct(x) -> str:
    return f"{100 * float(np.mean(x)):.1f}%" if len(x) else "-"


def iterations_table(df: pd.DataFrame) -> str:
    vold, vnew = FULL[0], FULL[1]
    lines = ["| corpus | Minimum Stretch | iterations (median) | converged | ms per island (inside the solver) "
             "| time vs 10 it. | median energy - 4 | median scale-free distortion "
             f"| band share, old score | band share, {vnew} |", "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for corpus, g in df.groupby("corpus", sort=False):
        base = g["ms10_seconds"].mean()
        for name, label in [*[(f"ms{k}", f"{k} iterations") for k in FIXED], ("ms_conv", "converged (budget 640, tol 1e-5)")]:
            col = f"{name}_seconds"
            if col not in g:
                continue
            conv = pct(g[f"{name}_converged"]) if name == "ms_conv" else "-"
            lines.append(
                f"| {corpus} | {label} | {g[f'{name}_iterations'].median():.0f} | {conv} | {1000 * g[col].mean():.1f} "
                f"| {g[col].mean() / base:.1f}x | {np.nanmedian(g[f'{name}_energy'] - 4):.2e} "
                f"| {np.nanmedian(g[f'{name}_distortion']):.4f} | {pct(band(g[f'ssim_{key(vold)}_{name}']))} "
                f"| {pct(band(g[f'ssim_{key(vnew)}_{name}']))} |")
    return "\n".join(lines)


def backends_table(df: pd.DataFrame) -> str:
    v = FULL[1]
    lines = ["| corpus | backend (to convergence) | converged | iterations (median) | ms per island "
             "| median energy - 4 | median scale-free distortion | median SSIM to artist (old score) "
             f"| median SSIM to artist ({v}) | band share ({v}) |", "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for corpus, g in df.groupby("corpus", sort=False):
        both = g["ms_conv_seconds"].notna() & g["slim_conv_seconds"].notna()
        g = g[both]
        for name, label in (("ms_conv", "Blender Minimum Stretch"), ("slim_conv", "libigl SLIM")):
            lines.append(
                f"| {corpus} | {label} | {pct(g[f'{name}_converged'])} | {g[f'{name}_iterations'].median():.0f} "
                f"| {1000 * g[f'{name}_seconds'].mean():.1f} | {np.nanmedian(g[f'{name}_energy'] - 4):.2e} "
                f"| {np.nanmedian(g[f'{name}_distortion']):.4f} | {g[f'ssim_{key(FULL[0])}_{name}'].median():.3f} "
                f"| {g[f'ssim_{key(v)}_{name}'].median():.3f} | {pct(band(g[f'ssim_{key(v)}_{name}']))} |")
    return "\n".join(lines)


def rotate_twin(vname: str) -> str | None:
    """The orientation-blind variant with the same style and resolution (Horn rotation)."""
    a, m, st, r = VARIANTS[vname]
    for n, (a2, m2, st2, r2) in VARIANTS.items():
        if a2 == "rotate" and st2 == st and r2 == r:
            return n
    return None


def variants_table(df: pd.DataFrame) -> str:
    lines = ["| scoring variant | corpus | band share, 10 it. | band share, converged | kept islands (objects) "
             "| kept (10 it.) reproduced by converged MS or LSCM | kept (converged) reproduced by LSCM "
             "| kept (converged) reproduced up to rotation | kept: orientation / scale / shape |",
             "|---|---|---:|---:|---:|---:|---:|---:|---|"]
    for vname in VARIANTS:
        k = key(vname)
        twin = rotate_twin(vname)
        style = VARIANTS[vname][2]
        for corpus, g in [*df.groupby("corpus", sort=False), ("all", df)]:
            s10, sc, sl = g[f"ssim_{k}_ms10"], g[f"ssim_{k}_ms_conv"], g.get(f"ssim_{k}_lscm", pd.Series(np.nan, g.index))
            kept10, kept = g[band(s10)], g[band(sc)]
            rep10 = (kept10[f"ssim_{k}_ms_conv"] > HI) | (kept10.get(f"ssim_{k}_lscm", 0) > HI)
            repc = kept.get(f"ssim_{k}_lscm", pd.Series(np.nan, kept.index)) > HI
            if twin:
                t = key(twin)
                rot = (kept[f"ssim_{t}_ms_conv"] > HI) | (kept[f"ssim_{t}_lscm"] > HI)
                orient = kept[f"ssim_{t}_ms_conv"] > HI
                if style == "both":
                    aff = (kept["affine_silhouette"] + kept["affine_normals"]) / 2 > HI
                else:
                    aff = kept[f"affine_{style}"] > HI
                n = max(len(kept), 1)
                cls = (f"{100 * orient.sum() / n:.0f}% / {100 * (~orient & aff).sum() / n:.0f}% / "
                       f"{100 * (~orient & ~aff).sum() / n:.0f}%")
                rot_s = pct(rot)
            else:
                cls, rot_s = "-", "-"
            label = f"**{vname} (default)**" if vname == CHOSEN else vname
            lines.append(f"| {label} | {corpus} | {pct(band(s10))} | {pct(band(sc))} | {len(kept)} "
                         f"({kept['object_id'].nunique()}) | {pct(rep10)} | {pct(repc)} | {rot_s} | {cls} |")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--run", action="append", required=True, metavar="CORPUS=RUN[:PREFIX]",
                    help="a curation run folder (its split and filter tables), named by corpus; with "
                         ":PREFIX only the objects whose id starts with PREFIX")
    ap.add_argument("--per-corpus", type=int, default=800)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--cache", default="runs/fidelity")
    ap.add_argument("--write", help="docs/curation.md: rewrite the fidelity sections")
    args = ap.parse_args(argv)
    runs = {}
    for item in args.run:
        name, _, spec = item.partition("=")
        path, _, prefix = spec.partition(":")
        runs[name] = (Path(path), prefix)
    t0 = time.perf_counter()
    df = compute(runs, args.per_corpus, args.jobs, Path(args.cache))
    runs_meta = []
    for corpus in runs:
        meta = Path(args.cache) / f"{corpus}-{args.per_corpus}.json"
        m = json.loads(meta.read_text()) if meta.is_file() else {}
        runs_meta.append(f"{corpus}: {m.get('wall_s', '?')} s wall in {m.get('jobs', '?')} workers on "
                         f"{m.get('machine', '?')}, load average {m.get('load_at_end', '?')} at the end"
                         + (f" ({m['note']})" if m.get("note") else ""))
    where = (f"Sample: {', '.join(f'{c} {n}' for c, n in df['corpus'].value_counts(sort=False).items())} islands "
             "(filter-kept islands ranked by sha256 of their id). Computed " + "; ".join(runs_meta) + ". Times are "
             "inside each solver call, measured while other jobs shared the cores: compare them as ratios "
             "within a corpus.")
    command = f"python benchmarks/curation_fidelity.py {' '.join(sys.argv[1:]) if argv is None else ' '.join(argv)}"
    sections = {
        "fidelity-iterations": ("Minimum Stretch iterations: band share and time", iterations_table(df)),
        "fidelity-backends": ("Blender's Minimum Stretch against libigl's SLIM, both to convergence", backends_table(df)),
        "fidelity-variants": ("Scoring variants and what their band holds", variants_table(df)),
    }
    from artuv_bench.publish.perfdoc import update_section

    for k, (title, table) in sections.items():
        body = f"{table}\n\n{where}\n\nCommand: `{command}`."
        print(f"## {title}\n\n{body}\n")
        if args.write:
            update_section(Path(args.write), k, title, body, level=3)
    print(f"({time.perf_counter() - t0:.0f} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
