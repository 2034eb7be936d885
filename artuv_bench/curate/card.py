"""The dataset card: what went in, what came out, and why the rest did not (Markdown, JSON, PNG)."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq

from ..store import write_json

STAGE_UNITS = {"ingest": "objects", "split": "islands", "filter": "islands", "unwrap": "islands",
               "score": "islands", "select": "islands"}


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
    lines += ["", "![island vertex counts](island_vertex_histogram.png)", "",
              f"Islands (split, ok): {hist['islands']}; median vertices {hist['median_vertices']}; "
              f"share below {cfg['filter']['max_vertices']}: {100 * hist['share_below_max_vertices']:.1f}% "
              "(paper: over 97%).", "", "Config:", "", "```json", json.dumps(cfg, indent=1, sort_keys=True), "```", ""]
    (out / "dataset_card.md").write_text("\n".join(lines), encoding="utf-8")
    return card
