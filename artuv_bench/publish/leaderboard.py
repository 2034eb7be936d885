"""Results folder -> published tables: ``leaderboards/<benchmark>.md``, ``.csv``, ``.parquet`` (reading the folder: :mod:`.results`).

The leaderboard is a function of the results folder (and of the paper's reported
numbers in ``artuv_bench/data/reported.json``, which are shown beside ours and
never enter our aggregates).  Per benchmark:

- an aggregate table of our runs: mean and median over meshes of each metric, the
  number of meshes done and failed, and the rank by the benchmark's main metric
  (direction from the metric registry); a metric with no value is missing, not 0;
- the paper's reported rows, labelled "reported in the paper, not run here";
- a per-mesh table of the main metric (one row per mesh, one column per method,
  failures shown as failed with their reason), with the paper's per-mesh numbers
  where it has them;
- provenance: benchmark version and mesh hashes, method versions, machine, date,
  git commit and the command to regenerate.
"""
from __future__ import annotations

import hashlib
import json
from importlib import resources
from pathlib import Path

import numpy as np
import pandas as pd

from ..methods import SEAMS_PREFIX
from .results import MISSING, fmt, load_results, load_runs  # noqa: F401  (re-exported: the leaderboard's API)
from .stats import RESAMPLES, bootstrap_ci, overlapping_neighbours, paired_test

#: columns of the aggregate table per benchmark (the paper's first, then the field's)
COLUMNS = {
    "fam": ["distortion", "distortion_scale_free", "runtime_s", "runtime_total_s", "fragments", "conformal", "flipped_pct",
            "overlap_pct", "utilization", "seam_length", "rectangularity"],
    "artuv": ["distortion", "distortion_scale_free", "utilization", "ssim_artist", "ssim_artist_oriented", "ssim_artist_placed", "l1_artist",
              "rectangularity",
              "boundary_axis_alignment", "boundary_axis_alignment_uv", "flipped_pct", "overlap_pct", "overlap_stacked_pct",
              "conformal", "fragments",
              "runtime_s"],
}
COLUMNS["artuv-real"] = COLUMNS["artuv"]
DEFAULT_COLUMNS = ["distortion", "distortion_scale_free", "utilization", "fragments", "runtime_s"]

