"""Chart parameterizers used by curation: Blender's Minimum Stretch and libigl's SLIM.

``unwrap_chart(V, F, backend, iterations) -> ChartUV``; failures raise
:class:`UnwrapError` with a stable reason, including the ones Blender reports
only as a console warning.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..geometry import signed_areas_2d


class UnwrapError(RuntimeError):
    def __init__(self, reason: str, detail: str = "") -> None:
        super().__init__(f"{reason}: {detail}" if detail else reason)
        self.reason, self.detail = reason, detail


@dataclass
class ChartUV:
    uv: np.ndarray          # (n, 2) float64, one UV per chart vertex
    call_seconds: float     # time inside the backend's own solve call


BACKENDS = ("blender", "slim")


def check_uv(uv: np.ndarray, F: np.ndarray, backend: str) -> np.ndarray:
    """Refuse results that are not a layout: NaN/Inf, collapsed, or every face flat."""
    if not np.isfinite(uv).all():
        raise UnwrapError(f"{backend}_nan", "the solver returned NaN or Inf UVs")
    extent = np.ptp(uv, axis=0) if len(uv) else np.zeros(2)
    if extent.min() <= 1e-9:
        raise UnwrapError(f"{backend}_failed", f"UVs collapsed (extent {extent.tolist()}): the unwrap did not run")
    if not np.any(np.abs(signed_areas_2d(uv, F)) > 0):
        raise UnwrapError(f"{backend}_failed", "every UV triangle has zero area")
    return uv


def unwrap_chart(V: np.ndarray, F: np.ndarray, backend: str = "blender", iterations: int = 10) -> ChartUV:
    """Parameterize one disk-topology chart ``V (n,3)``, ``F (m,3)``."""
    if backend == "blender":
        from .blender import minimum_stretch
        uv, secs = minimum_stretch(V, F, iterations)
    elif backend == "slim":
        from .slim import slim
        uv, secs = slim(V, F, iterations)
    else:
        raise ValueError(f"unknown unwrap backend {backend!r}; choose from {BACKENDS}")
    return ChartUV(check_uv(uv, F, backend), secs)
