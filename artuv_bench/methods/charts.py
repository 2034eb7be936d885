"""Charts (the mesh cut along seams) and reassembling per-chart UVs into corner UVs."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..islands import face_island_labels, topology
from ..loaders import weld
from ..mesh import Mesh


@dataclass
class Chart:
    faces: np.ndarray    # (k,) face ids in the mesh
    verts: np.ndarray    # (n,) welded vertex ids used by the chart
    V: np.ndarray        # (n, 3)
    F: np.ndarray        # (k, 3) local indices

    @property
    def is_disk(self) -> bool:
        t = topology(self.F, len(self.V))
        return t["boundary_loops"] == 1 and t["euler"] == 1 and t["nonmanifold_edges"] == 0


def uv_charts(mesh: Mesh, uv_tol: float = 1e-6) -> np.ndarray:
    """``(m,)`` chart label per face: the mesh's UV islands (its seams as given)."""
    return face_island_labels(weld(mesh.V)[0][mesh.F], mesh.corner_uv, uv_tol)


def split_charts(mesh: Mesh, labels: np.ndarray) -> list[Chart]:
    """One chart per label, on welded positions (a chart's vertices are shared inside it only)."""
    index, welded = weld(mesh.V)
    Fw = index[mesh.F]
    order = np.argsort(labels, kind="stable")
    bounds = np.flatnonzero(np.diff(labels[order])) + 1
    out = []
    for faces in np.split(order, bounds):
        verts, local = np.unique(Fw[faces], return_inverse=True)
        out.append(Chart(faces, verts, welded[verts], local.reshape(-1, 3)))
    return out


def assemble(mesh: Mesh, charts: list[Chart], uvs: list[np.ndarray]) -> Mesh:
    """Corner-UV mesh from per-chart vertex UVs ``uvs[i] : (n_i, 2)`` (chart order)."""
    FUV = np.zeros_like(mesh.F)
    offset = 0
    for ch, uv in zip(charts, uvs):
        FUV[ch.faces] = ch.F + offset
        offset += len(uv)
    UV = np.concatenate(uvs) if uvs else np.zeros((0, 2))
    return Mesh(mesh.V, mesh.F, UV, FUV, name=mesh.name)


def layout_rows(uvs: list[np.ndarray], gap: float = 0.02) -> list[np.ndarray]:
    """Place charts side by side (normalised to unit height) so they do not overlap; the common
    packer repacks them later, this only keeps a method's raw output free of chart overlap."""
    out, x = [], 0.0
    for uv in uvs:
        lo = uv.min(axis=0)
        out.append(uv - lo + [x, 0.0])
        x += float(np.ptp(uv[:, 0])) + gap
    return out