#: what a reader must know before comparing our numbers with the paper's
DIFFERENCES = {
    "fam": [
        "Mesh files: the FAM authors never published theirs; ours are the closest public versions (some "
        "decimated, some not clean). `distortion` scales as 1/length of the mesh, so it is comparable with "
        "the paper only where our file has the paper's scale (with xatlas: lucy, beast, ogre, bimba agree "
        "within ~25%; planck, dragon, spot do not). Use `distortion_scale_free` to compare methods here.",
        "Packing: every method's charts are repacked by xatlas's pack-only mode into a 1024-texel square "
        "before `distortion` and `utilization` are read.",
        "Runtime: this machine (see provenance), one CPU core per mesh, wall time of the unwrap call only; "
        "the paper's runtimes are from its own hardware (Nuvo and FAM train per mesh on a GPU).",
        "Seam-needing methods (Blender's unwrappers, libigl) take xatlas's charts here (the seam provider "
        "column); our `artuv` row is the full pipeline with our SeamGPT reimplementation's seams (`small`, "
        "trained here on the CPU: see artuv_bench/data/models/seamgpt-small.md), not the paper's model.",
        "Nuvo and FAM are not run here, nor the paper's ArtUV weights (never released): their rows are the paper's.",
        "Fragments: xatlas gives 307 charts per mesh here (median 124), the paper 1,292. Investigated "
        "(2026-12-15): with default options xatlas's chart count follows the mesh's triangle-level normal "
        "variation, so it depends on the file, not on the shape: on a midpoint subdivision (4x the faces, the "
        "same surface) spot, cow, planck and arm keep their counts (39/36, 93/92, 20/24, 43/42) while homer "
        "goes 124 to 208 and bimba 229 to 697; a scan kept at full resolution has more of that variation "
        "than our decimated files. The paper's xatlas runtime (80.4 s against 10.2 s here on the same "
        "15 shapes) also points to larger meshes. We count fragments as UV islands (connected components "
        "of faces sharing UV vertices), which is what xatlas calls charts; we have not found a definition "
        "under which our files give 1,292.",
        "UVAtlas and PartUV (not in the paper) are run here: `uvatlas` through Open3D, one run of a "
        "non-deterministic solver; `partuv` is PartUV's charting core given a geometric face tree, not "
        "PartField's learned hierarchy (docs/evaluation.md). PartUV's own paper reports 48.6 charts per "
        "mesh against xatlas's 975 on its Common Shapes set (not these files).",
        "The common packer (xatlas, chart rotation on) mirrors some charts (2,190 of cow's 5,804 faces change "
        "winding after packing, measured 2026-12-15). The metrics read on the packed layout (`distortion`, "
        "`utilization`) do not change under a mirror; the packed UVs saved and drawn in the report do.",
    ],
    "artuv": [
        "Test set: 100 CC0 base meshes with artist UVs chosen by a salted content hash, not the paper's "
        "(unreleased) ArtUV-200K test models; mesh units differ, so `distortion` is not comparable with the "
        "paper's column (use `distortion_scale_free` between methods).",
        "Packing: xatlas's pack-only mode (1024 texels, padding 2, rotation) for every method; the paper "
        "used UVPackMaster, which is much tighter, so utilization is lower across the board. Blender's "
        "CONCAVE packer (`--packer blender-concave`) was tighter here too (58.7% vs 45.9% on 11 meshes) but "
        "took 6.7 s per mesh on average (up to 36 s) against xatlas's 0.03 s.",
        "Artist-level: the paper ran a user study; we cannot. Our artist-likeness column is "
        "`ssim_artist_oriented`: the SSIM of each chart against the artist's with the chart in the orientation "
        "the method returned it (up to a quarter turn and a mirror, which no packer or artist convention "
        "fixes), because the paper's \"horizontal and vertical\" islands are a matter of orientation. "
        "`ssim_artist_placed` is the strict variant (no turn granted at all); "
        "`ssim_artist` removes any rotation first (Horn) and is kept as the shape-only column; "
        "`boundary_axis_alignment_uv` is the share of boundary length along u or v as returned, "
        "`boundary_axis_alignment` the same after turning each chart to its rectangle; with `l1_artist` and "
        "`rectangularity` they are measurable proxies, not the study's score.",
        "Maya and 3DsMax are not available here; their rows (and ArtUV's) are the paper's. "
        "meshlab-voronoi ran with a 30 s timeout (120 s on the first 23 meshes computed): where it "
        "finishes it takes 0.5-3.2 s, but on most of these small multi-part meshes it hangs, so its "
        "row is mostly timeout failures.",
    ],
}
DIFFERENCES["artuv-real"] = [
    "Test set: 40 realistic artist-UV models (furniture, props, buildings, vehicles, robot parts from "
    "public robotics and game repositories: `../shared/data/artist/realistic/`), at most 20,000 faces, "
    "UVs on every primitive, chosen by the same salted content hash as `artuv`; excluded from all "
    "training (asserted). The paper has no such tier: there are no reported numbers to compare with.",
    "Realistic artist UVs reuse islands (mirrored halves, tiled trims): the artist's own `overlap_pct` "
    "is not zero, and `overlap_stacked_pct` can pass 100.",
] + DIFFERENCES["artuv"][1:3]


def reported() -> dict:
    return json.loads(resources.files("artuv_bench.data").joinpath("reported.json").read_text(encoding="utf-8"))


#: extra metrics (``--metric``, entry points) found in the run records of the results being built
EXTRA_METRICS: dict = {}


def metric_info(name: str):
    from ..metrics import ALL_METRICS
    return ALL_METRICS.get(name) or EXTRA_METRICS.get(name)


def extra_metrics_of(runs: dict, benchmark: str | None = None) -> dict:
    """Name -> :class:`MetricInfo` of the extra metrics the run records declare (per benchmark)."""
    from ..metrics import MetricInfo

    out = {}
    for k, r in runs.items():
        if benchmark is None or k[0] == benchmark:
            for name, d in (r.get("extra_metrics") or {}).items():
                out[name] = MetricInfo(name, bool(d["higher_is_better"]), d.get("unit", ""),
                                       d.get("description", ""), d.get("family", "extra"))
    return out



#: the aggregated statistic that ranks a table (robust to the few meshes that dominate a mean)
RANK_BY = "median"


def main_metric(benchmark: str, runs: dict | None = None) -> str:
    """The benchmark's declared main metric (the registry's, else its run records'), checked
    against the metric registry."""
    from ..evaluation.benchmarks import BENCHMARKS
    from ..metrics import ALL_METRICS

    if benchmark in BENCHMARKS:
        name = BENCHMARKS[benchmark]().main_metric
    else:
        names = {r["benchmark"].get("main_metric") for k, r in (runs or {}).items() if k[0] == benchmark}
        name = sorted(n for n in names if n)[0] if any(names) else "distortion"
    if name not in ALL_METRICS:
        raise ValueError(f"benchmark {benchmark!r} declares main metric {name!r}, which is not in the metric "
                         f"registry ({sorted(ALL_METRICS)})")
    return name


