"""UVAtlas (Microsoft's isochart atlas generator) through Open3D's ``compute_uvatlas``.

Charting, parameterization and packing in one call, like xatlas.  Parameters, all recorded in the
results' key: ``size`` (texture side in pixels, 512), ``gutter`` (pixels between charts, 1.0),
``max_stretch`` (UVAtlas's stretch limit in [0, 1]: 0 allows none, 1 any; Open3D's default 1/6) and
``parallel_partitions`` (1: the mesh is charted whole).  The number of charts is not a parameter:
Open3D passes ``maxChartNumber = 0`` (no limit) to UVAtlas and exposes no other value.

The mesh is welded on exact positions first (so a file split at its own UV seams is charted as one
surface, as the Blender methods do), and made safe for UVAtlas, which crashes the process (SIGSEGV)
on an edge shared by three or more faces and on a face that repeats a vertex: such edges are cut
(the faces on them no longer share the edge's vertices) and such faces get their own copies of the
repeated vertex.  Faces keep their order, so corner UVs map back one to one.

UVAtlas is not deterministic (Open3D issue 6348: no seed, chart counts vary by one or two between
runs on the same mesh); docs/evaluation.md says so beside its rows.
"""
from __future__ import annotations

import numpy as np

from ..geometry.charts import manifold_cut
from ..geometry import weld
from ..geometry.mesh import Mesh
from . import BUILTIN, MethodError


class UVAtlas:
    info = BUILTIN["uvatlas"]

    def __init__(self, size: int = 512, gutter: float = 1.0, max_stretch: float = 1.0 / 6.0,
                 parallel_partitions: int = 1, nthreads: int = 1):
        self.size, self.gutter, self.max_stretch = int(size), float(gutter), float(max_stretch)
        self.parallel_partitions, self.nthreads = int(parallel_partitions), int(nthreads)
        self.stats: dict[str, float] = {}

    def unwrap(self, mesh: Mesh, seams=None) -> Mesh:
        try:
            import open3d as o3d
        except ImportError as exc:
            raise MethodError("uvatlas_unavailable", f"open3d is not installed ({exc}): pip install open3d-cpu")
        index, welded = weld(mesh.V)
        Fw = index[mesh.F]
        Fs, vert_of = manifold_cut(Fw, len(welded))
        t = o3d.t.geometry.TriangleMesh()
        t.vertex.positions = o3d.core.Tensor(np.ascontiguousarray(welded[vert_of], dtype=np.float32))
        t.triangle.indices = o3d.core.Tensor(np.ascontiguousarray(Fs, dtype=np.int64))
        o3d.utility.set_verbosity_level(o3d.utility.VerbosityLevel.Error)
        try:
            stretch, charts, partitions = t.compute_uvatlas(
                size=self.size, gutter=self.gutter, max_stretch=self.max_stretch,
                parallel_partitions=self.parallel_partitions, nthreads=self.nthreads)
        except RuntimeError as exc:
            raise MethodError("uvatlas_failed", str(exc).strip().splitlines()[-1][:300]) from None
        corner = t.triangle.texture_uvs.numpy().astype(np.float64)
        if corner.shape != (len(mesh.F), 3, 2):
            raise MethodError("uvatlas_changed_mesh", f"texture_uvs {corner.shape} for {len(mesh.F)} faces")
        self.stats = {"uvatlas_charts": float(charts), "uvatlas_max_stretch": float(stretch)}
        # one UV per (welded vertex, UV): a chart's interior vertex gets one UV index
        key = np.column_stack([Fw.reshape(-1).astype(np.float64), corner.reshape(-1, 2)])
        uniq, inv = np.unique(key, axis=0, return_inverse=True)
        return Mesh(mesh.V, mesh.F, uniq[:, 1:], inv.reshape(-1, 3), name=mesh.name)
