"""PartUV (Wang et al., SIGGRAPH Asia 2025; pip ``partuv``) with a geometric part hierarchy.

PartUV's C++ core (``partuv._core.pipeline_numpy``) charts a mesh top-down along a binary merge tree
over its faces and flattens each chart (ABF, 5 iterations), splitting a part further while its
distortion exceeds ``threshold`` (1.25).  Its published pipeline builds that tree from PartField's
learned per-face features; PartField's weights cannot be downloaded here, so this method builds the
tree the same way (Ward agglomeration restricted to face adjacency, scikit-learn) on geometric
features instead: each face's centroid over the bounding-box diagonal and its unit normal times
``normal_weight`` (0.5).  The method is therefore "PartUV charting given a geometric hierarchy", not
the published pipeline, and is labelled so; the paper's own numbers are in the reported rows.

``import partuv`` loads PartField's network code (torch, lightning, torch_scatter, a CUDA model), so the
compiled core is imported on its own (the package's folder registered without running its
``__init__``).  The core calls ``exit(3)`` on a face that repeats a vertex and on a tree of the wrong
size: the mesh is welded and given to it through :func:`..charts.manifold_cut`, and the tree is
checked first.  Charts come back unpacked (each at its 3D area, overlapping near the origin) and in
PartUV's own face order; they are matched back to the input faces by exact position and laid side by
side (the common packer packs them).  Faces PartUV drops (zero area) take their vertices' UVs.

The config is the official repository's ``config/config.yaml`` (the wheel ships none) with one
OpenMP thread; PAMO simplification (CUDA) stays off.  Deterministic: the same layout in fresh
processes and with 1 or 2 threads.
"""
from __future__ import annotations

import contextlib
import importlib
import importlib.util
import os
import sys
import tempfile
import types

import numpy as np

from ..geometry.charts import layout_rows, manifold_cut
from ..geometry import weld
from ..geometry.mesh import Mesh
from . import BUILTIN, MethodError


def _core():
    """``partuv._core`` without ``partuv/__init__`` (PartField's torch stack)."""
    if "partuv._core" in sys.modules:
        return sys.modules["partuv._core"]
    spec = importlib.util.find_spec("partuv")
    if spec is None:
        raise MethodError("partuv_unavailable", "the partuv package is not installed: pip install --no-deps partuv")
    if "partuv" not in sys.modules:
        pkg = types.ModuleType("partuv")
        pkg.__path__ = list(spec.submodule_search_locations)
        pkg.__spec__ = spec
        sys.modules["partuv"] = pkg
    return importlib.import_module("partuv._core")


def _yaml(d: dict, indent: int = 0) -> list[str]:
    out = []
    for k, v in d.items():
        pad = " " * indent
        if isinstance(v, dict):
            out += [f"{pad}{k}:"] + _yaml(v, indent + 2)
        elif isinstance(v, bool):
            out.append(f"{pad}{k}: {'true' if v else 'false'}")
        elif isinstance(v, str):
            out.append(f'{pad}{k}: "{v}"')
        else:
            out.append(f"{pad}{k}: {v}")
    return out


def face_adjacency(F: np.ndarray):
    """Sparse ``(m, m)`` adjacency of faces sharing an edge."""
    import scipy.sparse as sp

    m = len(F)
    e = np.sort(F[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2), axis=1)
    _, eid = np.unique(e, axis=0, return_inverse=True)
    inc = sp.coo_matrix((np.ones(3 * m), (np.repeat(np.arange(m), 3), eid.reshape(-1))),
                        shape=(m, int(eid.max()) + 1)).tocsr()
    A = (inc @ inc.T).tocoo()
    keep = A.row != A.col
    return sp.coo_matrix((np.ones(int(keep.sum())), (A.row[keep], A.col[keep])), shape=(m, m)).tocsr()


