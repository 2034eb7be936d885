"""Reading a results folder and formatting its numbers: shared by the leaderboard and the report.

``results/<benchmark>/<method>/<config>/<mesh>.parquet`` (long rows) and ``.../_run.json`` (the run
record); see :mod:`artuv_bench.evaluation.evaluate`.
"""
from __future__ import annotations

import json
import math
from pathlib import Path

import pandas as pd

#: how a missing value is printed (never as 0)
MISSING = "–"


def load_results(results: Path) -> pd.DataFrame:
    """Every result row under ``results`` with an ``entry`` label per (method, config)."""
    files = sorted(p for p in Path(results).glob("*/*/*/*.parquet") if not p.name.startswith("_"))
    if not files:
        return pd.DataFrame(columns=["benchmark", "method", "config", "mesh", "metric", "value", "status", "entry"])
    df = pd.concat([pd.read_parquet(p) for p in files], ignore_index=True)
    labels = {}
    for (bench, method), g in df.groupby(["benchmark", "method"]):
        configs = sorted(g["config"].unique())
        for c in configs:
            sub = g[g["config"] == c]
            label = method
            if len(configs) > 1:
                prov = ",".join(sorted(set(sub["seam_provider"]) - {""})) or "-"
                label = f"{method} [seams: {prov}; {c[:6]}]"
            labels[(bench, method, c)] = label
    df["entry"] = [labels[k] for k in zip(df["benchmark"], df["method"], df["config"])]
    return df


def load_runs(results: Path) -> dict[tuple[str, str, str], dict]:
    runs = {}
    for p in Path(results).glob("*/*/*/_run.json"):
        rec = json.loads(p.read_text())
        runs[(rec["benchmark"]["name"], rec["method"]["name"], rec["config_fingerprint"])] = rec
    return runs


def fmt(x, digits: int = 4) -> str:
    """Numbers to ``digits`` significant digits; missing (None, NaN) as :data:`MISSING`; strings as is."""
    if isinstance(x, str):
        return x
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return MISSING
    x = float(x)
    if abs(x) >= 10 ** digits:
        return f"{x:.0f}"
    return f"{x:.{digits}g}"