def aggregate(df: pd.DataFrame, benchmark: str, metrics: list[str], main: str | None = None,
              ci: bool = True, given_seams: bool | None = None) -> pd.DataFrame:
    """One row per entry: ``n_meshes``, ``n_ok``, ``n_failed``, ``protocol`` and per metric
    ``<metric>_mean``/``_median`` with their 95% bootstrap intervals (``_mean_lo``, ``_mean_hi``,
    ``_median_lo``, ``_median_hi``: :func:`artuv_bench.publish.stats.bootstrap_ci`, meshes resampled);
    ranked within each protocol by the :data:`RANK_BY` of ``main`` (default: the first metric),
    with ``rank_overlaps``: this entry's interval overlaps the one ranked just above it.

    ``protocol``: on a given-seams benchmark (``given_seams``; default: any entry used the artist's
    seams), ``given seams`` when the entry used them, ``own charts`` when the method cut its own;
    elsewhere ``full`` for every entry (one ranking).
    """
    d = df[df["benchmark"] == benchmark]
    if given_seams is None:
        given_seams = bool((d["seam_provider"] == "artist").any())
    main = main or metrics[0]
    rows = []
    for entry, g in d.groupby("entry", sort=True):
        meshes = g["mesh"].unique()
        failed = g[g["status"] == "failed"]["mesh"].unique()
        ok = g[g["status"] == "ok"]
        provider = ",".join(sorted(set(g["seam_provider"]) - {""}))
        row = {"entry": entry, "method": g["method"].iloc[0], "method_version": g["method_version"].iloc[0],
               "seam_provider": provider, "packer": g["packer"].iloc[0],
               "protocol": ("given seams" if provider else "own charts") if given_seams else "full",
               "n_meshes": len(meshes), "n_ok": len(meshes) - len(failed), "n_failed": len(failed)}
        for m in dict.fromkeys([main] + list(metrics)):
            vals = ok[ok["metric"] == m]["value"].to_numpy(dtype=float)
            vals = vals[np.isfinite(vals)]
            row[f"{m}_mean"] = float(vals.mean()) if len(vals) else np.nan
            row[f"{m}_median"] = float(np.median(vals)) if len(vals) else np.nan
            row[f"{m}_n"] = int(len(vals))
            if ci:
                for stat in ("mean", "median"):
                    row[f"{m}_{stat}_lo"], row[f"{m}_{stat}_hi"] = bootstrap_ci(vals, stat)
        rows.append(row)
    out = pd.DataFrame(rows)
    if out.empty:
        return out
    info = metric_info(main)
    ascending = not (info.higher_is_better if info else False)
    key = f"{main}_{RANK_BY}"
    out["rank"] = out.groupby("protocol")[key].rank(method="min", ascending=ascending, na_option="keep")
    out = out.sort_values(["protocol", "rank", "entry"], na_position="last").reset_index(drop=True)
    out["rank_overlaps"] = False
    if ci:
        for _, g in out.groupby("protocol"):
            ranked = g[g["rank"].notna()]
            flags = overlapping_neighbours(list(zip(ranked[f"{key}_lo"], ranked[f"{key}_hi"])))
            out.loc[ranked.index, "rank_overlaps"] = flags
    return out


def per_mesh(df: pd.DataFrame, benchmark: str, metric: str) -> pd.DataFrame:
    """Mesh x entry table of ``metric``: floats, or the string ``failed: <reason>``."""
    d = df[df["benchmark"] == benchmark]
    meshes = sorted(d["mesh"].unique())
    table = pd.DataFrame(index=meshes, columns=sorted(d["entry"].unique()), dtype=object)
    for (entry, mesh), g in d.groupby(["entry", "mesh"]):
        if (g["status"] == "failed").any():
            table.loc[mesh, entry] = "failed: " + str(g[g["status"] == "failed"]["reason"].iloc[0])
        else:
            v = g[g["metric"] == metric]["value"]
            table.loc[mesh, entry] = float(v.iloc[0]) if len(v) and np.isfinite(v.iloc[0]) else np.nan
    table.index.name = "mesh"
    return table


