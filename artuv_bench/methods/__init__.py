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

from ..mesh import Mesh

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

    def as_dict(self) -> dict:
        return asdict(self)


@runtime_checkable
class Unwrapper(Protocol):
    info: MethodInfo

    def unwrap(self, mesh: Mesh, seams: np.ndarray | None = None) -> Mesh: ...


class MethodError(RuntimeError):
    """A method could not produce UVs for this mesh; ``reason`` is a stable code."""

    def __init__(self, reason: str, detail: str = "") -> None:
        super().__init__(f"{reason}: {detail}" if detail else reason)
        self.reason, self.detail = reason, detail


def _m(name, version, needs_seams, reference, license, description, loader):
    return MethodInfo(name, version, needs_seams, reference, license, description, loader)


_BPY = "Blender 5.0 (bpy 5.0.1)"
BUILTIN: dict[str, MethodInfo] = {m.name: m for m in [
    _m("xatlas", "0.0.11", False, "github.com/jpcy/xatlas", "MIT",
       "xatlas charting + parameterization (its own packing)", "artuv_bench.methods.xatlas_method:XAtlas"),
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
    _m("cmd", "1", False, "any external command exchanging OBJ files", "per tool",
       "--cmd 'tool {input} {output}'", "artuv_bench.methods.external:ExternalCommand"),
]}


def _load(spec: str):
    module, _, attr = spec.partition(":")
    return getattr(importlib.import_module(module), attr)


def plugins() -> dict[str, object]:
    """Entry points of the ``artuv_bench.methods`` group (not loaded yet)."""
    from importlib.metadata import entry_points
    return {ep.name: ep for ep in entry_points(group=ENTRY_POINT_GROUP)}


def method_infos() -> list[MethodInfo]:
    """Every known method; plugins are loaded to read their metadata."""
    infos = list(BUILTIN.values())
    for name, ep in sorted(plugins().items()):
        if name not in BUILTIN:
            try:
                infos.append(ep.load()().info)
            except Exception as exc:  # a broken plugin is listed, not fatal
                infos.append(MethodInfo(name, "?", False, f"plugin failed to load: {exc}", "?", loader=ep.value))
    return infos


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
