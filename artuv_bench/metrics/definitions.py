"""The parameters of the metric definitions (and their tolerances, imported from geometry), and what a metric is (:class:`MetricInfo`).

Kept apart from the package's registry so every metric family imports them without importing the
registry that imports the families.
"""
from __future__ import annotations

from dataclasses import dataclass

from ..geometry import OVERLAP_REL_TOL, SIGMA_EPS  # noqa: F401  (the tolerances live in geometry)

# --- parameters of the metric definitions (one place; their tolerances: :mod:`artuv_bench.geometry`)
#: PartUV clips the per-face area distortion max(r, 1/r) at this value
PARTUV_AREA_CLIP = 10.0
#: a UV boundary edge is axis-aligned within this many degrees of u or v (after best rotation)
AXIS_TOL_DEG = 5.0
#: the texel size of the atlas the ArtUV ``distortion`` is measured in
DEFAULT_TEXELS = 1024


@dataclass(frozen=True)
class MetricInfo:
    """What a metric is: its direction decides how the leaderboard ranks it."""
    name: str
    higher_is_better: bool
    unit: str
    description: str
    family: str
