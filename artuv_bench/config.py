"""Curation configuration: declarative TOML (data only) over typed defaults."""
from __future__ import annotations

import copy
import hashlib
import json
import tomllib
from pathlib import Path

from .geometry import OVERLAP_REL_TOL, UV_TOL

PIPELINES = Path(__file__).resolve().parent / "pipelines"   # package data (a wheel installs it)

#: Defaults are the paper's recipe; artuv_bench/pipelines/artuv200k.toml states them explicitly.
DEFAULTS: dict = {
    "run": {"shard_size": 16},
    "ingest": {
        "max_faces": 2_000_000,
        "max_file_bytes": 512 * 1024 * 1024,
        "weld_tolerance": 0.0,
        "exclude_benchmarks": ["artuv"],
    },
    "split": {"weld_tolerance": 0.0, "uv_tolerance": UV_TOL},
    "filter": {
        "min_vertices": 5,
        "max_vertices": 500,
        "overlap_rel_area": OVERLAP_REL_TOL,
        "drop_cross_island_overlap": False,
        "drop_overlapping_objects": False,
    },
    "unwrap": {"backend": "blender", "iterations": 640, "tolerance": 1e-5, "first_round": 10, "timeout_s": 120.0,
               "batch": False},
    "score": {
        "alignment": "axis",
        "resolution": 128,
        "style": "both",
        "allow_reflection": True,
        "margin_px": 4,
    },
    "select": {"ssim_min": 0.5, "ssim_max": 0.8, "hook": ""},
}


def _merge(base: dict, over: dict, path: str = "") -> dict:
    out = copy.deepcopy(base)
    for key, value in over.items():
        where = f"{path}{key}"
        if key not in base:
            raise ValueError(f"unknown config key {where!r}")
        if isinstance(base[key], dict):
            if not isinstance(value, dict):
                raise ValueError(f"config {where!r} must be a table")
            out[key] = _merge(base[key], value, where + ".")
        else:
            if isinstance(base[key], bool) != isinstance(value, bool):
                raise ValueError(f"config {where!r} must be {type(base[key]).__name__}")
            out[key] = type(base[key])(value) if not isinstance(base[key], bool) else value
    return out


def _take_stages(over: dict, into: dict) -> dict:
    """``over`` without its ``[stages]`` table, which goes into ``into``: ``extra`` (the plugin stages,
    ``"module:Class"`` or entry-point names) and one table of options per plugin stage, checked against
    that stage's own defaults when the run loads it (:mod:`artuv_bench.curate.plugins`).  ``--set
    stages.NAME.KEY=VALUE`` arrives as the key ``"NAME.KEY"``."""
    if "stages" not in over:
        return over
    over = dict(over)
    table = over.pop("stages")
    if not isinstance(table, dict):
        raise ValueError("config 'stages' must be a table")
    for key, value in table.items():
        if key == "extra":
            if not isinstance(value, list) or not all(isinstance(v, str) and v for v in value):
                raise ValueError("config 'stages.extra' must be a list of 'module:Class' or entry-point names")
            into["extra"] = list(value)
            continue
        name, dot, option = key.partition(".")
        if dot:
            value = {option: value}
        elif not isinstance(value, dict):
            raise ValueError(f"config 'stages.{key}' must be a table: the options of the plugin stage {key!r}")
        into[name] = {**into.get(name, {}), **copy.deepcopy(value)}
    return over


def load_config(path: str | Path | None = None, overrides: dict | None = None) -> dict:
    """Defaults, then the TOML file (if any), then ``overrides``; unknown keys are errors.

    The optional ``[stages]`` table (plugin stages) is kept as given, and only when given, so a
    config without plugin stages is exactly the built-in recipe's."""
    cfg, stages = DEFAULTS, {}
    if path is not None:
        with open(path, "rb") as fh:
            cfg = _merge(cfg, _take_stages(tomllib.load(fh), stages))
    if overrides:
        cfg = _merge(cfg, _take_stages(overrides, stages))
    cfg = copy.deepcopy(cfg)
    if stages:
        cfg["stages"] = stages
    return cfg


def fingerprint(*parts) -> str:
    """Stable short hash of JSON-serialisable parts."""
    blob = json.dumps(parts, sort_keys=True, default=str).encode()
    return hashlib.sha256(blob).hexdigest()[:16]


def parse_override(item: str) -> tuple[str, str, object]:
    """``"section.key=value"`` (value in TOML syntax; a bare word is a string) -> ``(section, key, value)``."""
    name, sep, raw = item.partition("=")
    section, dot, key = name.strip().partition(".")
    if not sep or not dot or not section or not key:
        raise ValueError(f"override {item!r} must look like section.key=value")
    try:
        value = tomllib.loads(f"v = {raw.strip()}")["v"]
    except tomllib.TOMLDecodeError:
        value = raw.strip()
    return section, key, value
