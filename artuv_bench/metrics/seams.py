"""Fragments and seam length.

Islands, UV boundary edges and seams are :mod:`artuv_bench.geometry.islands`' definitions, with UVs
compared exactly (``uv_tol=0``: a method's output shares its UVs exactly); the names are
re-exported here for the metric families that use them.
"""
from __future__ import annotations

import numpy as np

from ..geometry import corner_areas_3d
from ..geometry.islands import corner_uv_ids, first_index, halfedge_keys, indexed_uv_ids, island_labels, seam_edges, uv_boundary


def fragments(labels: np.ndarray) -> int:
    """Number of islands (distinct labels)."""
    return int(len(np.unique(labels)))


def seam_length(X: np.ndarray, edge3d: np.ndarray, edgeuv: np.ndarray,
                area_total: float | None = None) -> float:
    """Total 3D length of seams / ``sqrt(area_total / pi)`` (OptCuts' normalisation).

    ``X : (m, 3, 3)`` corner positions, ``edge3d, edgeuv`` from :func:`halfedge_keys`;
    ``area_total`` the mesh's total 3D area (from ``X`` when not given).  0 for a
    mesh without seams, NaN for no faces or zero area.
    """
    if len(X) == 0:
        return float("nan")
    h = seam_edges(edge3d, edgeuv)
    f, e = h // 3, h % 3
    length = float(np.linalg.norm(X[f, (e + 1) % 3] - X[f, e], axis=1).sum())
    if area_total is None:
        area_total = float(corner_areas_3d(X).sum())
    return length / float(np.sqrt(area_total / np.pi)) if area_total > 0 else float("nan")
