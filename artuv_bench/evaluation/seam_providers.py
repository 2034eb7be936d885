"""Seam providers: where a seam-needing method gets its charts on a benchmark without seams.

A provider is a small protocol of its own (:class:`SeamProvider`): an object with
``info: ProviderInfo`` (name, version, reference, ...) and
``seams(mesh) -> (s, 2) int64`` welded vertex pairs (see
:mod:`artuv_bench.geometry.charts`).  Built-ins are registered in :data:`PROVIDERS`
(name -> info with a ``"module:factory"`` loader) and imported only when used;
``get_provider`` also takes any ``"module:factory"``.

==============  ==========================================================  ========
name            charts                                                      repaired
==============  ==========================================================  ========
artist          the mesh's own UV islands                                   no
xatlas          xatlas's charts (the islands of its UVs)                    no
blender-smart   Smart UV Project's islands                                  no
vsa             Variational Shape Approximation regions (Cohen-Steiner,      yes
                Alliez, Desbrun 2004), :mod:`artuv_bench.geometry.segmentation`
seamgpt         SeamGPT (Li et al. 2025) as ArtUV reproduced it, decoded    yes
                by :mod:`artuv_bench.models.seamgpt.tokens`; needs the model
                module and a checkpoint, else ``MethodError``
==============  ==========================================================  ========

*Repaired* providers' seams go through :func:`artuv_bench.geometry.cutgraph.repair_cuts` in
:func:`provide`, so every chart is a disk.  The others are left as they come: the
artist's islands are the reference (annular islands included), and xatlas's and
Blender's are what those tools lay out (the same charts as their own UVs).
:func:`provide` is the entry point (the worker calls it); results record the
provider's name in ``seam_provider``.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Protocol, runtime_checkable

import numpy as np

from ..geometry.mesh import Mesh
from ..registry import unique


@dataclass(frozen=True)
class ProviderInfo:
    name: str
    version: str
    reference: str
    description: str = ""
    loader: str = ""            # "module:factory"
    repaired: bool = False      # provide() passes the seams through repair_cuts

    def as_dict(self) -> dict:
        return asdict(self)


@runtime_checkable
class SeamProvider(Protocol):
    info: ProviderInfo

    def seams(self, mesh: Mesh) -> np.ndarray: ...


class Artist:
    info: ProviderInfo

    def __init__(self) -> None:
        self.info = PROVIDERS["artist"]

    def seams(self, mesh: Mesh) -> np.ndarray:
        from ..errors import MethodError
        from ..geometry.charts import uv_seams

        if not mesh.has_uv:
            raise MethodError("no_artist_uv", "the artist seam provider needs a mesh with UVs")
        return uv_seams(mesh)


class FromMethod:
    """The islands of a full method's own UVs."""

    def __init__(self, method: str) -> None:
        self.method = method
        self.info = PROVIDERS[method]

    def seams(self, mesh: Mesh) -> np.ndarray:
        from ..methods import get_method
        from ..geometry.charts import uv_seams

        return uv_seams(get_method(self.method).unwrap(Mesh(mesh.V, mesh.F, name=mesh.name)))


def xatlas() -> FromMethod:
    return FromMethod("xatlas")


def blender_smart() -> FromMethod:
    return FromMethod("blender-smart")


class VSA:
    """Chart boundaries of Variational Shape Approximation (L2,1), see :mod:`artuv_bench.geometry.segmentation`."""

    def __init__(self, angle_limit: float = 66.0, max_charts: int = 2000) -> None:
        self.angle_limit, self.max_charts = float(angle_limit), int(max_charts)
        base = PROVIDERS["vsa"]
        self.info = ProviderInfo(base.name, f"{base.version}-a{self.angle_limit:g}", base.reference,
                                 base.description, base.loader, base.repaired)

    def seams(self, mesh: Mesh) -> np.ndarray:
        from ..geometry.segmentation import label_seams, vsa_labels

        labels = vsa_labels(mesh.V, mesh.F, angle_limit=self.angle_limit, max_charts=self.max_charts)
        return label_seams(mesh.V, mesh.F, labels)