def geometric_tree(V: np.ndarray, F: np.ndarray, normal_weight: float = 0.5) -> dict:
    """PartUV's tree over faces, ``{m + i: {"left": a, "right": b}}`` (leaves: face ids), from Ward
    agglomeration on [centroid / diagonal, normal_weight * normal] restricted to face adjacency."""
    import warnings

    from sklearn.cluster import AgglomerativeClustering

    tri = V[F]
    cen = tri.mean(axis=1)
    nrm = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    ln = np.linalg.norm(nrm, axis=1, keepdims=True)
    nrm = np.divide(nrm, ln, out=np.zeros_like(nrm), where=ln > 0)
    diag = float(np.linalg.norm(np.ptp(V, axis=0))) or 1.0
    X = np.hstack([(cen - cen.mean(axis=0)) / diag, normal_weight * nrm])
    with warnings.catch_warnings():   # a mesh of several pieces: scikit-learn links them itself
        warnings.simplefilter("ignore")
        children = AgglomerativeClustering(n_clusters=1, linkage="ward", connectivity=face_adjacency(F)).fit(X).children_
    m = len(F)
    if len(children) != m - 1:
        raise MethodError("partuv_bad_tree", f"{len(children)} merges for {m} faces")
    return {m + i: {"left": int(a), "right": int(b)} for i, (a, b) in enumerate(children)}


@contextlib.contextmanager
def _quiet():
    """The core prints its progress on the process's stdout and stderr: silenced while it runs."""
    sys.stdout.flush()
    sys.stderr.flush()
    saved = os.dup(1), os.dup(2)
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, 1)
        os.dup2(devnull, 2)
        yield
    finally:
        os.dup2(saved[0], 1)
        os.dup2(saved[1], 2)
        for fd in (devnull, *saved):
            os.close(fd)


