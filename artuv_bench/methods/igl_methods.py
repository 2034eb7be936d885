"""libigl's LSCM and SLIM, chart by chart (given seams).

Each chart is scaled so its UV area equals its 3D area, then charts are laid
side by side; the common packer places them for utilization.
"""
from __future__ import annotations

import numpy as np

from ..geometry import signed_areas_2d, triangle_areas_3d
from ..geometry.mesh import Mesh
from . import BUILTIN, MethodError
from ..geometry.charts import Chart, assemble, layout_rows, split_charts


def _unit_scale(uv: np.ndarray, ch: Chart) -> np.ndarray:
    a_uv = np.abs(signed_areas_2d(uv, ch.F)).sum()
    a_3d = triangle_areas_3d(ch.V, ch.F).sum()
    return uv * np.sqrt(a_3d / a_uv) if a_uv > 0 else uv


def lscm_chart(ch: Chart) -> np.ndarray:
    """LSCM with the two boundary vertices farthest apart pinned (:func:`artuv_bench.solvers.lscm.lscm`)."""
    from ..solvers import UnwrapError
    from ..solvers.lscm import lscm

    try:
        return lscm(ch.V, ch.F)[0]
    except UnwrapError as exc:
        if exc.reason == "lscm_no_boundary":
            raise MethodError("closed_chart", f"a chart of {len(ch.F)} faces has no boundary") from None
        raise MethodError("lscm_failed", exc.detail) from None


def slim_chart(ch: Chart, iterations: int) -> tuple[np.ndarray, bool]:
    """SLIM from a Tutte init on disks; other charts start from LSCM. Returns (uv, used_fallback)."""
    from ..solvers import UnwrapError
    from ..solvers.slim import slim

    if ch.is_disk:
        try:
            uv, _ = slim(ch.V, ch.F, iterations)
            if np.isfinite(uv).all():
                return uv, False
        except UnwrapError:
            pass
    return lscm_chart(ch), True


class _PerChart:
    def __init__(self, iterations: int = 10):
        self.iterations = iterations
        self.fallbacks = 0

    def unwrap(self, mesh: Mesh, seams: np.ndarray | None = None) -> Mesh:
        if seams is None:
            raise MethodError("needs_seams", f"{self.info.name} parameterizes given charts; pass seams")
        charts = split_charts(mesh, np.asarray(seams, dtype=np.int64).reshape(-1, 2))
        uvs = [_unit_scale(self._chart(ch), ch) for ch in charts]
        return assemble(mesh, charts, layout_rows(uvs))


class LSCM(_PerChart):
    info = BUILTIN["igl-lscm"]

    def _chart(self, ch):
        return lscm_chart(ch)


class SLIM(_PerChart):
    info = BUILTIN["igl-slim"]

    def _chart(self, ch):
        uv, fell = slim_chart(ch, self.iterations)
        self.fallbacks += fell
        return uv