def _md_table(header: list[str], rows: list[list[str]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(lines)


def _direction(m: str) -> str:
    info = metric_info(m)
    return "" if info is None else (" ↑" if info.higher_is_better else " ↓")


#: (method, its initialisation): a refining method is also shown paired against what it starts from
PAIRS = [("artuv", "blender-minstretch")]
PAIR_METRICS = ["ssim_artist", "ssim_artist_oriented", "boundary_axis_alignment_uv", "l1_artist", "distortion", "distortion_scale_free", "flipped_pct", "overlap_pct",
                "utilization", "runtime_s"]


def paired(df: pd.DataFrame, benchmark: str, a: str, b: str, metrics: list[str]) -> pd.DataFrame:
    """Per metric, over the meshes both methods completed: means, mean paired difference, and how
    often ``a`` is better / worse / equal than ``b`` (by the metric's direction)."""
    d = df[(df["benchmark"] == benchmark) & (df["status"] == "ok") & df["method"].isin([a, b])]
    provs = [set(d.loc[d["method"] == m, "seam_provider"]) for m in (a, b)]
    if provs[0] != provs[1]:   # a pairing is only fair on the same charts
        return pd.DataFrame()
    rows = []
    for m in metrics:
        piv = d[d["metric"] == m].pivot_table(index="mesh", columns="method", values="value", aggfunc="first")
        if a not in piv or b not in piv:
            continue
        piv = piv[[a, b]].dropna()
        if piv.empty:
            continue
        hib = metric_info(m).higher_is_better
        diff = piv[a] - piv[b]
        tol = 1e-9 * (piv.abs().max(axis=1) + 1e-12)
        better = (diff > tol) if hib else (diff < -tol)
        worse = (diff < -tol) if hib else (diff > tol)
        t = paired_test(piv[a].to_numpy(), piv[b].to_numpy())
        rows.append({"metric": m, "n": len(piv), f"{a}_mean": piv[a].mean(), f"{b}_mean": piv[b].mean(),
                     "mean_difference": diff.mean(), "median_difference": diff.median(),
                     "better": int(better.sum()), "worse": int(worse.sum()),
                     "equal": int(len(piv) - better.sum() - worse.sum()),
                     # Wilcoxon signed-rank of a - b; the effect is signed so that > 0 favours ``a``
                     "p_value": t.p_value, "effect": t.effect if hib else -t.effect})
    return pd.DataFrame(rows)


#: bands of the initialisation's ssim_artist for the paired breakdown: (label, low, high), high exclusive
SSIM_BANDS = [("below 0.8", -np.inf, 0.8), ("0.8 to 0.95", 0.8, 0.95), ("0.95 and above", 0.95, np.inf)]


def paired_by_band(df: pd.DataFrame, benchmark: str, a: str, b: str, metrics: list[str],
                   by: str = "ssim_artist") -> pd.DataFrame:
    """:func:`paired` within bands of ``b``'s ``by`` per mesh (how far the initialisation was from the
    artist), so a reader sees where the refinement helps and where it is gated off."""
    d = df[(df["benchmark"] == benchmark) & (df["status"] == "ok")]
    ref = d[(d["method"] == b) & (d["metric"] == by)].set_index("mesh")["value"]
    out = []
    for label, lo, hi in SSIM_BANDS:
        meshes = set(ref[(ref >= lo) & (ref < hi)].index)
        if not meshes:
            continue
        t = paired(d[d["mesh"].isin(meshes)], benchmark, a, b, metrics)
        if not t.empty:
            t.insert(0, "band", label)
            out.append(t)
    return pd.concat(out, ignore_index=True) if out else pd.DataFrame()


def pairwise(df: pd.DataFrame, benchmark: str, entries: list[str], metric: str) -> pd.DataFrame:
    """Every ordered pair of ``entries`` on ``metric`` over the meshes both completed: the Wilcoxon
    signed-rank p and the rank-biserial effect, signed so that > 0 favours the row's entry."""
    d = df[(df["benchmark"] == benchmark) & (df["status"] == "ok") & (df["metric"] == metric)]
    piv = d.pivot_table(index="mesh", columns="entry", values="value", aggfunc="first")
    hib = metric_info(metric).higher_is_better
    rows = []
    for a in entries:
        for b in entries:
            if a == b or a not in piv or b not in piv:
                continue
            both = piv[[a, b]].dropna()
            t = paired_test(both[a].to_numpy(), both[b].to_numpy())
            rows.append({"a": a, "b": b, "n": len(both), "p_value": t.p_value,
                         "effect": t.effect if hib else -t.effect})
    return pd.DataFrame(rows)


def _pairwise_markdown(df: pd.DataFrame, benchmark: str, agg: pd.DataFrame, main: str) -> list[str]:
    out = []
    for group in [p for p in ("full", "given seams", "own charts") if p in set(agg["protocol"])]:
        entries = list(agg[(agg["protocol"] == group) & agg["rank"].notna()]["entry"])
        if len(entries) < 2:
            continue
        t = pairwise(df, benchmark, entries, main)
        if t.empty:
            continue
        cell = {(r["a"], r["b"]): r for r in t.to_dict("records")}
        title = f"## Pairwise on `{main}`" + (f", {group}" if group != "full" else "")
        out += [title, "",
                "Row against column over the meshes both completed: the rank-biserial effect of the Wilcoxon "
                f"signed-rank test (> 0: the row's method is better by `{main}`'s direction; +1: better on every "
                "mesh that differs) and its two-sided p. Rows and columns in rank order.", ""]
        rows = []
        for a in entries:
            cells = [a]
            for b in entries:
                r = cell.get((a, b))
                cells.append("·" if a == b else MISSING if r is None else f"{fmt(r['effect'], 2)} (p {fmt(r['p_value'], 2)})")
            rows.append(cells)
        out += [_md_table(["", *entries], rows), ""]
    return out


def _paired_markdown(df: pd.DataFrame, benchmark: str) -> list[str]:
    out = []
    d_all = df[df["benchmark"] == benchmark]
    for a, b in PAIRS:
        # one pairing per seam provider both methods ran with (the same charts)
        provs = sorted(set(d_all.loc[d_all["method"] == a, "seam_provider"]) &
                       set(d_all.loc[d_all["method"] == b, "seam_provider"]))
        for prov in provs:
            out += _paired_one(d_all[d_all["seam_provider"] == prov], benchmark, a, b,
                               prov if len(provs) > 1 or prov not in ("", "artist") else "")
    return out


def _paired_one(df: pd.DataFrame, benchmark: str, a: str, b: str, provider: str) -> list[str]:
    out = []
    t = paired(df, benchmark, a, b, PAIR_METRICS)
    if t.empty:
        return out
    title = f"## `{a}` against its initialisation `{b}`" + (f", seams: `{provider}`" if provider else "")
    out += [title, "",
            f"Paired over the meshes both completed. `better` counts meshes where `{a}` is better than `{b}` "
            "by the metric's direction. `p`: two-sided Wilcoxon signed-rank test over the meshes with a "
            f"nonzero difference; `effect`: the matched-pairs rank-biserial correlation, > 0 when `{a}` "
            "tends to be better (+1: better on every mesh that differs).", ""]
    rows = [[r["metric"] + _direction(r["metric"]), str(r["n"]), fmt(r[f"{a}_mean"]), fmt(r[f"{b}_mean"]),
             fmt(r["mean_difference"]), fmt(r["median_difference"]), str(r["better"]), str(r["worse"]),
             str(r["equal"]), fmt(r["p_value"], 2), fmt(r["effect"], 2)] for r in t.to_dict("records")]
    out += [_md_table(["metric", "meshes", a, b, f"mean {a} - {b}", "median difference", "better", "worse",
                       "equal", "p", "effect"], rows), ""]
    bands = paired_by_band(df, benchmark, a, b, ["ssim_artist", "distortion_scale_free"])
    if not bands.empty:
        out += [f"By how far `{b}` was from the artist (its `ssim_artist` per mesh):", ""]
        rows = [[r["band"], r["metric"] + _direction(r["metric"]), str(r["n"]), fmt(r[f"{a}_mean"]),
                 fmt(r[f"{b}_mean"]), str(r["better"]), str(r["worse"]), str(r["equal"])]
                for r in bands.to_dict("records")]
        out += [_md_table([f"{b} ssim_artist", "metric", "meshes", a, b, "better", "worse", "equal"], rows), ""]
    d = df[(df["benchmark"] == benchmark) & (df["method"] == a) & (df["status"] == "ok")]
    counts = d[d["metric"].str.startswith(f"{a}_")].groupby("metric")["value"].sum()
    if len(counts):
        out += ["Charts over all meshes: " + ", ".join(f"{k.removeprefix(a + '_')} {int(v)}"
                                                     for k, v in counts.items()) + ".", ""]
    return out


def broken_charts(df: pd.DataFrame, benchmark: str) -> pd.DataFrame:
    """Per entry with Blender's chart check (``blender_charts`` rows): charts, retried, still broken,
    the rate, and the meshes that kept a broken chart."""
    d = df[(df["benchmark"] == benchmark) & (df["status"] == "ok")
           & df["metric"].isin(["blender_charts", "blender_charts_retried", "blender_charts_failed"])]
    if d.empty:
        return pd.DataFrame()
    key = "entry" if "entry" in d else "method"
    rows = []
    for (entry, prov), g in d.groupby([key, "seam_provider"], dropna=False, sort=True):
        piv = g.pivot_table(index="mesh", columns="metric", values="value", aggfunc="first").fillna(0.0)
        charts = float(piv.get("blender_charts", pd.Series(dtype=float)).sum())
        failed = piv.get("blender_charts_failed", pd.Series(0.0, index=piv.index))
        rows.append({"entry": entry, "seam_provider": prov or "", "meshes": len(piv), "charts": int(charts),
                     "retried": int(piv.get("blender_charts_retried", pd.Series(dtype=float)).sum()),
                     "failed": int(failed.sum()), "rate_pct": 100.0 * failed.sum() / charts if charts else 0.0,
                     "meshes_failed": ", ".join(sorted(failed.index[failed > 0]))})
    return pd.DataFrame(rows)


def _broken_charts_markdown(df: pd.DataFrame, benchmark: str) -> list[str]:
    t = broken_charts(df, benchmark)
    if t.empty:
        return []
    out = ["## Broken charts of the Blender methods", "",
           "Every chart of a Blender layout is checked (NaN, collapsed, folded over 1% of its area, or cut by "
           "Blender where no seam is; docs/evaluation.md) and a broken one is unwrapped once more, alone. "
           "`failed`: charts still broken after that retry, kept as Blender left them and measured like the rest.",
           ""]
    rows = [[r["entry"], r["seam_provider"] or "-", str(r["meshes"]), str(r["charts"]), str(r["retried"]),
             str(r["failed"]), fmt(r["rate_pct"], 3), r["meshes_failed"] or "-"] for r in t.to_dict("records")]
    return out + [_md_table(["method", "seams", "meshes", "charts", "retried", "failed", "failed %",
                             "meshes with a failed chart"], rows), ""]


def render_markdown(benchmark: str, agg: pd.DataFrame, mesh_table: pd.DataFrame, metrics: list[str],
                    provenance: dict, rep: dict | None, df: pd.DataFrame | None = None) -> str:
    out = [f"# Leaderboard: {benchmark}", "",
           "Generated by `artuv-bench leaderboard` from the results folder; do not edit by hand.", ""]
    out += [f"- Benchmark: `{benchmark}` version {provenance['benchmark_version']}, "
            f"{provenance['n_meshes']} meshes, protocol `{provenance['protocol']}`, main metric "
            f"`{metrics[0]}`; mesh hashes digest `{provenance['mesh_digest']}` (list below).",
            f"- Packer: {provenance['packer']}.",
            f"- Runs: {provenance['dates']}; machine: {provenance['machine']}; commit {provenance['commits']}.",
            f"- Regenerate: `{provenance['command']}`.", ""]
    groups = [p for p in ("full", "given seams", "own charts") if p in set(agg["protocol"])] if not agg.empty else []
    out += ["## Our runs", "",
            f"Per metric the **median** over the meshes a method completed, with its 95% bootstrap interval "
            f"(the meshes resampled {RESAMPLES} times with replacement, seed 0; percentile interval); the means, "
            "with theirs, follow. Ranked by the median of the main metric; `≈` after a rank: its interval "
            "overlaps the one ranked just above (the data do not separate them). `done / failed` counts "
            "meshes. Missing values are shown as " + MISSING + ".", ""]
    if "own charts" in groups:
        out += ["On this benchmark the charts are given (the artist's seams): methods that used them are "
                "ranked in **given seams**; methods that cut their own charts (the full protocol) are ranked "
                "apart in **own charts**, since they solve a different problem.", ""]

    def cell(r, m, stat):
        if not r[f"{m}_n"]:
            return MISSING
        lo, hi = r.get(f"{m}_{stat}_lo"), r.get(f"{m}_{stat}_hi")
        ci = f" [{fmt(lo, 3)}, {fmt(hi, 3)}]" if lo is not None and np.isfinite(lo) else ""
        return fmt(r[f"{m}_{stat}"]) + ci

    for stat, title in (("median", "medians"), ("mean", "means")):
        for group in groups:
            sub = agg[agg["protocol"] == group]
            header = ["rank", "method", "version", "seams", "done / failed"] + [m + _direction(m) for m in metrics]
            rows = []
            for r in sub.to_dict("records"):
                rank = fmt(r["rank"]) + (" ≈" if r.get("rank_overlaps") else "")
                rows.append([rank, r["entry"], r["method_version"], r["seam_provider"] or "-",
                             f"{r['n_ok']} / {r['n_failed']}"] + [cell(r, m, stat) for m in metrics])
            label = f"### {title.capitalize()}" + (f", {group}" if group != "full" else "")
            out += [label, "", _md_table(header, rows), ""]
    if df is not None:
        out += _pairwise_markdown(df, benchmark, agg, metrics[0]) if not agg.empty else []
        out += _paired_markdown(df, benchmark)
        out += _broken_charts_markdown(df, benchmark)
    if rep:
        names = list(rep["metrics"])
        out += ["## Reported in the paper, not run here", "",
                f"{reported()['citation']}. These rows are the paper's own numbers on its own files and "
                "hardware; they are not in our aggregates or ranks.", ""]
        out += [_md_table(["method (reported)"] + [rep["metrics"][n] for n in names],
                          [[k] + [fmt(v.get(n)) for n in names] for k, v in rep["aggregate"].items()]), ""]
    if benchmark in DIFFERENCES:
        out += ["## How this differs from the paper", ""] + [f"- {d}" for d in DIFFERENCES[benchmark]] + [""]
    out += [f"## Per mesh: `{metrics[0]}`", ""]
    cols = list(mesh_table.columns)
    rep_cols = []
    if rep and rep.get("per_mesh") and rep.get("per_mesh_metric") == metrics[0]:
        rep_cols = list(next(iter(rep["per_mesh"].values())).keys())
    header = ["mesh"] + cols + [f"{c} (reported)" for c in rep_cols]
    rows = []
    for mesh in mesh_table.index:
        cells = [mesh] + [fmt(mesh_table.loc[mesh, c]) for c in cols]
        cells += [fmt(rep["per_mesh"].get(mesh, {}).get(c)) for c in rep_cols]
        rows.append(cells)
    out += [_md_table(header, rows), ""]
    out += ["## Provenance", "", "| method | version | config | git commit | date |", "|---|---|---|---|---|"]
    out += [f"| {p['entry']} | {p['version']} | `{p['config']}` | `{p['commit'][:10]}` | {p['date']} |"
            for p in provenance["methods"]]
    out += ["", "<details><summary>Mesh sha256</summary>", "", "| mesh | sha256 |", "|---|---|"]
    out += [f"| {k} | `{v}` |" for k, v in sorted(provenance["mesh_sha256"].items())]
    out += ["", "</details>", ""]
    return "\n".join(out)


def provenance_of(df: pd.DataFrame, runs: dict, benchmark: str) -> dict:
    d = df[df["benchmark"] == benchmark]
    recs = [runs[k] for k in runs if k[0] == benchmark and k[2] in set(d["config"])]
    hashes = {}
    for r in recs:
        hashes.update(r["benchmark"].get("mesh_sha256", {}))
    digest = hashlib.sha256("".join(f"{k}:{v}" for k, v in sorted(hashes.items())).encode()).hexdigest()[:16]
    methods = []
    for (b, m, c), r in sorted(runs.items()):
        if b == benchmark and c in set(d["config"]):
            entry = d[d["config"] == c]["entry"].iloc[0]
            methods.append({"entry": entry, "version": r["method"]["version"], "config": c,
                            "commit": r.get("git_commit", ""), "date": r.get("started", "")})
    packers = sorted({json.dumps(r.get("packer", {}), sort_keys=True) for r in recs})
    machines = sorted({f"{r['machine']['processor']}, {r['machine']['cpus']} CPUs" for r in recs})
    dates = sorted(r.get("started", "") for r in recs)
    bv = sorted({r["benchmark"]["version"] for r in recs}) or sorted(set(d["benchmark_version"]))
    return {"benchmark_version": ", ".join(bv), "n_meshes": len(hashes) or d["mesh"].nunique(),
            "protocol": recs[0]["benchmark"]["protocol"] if recs else "?", "mesh_digest": digest,
            "mesh_sha256": hashes, "methods": methods,
            "packer": "; ".join(packers) if packers else "?", "machine": "; ".join(machines) or "?",
            "dates": f"{dates[0]} .. {dates[-1]}" if dates else "?",
            "commits": ", ".join(sorted({r.get('git_commit', '')[:10] for r in recs})) or "?",
            "command": "make leaderboards  (or: artuv-bench leaderboard --results results --out leaderboards)"}


SEAM_COLUMNS = ["seam_f1", "seam_precision", "seam_recall", "seam_f1_exact", "charts", "charts_artist", "all_disks",
                "seam_seconds"]
SEAM_SOURCES = {"artuv": "base meshes (the artuv test split)", "artuv-real": "realistic models (the artuv-real test split)"}


def seams_markdown(df: pd.DataFrame, runs: dict) -> str:
    """``seams.md``: every ``seams:<provider>`` entry of the results, a table per benchmark (source)."""
    out = ["# Seam quality against the artist's seams", "",
           "Generated by `artuv-bench leaderboard` from the results folder (entries `seams:<provider>`, run by "
           "`artuv-bench evaluate --method seams:PROVIDER --benchmark artuv|artuv-real`); do not edit by hand.", "",
           "- Objects: a benchmark's test split (held out from every training); artist seams = the edges where "
           "the artist's UV islands meet (`uv_seams`).",
           "- A seam edge is correct when its midpoint is within 1% of the bounding-box diagonal of the other set, "
           "by shortest edge path (`artuv_bench.metrics.seam_quality`); `seam_f1_exact` uses tolerance 0; "
           "`all_disks`: share of meshes whose charts are all disks (the providers `vsa` and `seamgpt` repair "
           "their cuts, so always 1).",
           f"- Per column the mean over meshes with its 95% bootstrap interval ({RESAMPLES} resamples of the meshes, "
           "seed 0), then the median; ranked by the median `seam_f1`. `seam_seconds`: time of the provider on "
           "this machine (see each run's record).", ""]
    for bench in sorted(df["benchmark"].unique()):
        agg = aggregate(df, bench, SEAM_COLUMNS, "seam_f1", given_seams=False)
        n = df[df["benchmark"] == bench]["mesh"].nunique()
        out += [f"## {SEAM_SOURCES.get(bench, bench)}: {n} objects", ""]
        header = ["rank", "provider", "version", "done / failed"] + [m + _direction(m) for m in SEAM_COLUMNS]
        rows = []
        for r in agg.to_dict("records"):
            cells = [fmt(r["rank"]) + (" ≈" if r.get("rank_overlaps") else ""),
                     r["entry"].removeprefix("seams:"), r["method_version"], f"{r['n_ok']} / {r['n_failed']}"]
            for m in SEAM_COLUMNS:
                if not r[f"{m}_n"]:
                    cells.append(MISSING)
                    continue
                cells.append(f"{fmt(r[f'{m}_mean'], 3)} [{fmt(r[f'{m}_mean_lo'], 3)}, {fmt(r[f'{m}_mean_hi'], 3)}]; "
                             f"{fmt(r[f'{m}_median'], 3)}")
            rows.append(cells)
        out += [_md_table(header, rows), ""]
        d = df[(df["benchmark"] == bench) & (df["metric"] == "artist_all_disks") & (df["status"] == "ok")]
        if len(d):
            share = d.groupby("mesh")["value"].first().mean()
            out += [f"The artist's islands are all disks on {100 * share:.0f}% of these meshes.", ""]
        failed = df[(df["benchmark"] == bench) & (df["status"] == "failed")]
        if len(failed):
            out += ["Failures (reason): " + "; ".join(f"{e.removeprefix('seams:')}: {', '.join(sorted(set(g['reason'])))}"
                                                     for e, g in failed.groupby("entry")) + ".", ""]
    return "\n".join(out)


def build(results: Path, out: Path, report: bool = True, report_meshes: int = 12,
          gallery: Path | None = None) -> dict[str, Path]:
    """Write every benchmark's tables (and the visual report), and ``seams.md`` from the seam
    providers' entries; returns the Markdown paths."""
    df = load_results(results)
    runs = load_runs(results)
    is_seams = df["method"].astype(str).str.startswith(SEAMS_PREFIX) if len(df) else pd.Series([], dtype=bool)
    seams_df, df = df[is_seams], df[~is_seams]
    out.mkdir(parents=True, exist_ok=True)
    written = {}
    if len(seams_df):
        (out / "seams.md").write_text(seams_markdown(seams_df, runs), encoding="utf-8")
        written["seams"] = out / "seams.md"
    rep_all = reported()["benchmarks"]
    EXTRA_METRICS.clear()
    EXTRA_METRICS.update(extra_metrics_of(runs))
    for bench in sorted(df["benchmark"].unique()):
        main = main_metric(bench, runs)
        # the benchmark's columns, then any extra metric its runs measured
        metrics = list(dict.fromkeys([main] + COLUMNS.get(bench, DEFAULT_COLUMNS) + sorted(extra_metrics_of(runs, bench))))
        prov_protocol = {r["benchmark"].get("protocol") for k, r in runs.items() if k[0] == bench}
        agg = aggregate(df, bench, metrics, main, given_seams="given_seams" in prov_protocol or None)
        table = per_mesh(df, bench, main)
        prov = provenance_of(df, runs, bench)
        md = render_markdown(bench, agg, table, metrics, prov, rep_all.get(bench), df)
        (out / f"{bench}.md").write_text(md, encoding="utf-8")
        long = []
        for r in agg.to_dict("records"):
            for m in metrics:
                long.append({"benchmark": bench, "source": "ours", "entry": r["entry"], "method": r["method"],
                             "method_version": r["method_version"], "protocol": r["protocol"], "metric": m,
                             "mean": r[f"{m}_mean"], "mean_lo": r[f"{m}_mean_lo"], "mean_hi": r[f"{m}_mean_hi"],
                             "median": r[f"{m}_median"], "median_lo": r[f"{m}_median_lo"],
                             "median_hi": r[f"{m}_median_hi"], "n": r[f"{m}_n"], "n_ok": r["n_ok"],
                             "n_failed": r["n_failed"], "rank": r["rank"], "rank_overlaps": r["rank_overlaps"]})
        for name, vals in (rep_all.get(bench) or {}).get("aggregate", {}).items():
            for m, v in vals.items():
                long.append({"benchmark": bench, "source": "reported in the paper, not run here", "entry": name,
                             "method": name, "method_version": "", "metric": m, "mean": float(v),
                             "median": np.nan, "n": 0, "n_ok": 0, "n_failed": 0, "rank": np.nan})
        tab = pd.DataFrame(long)
        tab.to_csv(out / f"{bench}.csv", index=False)
        tab.to_parquet(out / f"{bench}.parquet", index=False)
        table.to_csv(out / f"{bench}_per_mesh.csv")
        written[bench] = out / f"{bench}.md"
    if report:
        from .report import build_report
        build_report(df, results, out / "report", rep_all, max_meshes=report_meshes, gallery=gallery)
    return written