_BPY = "Blender 5.0 (bpy 5.0.1)"
PROVIDERS: dict[str, ProviderInfo] = unique([
    ProviderInfo("artist", "1", "the mesh's own artist UVs", "edges where the faces disagree in UV",
                 "artuv_bench.evaluation.seam_providers:Artist"),
    ProviderInfo("xatlas", "0.0.11", "github.com/jpcy/xatlas", "islands of xatlas's own UVs",
                 "artuv_bench.evaluation.seam_providers:xatlas"),
    ProviderInfo("blender-smart", _BPY, "Blender Smart UV Project", "islands of Smart UV Project (66 deg)",
                 "artuv_bench.evaluation.seam_providers:blender_smart"),
    ProviderInfo("vsa", "1", "Cohen-Steiner, Alliez, Desbrun, Variational Shape Approximation, SIGGRAPH 2004",
                 "L2,1 VSA regions, normals within 66 deg of their proxy; boundaries repaired to disks",
                 "artuv_bench.evaluation.seam_providers:VSA", repaired=True),
    ProviderInfo("seamgpt", "?", "Li et al. 2025, SeamGPT (arXiv 2506.18824), as reproduced for ArtUV",
                 "autoregressive seam tokens decoded onto the mesh; needs a checkpoint",
                 "artuv_bench.models.seamgpt.provider:SeamGPTProvider", repaired=True),
], "seam provider")
DEFAULT_FULL = "xatlas"


def _load(spec: str):
    from ..registry import load_spec

    return load_spec(spec, "a seam provider factory")


def get_provider(name: str, **options) -> SeamProvider:
    """Instantiate a provider by name (built-in or ``module:factory``).

    A built-in whose module or checkpoint is missing (``seamgpt`` until it is trained) raises
    ``MethodError("provider_unavailable", ...)``, which the worker records as a failure reason.
    """
    from ..errors import MethodError

    if name in PROVIDERS:
        spec = PROVIDERS[name].loader
    elif ":" in name:
        spec = name
    else:
        raise ValueError(f"unknown seam provider {name!r}; choose from {sorted(PROVIDERS)} (or 'module:factory')")
    try:
        provider = _load(spec)(**options)
    except MethodError:
        raise
    except (ImportError, AttributeError, FileNotFoundError) as exc:
        detail = f"seam provider {name!r} ({spec}): {type(exc).__name__}: {exc}"
        raise MethodError("provider_unavailable", detail) from exc
    if not isinstance(provider, SeamProvider):
        raise TypeError(f"{name!r} does not provide info and seams(mesh)")
    return provider


def provider_info(name: str) -> ProviderInfo:
    return PROVIDERS[name] if name in PROVIDERS else get_provider(name).info


def provide(name: str, mesh: Mesh, **options) -> np.ndarray:
    """Seams ``(s, 2) int64`` of provider ``name`` on ``mesh``, repaired to disks where its info says so."""
    return seams_of(get_provider(name, **options), mesh)


def cache_key(provider: SeamProvider, mesh_sha256: str, options: dict | None = None) -> str:
    """What cached seams depend on: the mesh file, the provider's info (its version names its weights
    and decoding settings: ``seamgpt`` puts its checkpoint digest there) and its options."""
    import hashlib
    import json

    blob = json.dumps({"mesh": mesh_sha256, "info": provider.info.as_dict(), "options": options or {}},
                      sort_keys=True, default=str)
    return hashlib.sha256(blob.encode()).hexdigest()[:24]


def seams_of(provider: SeamProvider, mesh: Mesh) -> np.ndarray:
    """:func:`provide` for a provider already made."""
    seams = np.asarray(provider.seams(mesh), dtype=np.int64).reshape(-1, 2)
    if provider.info.repaired:
        from ..geometry.cutgraph import repair_cuts
        seams = repair_cuts(mesh.V, mesh.F, seams)
    return seams