class PartUV:
    info = BUILTIN["partuv"]

    def __init__(self, threshold: float = 1.25, normal_weight: float = 0.5, unwrap: str = "abf",
                 abf_iters: int = 5, agg_parts: int = 10, parallel_depth: int = 10, component_max_depth: int = 10,
                 threads: int = 1):
        self.threshold, self.normal_weight = float(threshold), float(normal_weight)
        self.unwrap_method, self.abf_iters, self.agg_parts = str(unwrap), int(abf_iters), int(agg_parts)
        self.parallel_depth, self.component_max_depth, self.threads = (int(parallel_depth), int(component_max_depth),
                                                                       int(threads))
        self.stats: dict[str, float] = {}

    def _config(self) -> dict:
        return {"verbose": False, "save_stuff": False, "num_cuda_streams": 0,
                "pipeline": {"threshold": self.threshold, "parallelDepth": self.parallel_depth,
                             "component_maxDepth": self.component_max_depth, "checkSelfIntersection": False,
                             "checkNon2Manifold": True, "num_omp_threads": self.threads, "num_cuda_streams": 0},
                "unwrap": {"method": self.unwrap_method, "abf_iters": self.abf_iters, "agg_parts": self.agg_parts,
                           "pamo": False, "usePamoFaceThreshold": 1000}}

    def unwrap(self, mesh: Mesh, seams=None) -> Mesh:
        core = _core()
        index, welded = weld(mesh.V)
        Fw = index[mesh.F]
        Fs, vert_of = manifold_cut(Fw, len(welded))
        Vs = welded[vert_of]
        if len(Fs) < 2:
            raise MethodError("partuv_too_small", f"{len(Fs)} face(s): PartUV needs a tree of at least two")
        tree = geometric_tree(Vs, Fs, self.normal_weight)
        with tempfile.TemporaryDirectory(prefix="partuv-") as tmp:
            cfg = os.path.join(tmp, "config.yaml")
            with open(cfg, "w") as fh:
                fh.write("\n".join(_yaml(self._config())) + "\n")
            with _quiet():
                final, parts = core.pipeline_numpy(np.asfortranarray(Vs, dtype=np.float64),
                                                   np.asfortranarray(Fs, dtype=np.int32), tree, cfg,
                                                   self.threshold, False)
        whole = final.to_components()          # every chart, on vertices split at PartUV's seams
        cV, cF = np.asarray(whole.V, dtype=np.float64), np.asarray(whole.F, dtype=np.int64)
        cUV = np.asarray(whole.UV, dtype=np.float64)
        if not len(cF):
            raise MethodError("partuv_failed", "PartUV returned no faces")
        # its charts (faces joined through shared vertices) side by side; the common packer packs them
        from scipy.sparse import coo_matrix
        from scipy.sparse.csgraph import connected_components

        rows = np.repeat(np.arange(len(cF)), 3)
        inc = coo_matrix((np.ones(cF.size), (rows, cF.reshape(-1))), shape=(len(cF), len(cV))).tocsr()
        n_charts, chart = connected_components(inc @ inc.T, directed=False)
        vchart = np.zeros(len(cV), dtype=np.int64)
        vchart[cF.reshape(-1)] = np.repeat(chart, 3)
        used = np.zeros(len(cV), dtype=bool)
        used[cF.reshape(-1)] = True
        groups = [np.flatnonzero(used & (vchart == k)) for k in range(n_charts)]
        laid = cUV.copy()
        for verts, uv in zip(groups, layout_rows([cUV[g] for g in groups])):
            laid[verts] = uv
        corner = np.full((len(Fs), 3, 2), np.nan)
        faces, local = _match(Vs, Fs, cV, cF)
        corner[faces] = laid[local]
        missing = ~np.isfinite(corner).all(axis=(1, 2))
        if missing.all():
            raise MethodError("partuv_failed", "no output face matched an input face")
        if missing.any():   # faces PartUV dropped (zero area): a UV their vertices have elsewhere
            seen = np.full((len(vert_of), 2), np.nan)
            ok = ~missing
            seen[Fs[ok].reshape(-1)] = corner[ok].reshape(-1, 2)
            fill = seen[Fs[missing]]
            corner[missing] = np.where(np.isfinite(fill), fill, 0.0)
        self.stats = {"partuv_charts": float(n_charts), "partuv_parts": float(len(parts)),
                      "partuv_dropped_faces": float(missing.sum()), "partuv_distortion": float(final.distortion)}
        key = np.column_stack([Fw.reshape(-1).astype(np.float64), corner.reshape(-1, 2)])
        uniq, inv = np.unique(key, axis=0, return_inverse=True)
        return Mesh(mesh.V, mesh.F, uniq[:, 1:], inv.reshape(-1, 3), name=mesh.name)


def _match(Vs: np.ndarray, Fs: np.ndarray, cV: np.ndarray, cF: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(faces, local)``: input face ``faces[i]`` is one of PartUV's faces, and its corner ``j`` is
    PartUV's vertex ``local[i, j]``.  Matched by exact positions (PartUV copies them bit for bit), each
    input face once; faces PartUV dropped are not in ``faces``."""
    _, pid = np.unique(np.vstack([Vs, cV]), axis=0, return_inverse=True)
    pid = pid.reshape(-1)
    p_in, p_out = pid[:len(Vs)][Fs], pid[len(Vs):][cF]
    pool: dict[tuple, list[int]] = {}
    for f, key in enumerate(map(tuple, np.sort(p_in, axis=1).tolist())):
        pool.setdefault(key, []).append(f)
    faces, rows = [], []
    for r, key in enumerate(map(tuple, np.sort(p_out, axis=1).tolist())):
        lst = pool.get(key)
        if lst:
            faces.append(lst.pop(0))
            rows.append(r)
    faces, rows = np.asarray(faces, dtype=np.int64), np.asarray(rows, dtype=np.int64)
    if not len(rows):
        return faces, np.zeros((0, 3), dtype=np.int64)
    cols = np.argmax(p_out[rows][:, None, :] == p_in[faces][:, :, None], axis=2)   # corner j -> PartUV's corner
    return faces, cF[rows][np.arange(len(rows))[:, None], cols]
