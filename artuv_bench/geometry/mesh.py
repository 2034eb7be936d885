"""One small array type for a triangle mesh with corner UVs.

``V : (n, 3) float64`` positions, ``F : (m, 3) int64`` triangles,
``UV : (k, 2) float64`` texture coordinates and ``FUV : (m, 3) int64`` the UV
index of every face corner (glTF-style meshes have ``FUV is F``).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass
class Mesh:
    V: np.ndarray
    F: np.ndarray
    UV: np.ndarray | None = None
    FUV: np.ndarray | None = None
    name: str = ""
    info: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.V = np.asarray(self.V, dtype=np.float64).reshape(-1, 3)
        self.F = np.asarray(self.F, dtype=np.int64).reshape(-1, 3)
        if self.UV is not None:
            self.UV = np.asarray(self.UV, dtype=np.float64).reshape(-1, 2)
            self.FUV = self.F if self.FUV is None else np.asarray(self.FUV, dtype=np.int64).reshape(-1, 3)

    @property
    def has_uv(self) -> bool:
        return self.UV is not None and len(self.UV) > 0

    @property
    def corner_uv(self) -> np.ndarray:
        """``(m, 3, 2)`` UV of every face corner."""
        if not self.has_uv:
            raise ValueError(f"mesh {self.name!r} has no UVs")
        return self.UV[self.FUV]


class MeshError(ValueError):
    """A mesh that cannot be used; ``reason`` is a short stable code for tables."""

    def __init__(self, reason: str, detail: str = "") -> None:
        super().__init__(f"{reason}: {detail}" if detail else reason)
        self.reason = reason
        self.detail = detail
