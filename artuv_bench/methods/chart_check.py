"""Which charts of an unwrap came back broken: NaN, collapsed, folded, or cut by the solver.

Blender reports a failed chart only as a console warning (and its Minimum Stretch is not
deterministic on charts that are not disks: the same chart can come back folded in one
call and clean in the next), so every Blender method checks each chart of its output
here, retries the broken ones, and records what stayed broken (:mod:`.blender_methods`).

A chart is judged against its own 3D geometry, never against another method:

- ``nan``: a corner UV is NaN or infinite;
- ``split_vertex``: a vertex of the chart (after cutting at the seams) got two UVs, so the
  solver cut the chart somewhere no seam is (Blender does this to charts it cannot
  flatten as one piece);
- ``collapsed``: the chart's UV area per 3D area is below :data:`COLLAPSE_RATIO` times the
  layout's median over charts (a chart flattened onto a line or a point);
- ``folded``: more than :data:`FOLD_LIMIT` of the chart's UV area lies in faces turned
  against its dominant winding.  The cut charts are flat-able pieces the solvers
  map without folds: on the artuv test split, Blender's three solvers fold no chart by
  more than 0.5% of its area except the broken ones, which fold 10-50% (measured,
  ``docs/evaluation.md``).
"""
from __future__ import annotations

import numpy as np

from ..geometry import signed_areas_2d, triangle_areas_3d

#: share of a chart's UV area allowed in faces against its winding
FOLD_LIMIT = 0.01
#: a chart's UV/3D area ratio below this times the median ratio of the layout: collapsed
COLLAPSE_RATIO = 1e-6
#: two UVs of one chart vertex closer than this (relative to the layout's size) are the same
SAME_UV = 1e-6

REASONS = ("nan", "split_vertex", "collapsed", "folded")


def chart_failures(Vc: np.ndarray, Fc: np.ndarray, labels: np.ndarray, corner: np.ndarray) -> np.ndarray:
    """Reason per chart (``""`` when the chart is fine), charts numbered by ``labels``.

    ``Fc (m, 3)`` faces on the cut vertices and ``labels (m,)`` the chart of each face
    (:func:`..charts.cut`), ``Vc`` the positions of the cut vertices (``welded[vert_of]``),
    ``corner (m, 3, 2)`` the UVs.
    """
    n_charts = int(labels.max()) + 1 if len(labels) else 0
    reason = np.full(n_charts, "", dtype="U12")
    corner = np.asarray(corner, dtype=np.float64)
    finite = np.isfinite(corner).all(axis=(1, 2))
    reason[np.unique(labels[~finite])] = "nan"

    flat = corner.reshape(-1, 2)
    good = np.isfinite(flat).all(axis=1)
    scale = float(np.ptp(flat[good], axis=0).max()) if good.any() else 0.0
    # one UV per cut vertex: the spread of the UVs given to each vertex
    vid = Fc.reshape(-1)
    lo = np.full((int(vid.max()) + 1 if len(vid) else 0, 2), np.inf)
    hi = np.full_like(lo, -np.inf)
    np.minimum.at(lo, vid[good], flat[good])
    np.maximum.at(hi, vid[good], flat[good])
    spread = np.where(np.isfinite(lo) & np.isfinite(hi), hi - lo, 0.0).max(axis=1)
    split = np.zeros(n_charts, dtype=bool)
    np.logical_or.at(split, np.repeat(labels, 3), (spread > SAME_UV * max(scale, 1e-300))[vid])
    reason[(reason == "") & split] = "split_vertex"

    # areas per chart: 3D, UV (absolute), UV against the dominant winding
    a3 = triangle_areas_3d(Vc, Fc)
    s = np.where(finite, signed_areas_2d(np.nan_to_num(corner.reshape(-1, 2)), np.arange(3 * len(Fc)).reshape(-1, 3)),
                 0.0)
    area3 = np.bincount(labels, a3, n_charts)
    area_uv = np.bincount(labels, np.abs(s), n_charts)
    signed = np.bincount(labels, s, n_charts)
    against = np.bincount(labels, np.where(s * np.sign(signed)[labels] < 0, np.abs(s), 0.0), n_charts)
    ratio = np.divide(area_uv, area3, out=np.zeros(n_charts), where=area3 > 0)
    live = (area3 > 0) & (reason == "")
    median = float(np.median(ratio[live & (ratio > 0)])) if (live & (ratio > 0)).any() else 0.0
    collapsed = live & (ratio <= COLLAPSE_RATIO * median) if median > 0 else live
    reason[collapsed] = "collapsed"
    folded = (reason == "") & (area_uv > 0) & (against > FOLD_LIMIT * area_uv)
    reason[folded] = "folded"
    return reason


def folded_share(V, Fc, labels, corner) -> np.ndarray:
    """Per chart, the share of its UV area against its dominant winding (for the measurement)."""
    n_charts = int(labels.max()) + 1 if len(labels) else 0
    corner = np.nan_to_num(np.asarray(corner, dtype=np.float64))
    s = signed_areas_2d(corner.reshape(-1, 2), np.arange(3 * len(Fc)).reshape(-1, 3))
    area_uv = np.bincount(labels, np.abs(s), n_charts)
    signed = np.bincount(labels, s, n_charts)
    against = np.bincount(labels, np.where(s * np.sign(signed)[labels] < 0, np.abs(s), 0.0), n_charts)
    return np.divide(against, area_uv, out=np.zeros(n_charts), where=area_uv > 0)
