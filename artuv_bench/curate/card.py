"""The dataset card: what went in, what came out, and why the rest did not (Markdown, JSON, PNG)."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq

from ..io.store import write_json

STAGE_UNITS = {"ingest": "objects", "split": "islands", "filter": "islands", "unwrap": "islands",
               "score": "islands", "select": "islands", "validate": "islands"}


def _vertex_counts(out: Path) -> np.ndarray:
    parts = sorted((out / "split").glob("part-*.parquet"))
    if not parts:
        return np.zeros(0, dtype=int)
    counts = [pq.read_table(p, columns=["n_vertices", "island", "status"]).to_pandas() for p in parts]
    counts = [c[(c["island"] >= 0) & (c["status"] == "ok")]["n_vertices"].to_numpy() for c in counts]
    return np.concatenate(counts)


def histogram_png(counts: np.ndarray, path: Path, cut: int) -> dict:
    """Island vertex-count histogram like the paper's Figure 1, with the cut line."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 3.2), dpi=100)
    hi = max(int(counts.max()) if len(counts) else cut, cut) + 1
    bins = np.linspace(0, min(hi, 4 * cut), 41)
    ax.hist(np.minimum(counts, bins[-1]), bins=bins, color="#4a7ab5")
    ax.axvline(cut, color="#c0392b", ls="--", lw=1)
    below = float((counts < cut).mean()) if len(counts) else float("nan")
    ax.set_title(f"UV island vertex counts (n={len(counts)}; {100 * below:.1f}% below {cut})", fontsize=9)
    ax.set_xlabel("vertices per island (last bin: this or more)")
    ax.set_ylabel("islands")
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return {"islands": int(len(counts)), "share_below_max_vertices": below,
            "median_vertices": float(np.median(counts)) if len(counts) else float("nan")}


def _table(out: Path, stage: str, columns: list[str]):
    """All parts of one stage's table (only ``columns``, those it has), as one DataFrame."""
    import pandas as pd

    parts = sorted((out / stage).glob("part-*.parquet"))
    frames = []
    for p in parts:
        have = set(pq.read_schema(p).names)
        frames.append(pq.read_table(p, columns=[c for c in columns if c in have]).to_pandas())
    return pd.concat(frames, ignore_index=True) if frames else pd.DataFrame(columns=columns)


def source_group(object_id: str, source: str) -> str:
    """A folder source's first subfolder (``base-meshes``, ``realistic``, ...), else the source's name."""
    head, sep, _ = object_id.partition("/")
    return head if source == "folder" and sep else source


def yields_by_source(out: Path) -> list[dict]:
    """Per source group: objects listed and ingested, islands split, filtered, unwrapped, scored, kept."""
    ing = _table(out, "ingest", ["object_id", "source", "status"])
    if not len(ing):
        return []
    group = {o: source_group(o, s) for o, s in zip(ing["object_id"], ing["source"])}
    counts: dict[str, dict] = {}
    for g in sorted(set(group.values())):
        counts[g] = {"source": g, "objects": 0, "objects_ingested": 0}
    for o, st in zip(ing["object_id"], ing["status"]):
        counts[group[o]]["objects"] += 1
        counts[group[o]]["objects_ingested"] += st == "ok"
    for stage, col in (("split", "islands"), ("filter", "filtered"), ("unwrap", "unwrapped"),
                       ("score", "scored"), ("select", "kept")):
        t = _table(out, stage, ["object_id", "status"] + (["island"] if stage == "split" else []))
        if stage == "split" and len(t):
            t = t[t["island"] >= 0]
        ok = t[t["status"] == "ok"] if len(t) else t
        for g in counts:
            counts[g][col] = 0
        objects = list(ok["object_id"]) if len(ok) else []
        for o in objects:
            counts[group.get(o, "?")][col] += 1
        if stage == "select":
            for g in counts:
                counts[g]["kept_objects"] = len({o for o in objects if group.get(o) == g})
    return list(counts.values())


def unwrap_summary(out: Path) -> dict:
    u = _table(out, "unwrap", ["iterations", "converged", "reason", "energy"])
    if not len(u) or "iterations" not in u:
        return {}
    done = u[u["iterations"] > 0]
    return {"islands": int(len(u)), "converged": int(u["converged"].sum()),
            "not_converged": int((u["reason"] == "unwrap_not_converged").sum()),
            "iterations_median": float(np.median(done["iterations"])) if len(done) else float("nan"),
            "iterations_counts": {int(k): int(v) for k, v in done["iterations"].value_counts().sort_index().items()},
            "energy_median": float(np.nanmedian(done["energy"].replace(np.inf, np.nan))) if len(done) else float("nan")}


def validation_summary(out: Path) -> dict:
    v = _table(out, "validate", ["island_id", "reproduced_by_lscm", "difference", "status"])
    if not len(v):
        return {}
    ok = v[v["status"] == "ok"]
    n = max(len(v), 1)
    return {"islands": int(len(v)), "reproduced_by_lscm": int(ok["reproduced_by_lscm"].sum()),
            "reproduced_share": float(ok["reproduced_by_lscm"].sum() / n),
            "lscm_failed": int((v["status"] != "ok").sum()),
            "difference": {k: int((v["difference"] == k).sum()) for k in ("orientation", "scale", "shape")}}


