"""The parameters and tolerances of the metric definitions, and what a metric is (:class:`MetricInfo`).

Kept apart from the package's registry so every metric family imports them without importing the
registry that imports the families.
"""
from __future__ import annotations

from dataclasses import dataclass

# --- parameters and tolerances of the metric definitions (one place) -------------------------
#: a valid face is UV-degenerate when sigma2 <= SIGMA_EPS * sigma1 (or sigma1 == 0)
SIGMA_EPS = 1e-12
#: PartUV clips the per-face area distortion max(r, 1/r) at this value
PARTUV_AREA_CLIP = 10.0
#: a UV boundary edge is axis-aligned within this many degrees of u or v (after best rotation)
AXIS_TOL_DEG = 5.0
#: an intersection counts as overlap above this share of the smaller triangle's UV area
OVERLAP_REL_TOL = 1e-6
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
