"""What methods there are and their metadata, read without running a plugin's code here.

Above :mod:`artuv_bench.methods` (the registry and the loaders) and :mod:`artuv_bench.evaluation.worker` (the
contained process a plugin's info is read in), so the flow stays one way: ``catalog`` imports both,
neither imports ``catalog``.  Seam-provider entries (``seams:<provider>``) get their info from
:mod:`artuv_bench.evaluation.seam_providers` here too.
"""
from __future__ import annotations

import os

from ..errors import MethodError
from ..methods import BUILTIN, SEAMS_PREFIX, MethodInfo, plugins


def read_info(name: str, options: dict | None = None, *, timeout: float = 60.0,
              memory_mb: int = 16000) -> MethodInfo:
    """A method's metadata without running its code here.

    Built-ins come from :data:`BUILTIN`.  A plugin (entry point or ``module:factory``) is imported and
    instantiated only in a contained worker (``python -m artuv_bench.evaluation.worker --info``: memory limit,
    timeout, writes confined to its temp folder).  Raises :class:`MethodError` with the worker's
    reason (``sandbox_write_refused``, ``crashed``, ``timeout``, ``exception``, ``bad_info``...) when the
    info cannot be read, and ``ValueError`` for an unknown name.
    """
    if name in BUILTIN:
        return BUILTIN[name]
    if name.startswith(SEAMS_PREFIX):
        return seams_entry_info(name, options)
    eps = plugins()
    if name not in eps and ":" not in name:
        known = ", ".join(sorted(set(BUILTIN) | set(eps)))
        raise ValueError(f"unknown method {name!r}; known: {known} (or 'module:factory')")
    import tempfile
    from pathlib import Path

    from .worker import run_worker

    with tempfile.TemporaryDirectory(prefix="artuv-info-") as tmp:
        task = {"method": name, "options": options or {}, "memory_mb": memory_mb, "out": str(Path(tmp) / "info.npz"),
                "import_path": os.getcwd()}
        res = run_worker(task, timeout, info=True)
    if not res.get("ok"):
        raise MethodError(res.get("reason") or "crashed", res.get("detail", ""))
    fields = dict(res["info"])
    fields["loader"] = fields.get("loader") or (eps[name].value if name in eps else name)
    return MethodInfo(**fields)


def seams_entry_info(name: str, options: dict | None = None) -> MethodInfo:
    """The info of the entry ``seams:<provider>`` (a built-in provider): its version is the provider
    instance's (for ``seamgpt``, the checkpoint digest and the decoding settings)."""
    from .seam_providers import PROVIDERS, get_provider

    provider = name[len(SEAMS_PREFIX):]
    if provider not in PROVIDERS or provider == "artist":
        raise ValueError(f"{name!r}: seams:<provider> takes a built-in provider other than the artist's: "
                         f"{sorted(set(PROVIDERS) - {'artist'})}")
    try:
        version = get_provider(provider, **(options or {})).info.version
    except MethodError as exc:
        return MethodInfo(name, "unavailable", False, PROVIDERS[provider].reference, "",
                          "seam provider evaluated against the artist's seams", loader=name,
                          error=f"{exc.reason}: {exc.detail}")
    return MethodInfo(name, version, False, PROVIDERS[provider].reference, "",
                      "seam provider evaluated against the artist's seams", loader=name)


def unreadable_info(name: str, exc: MethodError, loader: str = "") -> MethodInfo:
    """The stand-in for a plugin whose info could not be read: every mesh becomes a failure row."""
    return MethodInfo(name, "unreadable", False, f"plugin failed to load: {exc.reason}: {exc.detail}"[:300], "?",
                      loader=loader or name, error=f"{exc.reason}: {exc.detail}")


def method_infos(timeout: float = 60.0) -> list[MethodInfo]:
    """Every known method; a plugin's metadata is read in a contained worker (:func:`read_info`), never
    by importing it here, and a broken plugin is listed with its failure instead of stopping the list."""
    infos = list(BUILTIN.values())
    for name, ep in sorted(plugins().items()):
        if name not in BUILTIN:
            try:
                infos.append(read_info(name, timeout=timeout))
            except MethodError as exc:
                infos.append(unreadable_info(name, exc, ep.value))
    return infos