def island_fingerprint(V: np.ndarray, F: np.ndarray, UV: np.ndarray, digits: int = 4) -> str:
    """Equal for copies of one island: the same faces, 3D shape up to translation and scale, and UV up
    to translation and scale (rounded to ``digits`` decimals of the RMS radius): instanced or
    repeated geometry."""
    import hashlib

    from ..geometry.align import normalise  # centre at the mean, RMS radius 1

    def norm(P):
        return np.round(normalise(P), digits) + 0.0

    h = hashlib.sha1(np.ascontiguousarray(F, dtype=np.int64).tobytes())
    h.update(norm(V).tobytes())
    h.update(norm(UV).tobytes())
    return h.hexdigest()


def distinct_islands(out: Path) -> dict:
    """How many kept islands are copies of another kept island (instances, repeated parts)."""
    d = _table(out, "dataset", ["object_id", "vertices", "faces", "uv"])
    if not len(d):
        return {}
    keys = [island_fingerprint(np.asarray(v, float).reshape(-1, 3), np.asarray(f).reshape(-1, 3),
                               np.asarray(u, float).reshape(-1, 2)) for v, f, u in zip(d["vertices"], d["faces"], d["uv"])]
    return {"islands": int(len(d)), "distinct": int(len(set(keys)))}


def overlap_effect(out: Path) -> dict:
    """What ``filter.drop_overlapping_objects`` does (or would do) to the dataset."""
    f = _table(out, "filter", ["object_id", "cross_overlap_islands", "reason"])
    kept = _table(out, "select", ["object_id", "status"])
    if not len(f) or not len(kept):
        return {}
    overlapping = set(f.loc[f["cross_overlap_islands"] > 0, "object_id"]) | set(f.loc[f["reason"] == "object_overlap", "object_id"])
    k = kept[kept["status"] == "ok"]
    lose = k["object_id"].isin(overlapping)
    return {"objects_with_overlapping_islands": len(overlapping), "kept_islands_in_them": int(lose.sum()),
            "kept_islands_without_them": int((~lose).sum()),
            "kept_objects_without_them": int(k.loc[~lose, "object_id"].nunique())}


def tiling_summary(out: Path) -> dict:
    """Artist islands whose UVs leave the unit square, and those spanning more than one tile."""
    t = _table(out, "split", ["island", "status", "uv"])
    if not len(t):
        return {}
    t = t[(t["island"] >= 0) & (t["status"] == "ok")]
    outside = spans = 0
    for uv in t["uv"]:
        a = np.asarray(uv, dtype=np.float64).reshape(-1, 2)
        if not len(a):
            continue
        outside += bool((a < 0).any() or (a > 1).any())
        spans += bool((np.ptp(a, axis=0) > 1).any())
    return {"islands": int(len(t)), "outside_unit_square": int(outside), "spanning_more_than_one_tile": int(spans)}


