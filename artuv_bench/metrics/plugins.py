"""Metrics from outside the package: ``--metric module:object`` and the entry-point group
``artuv_bench.metrics``.

A metric object has ``info`` (:class:`artuv_bench.metrics.MetricInfo`: name, direction, unit,
description, family) and ``compute(mesh) -> float`` on a :class:`artuv_bench.geometry.mesh.Mesh` with corner
UVs; optionally ``version`` (a string, default ``"1"``: change it when the numbers change) and
``layout`` (``"returned"``, the default: the layout as the method returned it, or ``"packed"``: after
the common packer).  Extra metrics are part of the results' key (their names and versions), so a
results folder never mixes rows with and without one; they are computed in the evaluation's
measuring process, beside the built-in metrics, and a metric that raises gives NaN for that mesh.
"""
from __future__ import annotations

import math
import sys
from dataclasses import dataclass

from . import ALL_METRICS, MetricInfo
from ..registry import load_spec, unique

ENTRY_POINT_GROUP = "artuv_bench.metrics"
LAYOUTS = ("returned", "packed")


@dataclass(frozen=True)
class ExtraMetric:
    spec: str            # "module:object", or "entry-point:<name>"
    info: MetricInfo
    version: str
    layout: str

    @property
    def name(self) -> str:
        return self.info.name


def _entry_points() -> dict:
    from importlib.metadata import entry_points
    return {ep.name: ep for ep in entry_points(group=ENTRY_POINT_GROUP)}


def _load(spec: str, import_path: str | None = None):
    if import_path and import_path not in sys.path:
        sys.path.insert(0, import_path)
    if spec.startswith("entry-point:"):
        return _entry_points()[spec.partition(":")[2]].load()
    return load_spec(spec, "a metric object")


def resolve(specs=(), import_path: str | None = None) -> list[ExtraMetric]:
    """The extra metrics: every entry point of the group, then ``specs``, checked (an ``info`` that is a
    :class:`MetricInfo`, a ``compute``, a name no built-in metric has, each name once), sorted by name."""
    found = [f"entry-point:{n}" for n in sorted(_entry_points())] + list(specs or ())
    out = []
    for spec in found:
        obj = _load(spec, import_path)
        info = getattr(obj, "info", None)
        if not isinstance(info, MetricInfo) or not callable(getattr(obj, "compute", None)):
            raise ValueError(f"metric {spec!r} needs info (a MetricInfo) and compute(mesh) -> float")
        if info.name in ALL_METRICS:
            raise ValueError(f"metric {spec!r} is named {info.name!r}, a built-in metric's name")
        layout = str(getattr(obj, "layout", "returned"))
        if layout not in LAYOUTS:
            raise ValueError(f"metric {spec!r}: layout must be one of {LAYOUTS}, not {layout!r}")
        out.append(ExtraMetric(spec, info, str(getattr(obj, "version", "1")), layout))
    unique(out, "metric")
    return sorted(out, key=lambda m: m.name)


def key(extra: list[ExtraMetric]) -> dict:
    """What the results' key records of the extra metrics: name -> version."""
    return {m.name: m.version for m in extra}


def compute(extra: list[ExtraMetric], raw, packed, import_path: str | None = None) -> dict[str, float]:
    """Every extra metric of one result (NaN where it raised or returned no finite number)."""
    out = {}
    for m in extra:
        try:
            value = float(_load(m.spec, import_path).compute(packed if m.layout == "packed" else raw))
        except Exception:  # a third-party metric failing on one mesh is a missing value, not a failed run
            value = math.nan
        out[m.name] = value
    return out
