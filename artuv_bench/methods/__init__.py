"""Unwrappers behind one protocol, registered once, loaded lazily.

A method is any object with ``info: MethodInfo`` and
``unwrap(mesh: Mesh, seams: np.ndarray | None = None) -> Mesh``: it returns the
mesh with corner UVs (``UV``, ``FUV``).  ``seams`` are mesh edges, ``(s, 2) int64``
pairs of welded vertex ids (see :mod:`.charts`): the mesh "cut along the seams".
Methods with ``needs_seams=True`` parameterize each chart of the cut mesh; full
methods ignore seams.

Built-ins are listed in :data:`BUILTIN` (name -> "module:factory" plus metadata)
and imported only when used; third-party methods arrive through the entry-point
group ``artuv_bench.methods`` (each entry point loads a factory returning a
method object).
"""
from __future__ import annotations

import importlib
from dataclasses import asdict, dataclass
from typing import Protocol, runtime_checkable

import numpy as np

from ..geometry.mesh import Mesh
from ..errors import MethodError  # noqa: F401  (defined apart; the methods' API re-exports it)
from ..registry import load_spec, unique

ENTRY_POINT_GROUP = "artuv_bench.methods"


@dataclass(frozen=True)
class MethodInfo:
    name: str
    version: str
    needs_seams: bool
    reference: str
    license: str
    description: str = ""
    loader: str = ""            # "module:factory" (built-ins) or the entry point's value
    error: str = ""             # "reason: detail" when a plugin's info could not be read (see read_info)
    default_seams: str = ""     # seam provider on the full protocol when --seams is not given ("": xatlas)

    def as_dict(self) -> dict:
        return asdict(self)

    def failure(self) -> dict | None:
        """The failure every mesh gets when this info could not be read (a worker result), else None."""
        if not self.error:
            return None
        reason, _, detail = self.error.partition(": ")
        return {"ok": False, "reason": reason, "detail": f"the method's info could not be read: {detail}"[:500]}


@runtime_checkable
class Unwrapper(Protocol):
    info: MethodInfo

    def unwrap(self, mesh: Mesh, seams: np.ndarray | None = None) -> Mesh: ...


def _m(name, version, needs_seams, reference, license, description, loader, default_seams=""):
    return MethodInfo(name, version, needs_seams, reference, license, description, loader,
                      default_seams=default_seams)


def _registry(infos) -> dict[str, MethodInfo]:
    """Name -> info; a name registered twice is an error, not a silent overwrite."""
    return unique(infos, "method")


#: an evaluation entry ``seams:<provider>`` measures a seam provider's cut against the artist's seams
SEAMS_PREFIX = "seams:"

_BPY = "Blender 5.0 (bpy 5.0.1), charts checked and retried (1)"
BUILTIN: dict[str, MethodInfo] = _registry([
    _m("xatlas", "0.0.11", False, "github.com/jpcy/xatlas", "MIT",
       "xatlas charting + parameterization (its own packing)", "artuv_bench.methods.xatlas_method:XAtlas"),
    _m("uvatlas", "open3d-cpu 0.20.0 (UVAtlas)", False, "Microsoft UVAtlas (isochart, Zhou et al. 2004) via Open3D",
       "MIT", "compute_uvatlas: size 512, gutter 1 px, max stretch 1/6, one partition (not deterministic)",
       "artuv_bench.methods.uvatlas_method:UVAtlas"),
    _m("partuv", "partuv 0.1.2, geometric tree (1)", False,
       "Wang et al. 2025, PartUV charting (its C++ core) on a geometric part tree, not PartField's",
       "unstated (wheel metadata)",
       "PartUV's top-down charting + ABF (threshold 1.25) on a Ward face tree of centroids and normals "
       "(PartField's weights are not public here)", "artuv_bench.methods.partuv_method:PartUV"),
    _m("blender-smart", _BPY, False, "Blender Smart UV Project", "GPL-2.0-or-later",
       "Smart UV Project, angle limit 66 deg", "artuv_bench.methods.blender_methods:SmartProject"),
    _m("blender-angle", _BPY, True, "Blender Unwrap (Angle Based, ABF++)", "GPL-2.0-or-later",
       "ABF++ per chart", "artuv_bench.methods.blender_methods:AngleBased"),
    _m("blender-conformal", _BPY, True, "Blender Unwrap (Conformal, LSCM)", "GPL-2.0-or-later",
       "LSCM per chart", "artuv_bench.methods.blender_methods:Conformal"),
    _m("blender-minstretch", _BPY, True, "Blender Unwrap (Minimum Stretch, SLIM)", "GPL-2.0-or-later",
       "SLIM per chart, 10 iterations (ArtUV's initialisation)", "artuv_bench.methods.blender_methods:MinStretch"),
    _m("igl-lscm", "libigl 2.6.3", True, "Levy et al. 2002 (libigl)", "MPL-2.0",
       "LSCM per chart, two boundary vertices pinned", "artuv_bench.methods.igl_methods:LSCM"),
    _m("igl-slim", "libigl 2.6.3", True, "Rabinovich et al. 2017 (libigl)", "MPL-2.0",
       "SLIM (symmetric Dirichlet) per chart from a Tutte initialisation",
       "artuv_bench.methods.igl_methods:SLIM"),
    _m("meshlab-voronoi", "pymeshlab 2025.7.post1", False, "MeshLab Voronoi Atlas parametrization",
       "GPL-3.0", "pymeshlab generate_voronoi_atlas_parametrization",
       "artuv_bench.methods.meshlab_method:VoronoiAtlas"),
    _m("artist", "1", True, "the mesh's own artist UVs (the paper's Artist-manual row)", "per mesh",
       "returns the input UVs unchanged", "artuv_bench.methods.artist:Artist"),
    # the full ArtUV pipeline cuts with SeamGPT (the paper's Sec. 4.1) unless told otherwise
    _m("artuv", "small-5.1", True, "Chen et al. 2025, ArtUV (Sec. 4.2), reimplemented and trained here", "project",
       "Minimum Stretch (10 iterations) per chart, then the ArtUV network in its canonical frame, then a gate "
       "(no folds, no new self-overlap, no more distortion than the input); --weights PATH",
       "artuv_bench.models.artuv.method:ArtUV", default_seams="seamgpt"),
    _m("cmd", "1", False, "any external command exchanging OBJ files", "per tool",
       "--cmd 'tool {input} {output}'", "artuv_bench.methods.external:ExternalCommand"),
])



def _load(spec: str):
    return load_spec(spec, "a method factory")


def plugins() -> dict[str, object]:
    """Entry points of the ``artuv_bench.methods`` group (not loaded yet)."""
    from importlib.metadata import entry_points
    return {ep.name: ep for ep in entry_points(group=ENTRY_POINT_GROUP)}


def get_method(name: str, **options) -> Unwrapper:
    """Instantiate a method by name (built-in, plugin entry point, or ``module:factory``)."""
    if name in BUILTIN:
        method = _load(BUILTIN[name].loader)(**options)
    elif name in plugins():
        method = plugins()[name].load()(**options)
    elif ":" in name:
        method = _load(name)(**options)
    else:
        known = ", ".join(sorted(set(BUILTIN) | set(plugins())))
        raise ValueError(f"unknown method {name!r}; known: {known} (or 'module:factory')")
    if not isinstance(method, Unwrapper):
        raise TypeError(f"{name!r} does not provide info and unwrap(mesh, seams=None)")
    return method