def write_card(out: Path, summary: dict, cfg: dict, source: str) -> dict:
    out = Path(out)
    hist = histogram_png(_vertex_counts(out), out / "island_vertex_histogram.png", cfg["filter"]["max_vertices"])
    stages = {}
    for name, st in summary.items():
        stages[name] = {"unit": STAGE_UNITS.get(name, "rows"), "rows": st["rows"], "status": st["status"],
                        "dropped_by_reason": st["reasons"], "objects_with_ok_rows": st["objects_ok"],
                        "seconds_total_cpu": round(st["seconds"], 3)}
    sel = summary.get("select", {})
    card = {
        "name": "artuv-bench curated islands",
        "recipe": "ArtUV-200K (Chen et al., 2025, Sec. 3); thresholds in the config below",
        "source": source, "stages": stages, "island_vertex_counts": hist,
        "final": {"islands": sel.get("status", {}).get("ok", 0), "objects": sel.get("objects_ok", 0)},
        "hand_picking": ("hook " + cfg["select"]["hook"]) if cfg["select"]["hook"] else
                        "none (the paper hand-picked semantic islands; no hook was configured)",
        "procedure": {"unwrap": cfg["unwrap"], "score": cfg["score"], "band": [cfg["select"]["ssim_min"],
                                                                             cfg["select"]["ssim_max"]]},
        "yields_by_source": yields_by_source(out), "unwrap": unwrap_summary(out),
        "validation": validation_summary(out), "overlapping_objects": overlap_effect(out),
        "tiling_uvs": tiling_summary(out), "distinct_islands": distinct_islands(out),
        "config": cfg,
    }
    write_json(out / "dataset_card.json", card)
    lines = ["# Dataset card", "", f"Source: `{source}`  ", f"Recipe: {card['recipe']}  ",
             f"Hand-picking: {card['hand_picking']}", "",
             f"**Final dataset: {card['final']['islands']} islands from {card['final']['objects']} objects** "
             "(`dataset/part-*.parquet`).", "",
             "| stage | unit | rows | ok | dropped | error | objects with ok rows | dropped / error by reason |",
             "|---|---|---:|---:|---:|---:|---:|---|"]
    for name, s in stages.items():
        reasons = ", ".join(f"{k}: {v}" for k, v in s["dropped_by_reason"].items()) or "-"
        lines.append(f"| {name} | {s['unit']} | {s['rows']} | {s['status'].get('ok', 0)} | "
                     f"{s['status'].get('dropped', 0)} | {s['status'].get('error', 0)} | "
                     f"{s['objects_with_ok_rows']} | {reasons} |")
    c_u, c_s = cfg["unwrap"], cfg["score"]
    lines += ["", "## Procedure", "",
              f"- Unwrap: {c_u['backend']}, " + (f"to convergence (relative energy change <= {c_u['tolerance']:g} "
              f"between rounds from {c_u['first_round']} iterations, doubling; budget {c_u['iterations']})"
              if c_u["tolerance"] > 0 else f"exactly {c_u['iterations']} iterations"),
              f"- Score: alignment `{c_s['alignment']}`, mirroring {'on' if c_s['allow_reflection'] else 'off'}, "
              f"style `{c_s['style']}`, {c_s['resolution']} px, 7x7 SSIM; band "
              f"{cfg['select']['ssim_min']} <= SSIM <= {cfg['select']['ssim_max']} (the paper's)"]
    uw = card["unwrap"]
    if uw:
        lines.append(f"- Minimum Stretch: {uw['converged']} of {uw['islands']} islands converged, "
                     f"{uw['not_converged']} did not within the budget (`unwrap_not_converged`); median "
                     f"{uw['iterations_median']:.0f} iterations; iterations used: "
                     + ", ".join(f"{k}: {v}" for k, v in uw["iterations_counts"].items()))
    ys = card["yields_by_source"]
    if ys:
        lines += ["", "## Yield per source", "",
                  "| source | objects | ingested | islands | pass filter | unwrapped | scored | kept (objects) |",
                  "|---|---:|---:|---:|---:|---:|---:|---:|"]
        for y in ys:
            lines.append(f"| {y['source']} | {y['objects']} | {y['objects_ingested']} | {y.get('islands', 0)} | "
                         f"{y.get('filtered', 0)} | {y.get('unwrapped', 0)} | {y.get('scored', 0)} | "
                         f"{y.get('kept', 0)} ({y.get('kept_objects', 0)}) |")
    va = card["validation"]
    if va:
        n = max(va["islands"], 1)
        d = va["difference"]
        lines += ["", "## What the band holds", "",
                  f"- Reproduced by LSCM (its SSIM to the artist UV above {cfg['select']['ssim_max']} under the "
                  f"same score): {va['reproduced_by_lscm']} of {va['islands']} kept islands "
                  f"({100 * va['reproduced_share']:.1f}%); Minimum Stretch is below the bound on all of them, by selection.",
                  f"- Minimum Stretch differs from the artist mainly by orientation (matches once rotated): "
                  f"{d['orientation']} ({100 * d['orientation'] / n:.1f}%); by non-uniform scale or shear (matches "
                  f"after an affine map): {d['scale']} ({100 * d['scale'] / n:.1f}%); by shape: {d['shape']} "
                  f"({100 * d['shape'] / n:.1f}%)."]
    di = card["distinct_islands"]
    if di:
        lines += ["", f"Distinct islands: {di['distinct']} of {di['islands']} kept islands are not copies of another "
                  "kept island (copies: the same faces, 3D shape and UV layout up to translation and scale; "
                  "instanced or repeated parts). Nothing is deduplicated; a training split by object keeps copies together."]
    ov = card["overlapping_objects"]
    if ov:
        lines += ["", f"Objects whose islands overlap each other: {ov['objects_with_overlapping_islands']}. "
                  f"Dropping them (`filter.drop_overlapping_objects`, "
                  f"{'on' if cfg['filter']['drop_overlapping_objects'] else 'off'} here) leaves "
                  f"{ov['kept_islands_without_them']} kept islands from {ov['kept_objects_without_them']} objects "
                  f"({ov['kept_islands_in_them']} kept islands lie in such objects)."]
    ti = card["tiling_uvs"]
    if ti:
        lines += ["", f"Tiling UVs: {ti['outside_unit_square']} of {ti['islands']} islands leave the unit square, "
                  f"{ti['spanning_more_than_one_tile']} span more than one tile; they are kept and scored like any "
                  "other (docs/curation.md, \"Tiling UVs\")."]
    lines += ["", "![island vertex counts](island_vertex_histogram.png)", "",
              f"Islands (split, ok): {hist['islands']}; median vertices {hist['median_vertices']}; "
              f"share below {cfg['filter']['max_vertices']}: {100 * hist['share_below_max_vertices']:.1f}% "
              "(paper: over 97%).", "", "Config:", "", "```json", json.dumps(cfg, indent=1, sort_keys=True), "```", ""]
    (out / "dataset_card.md").write_text("\n".join(lines), encoding="utf-8")
    return card
