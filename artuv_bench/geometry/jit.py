"""Optional compiled kernels (numba): the switch, the decorator and the lazy loader.

A kernel is only a faster path to the same values as the numpy code beside it (each is tested
bit for bit against it).  ``ARTUV_BENCH_NUMBA=0`` switches every kernel off; without numba, or
where it cannot compile, the numpy code runs.
"""
from __future__ import annotations

import importlib
import os

#: ``ARTUV_BENCH_NUMBA=0`` (or false, no, off): numpy everywhere instead of the compiled kernels
ENV = "ARTUV_BENCH_NUMBA"
_loaded: dict = {}


def enabled() -> bool:
    return os.environ.get(ENV, "1").strip().lower() not in ("0", "false", "no", "off")


def jit(fn=None, **options):
    """``numba.njit(**options)`` (no fast-math: no reassociation, no fused multiply-add) with the compiled
    code cached on disk, or without the cache where none can be written."""
    if fn is None:
        return lambda f: jit(f, **options)
    from numba import njit
    try:
        return njit(cache=True, **options)(fn)
    except RuntimeError:  # numba: "cannot cache function ...: no locator available" (read-only install)
        return njit(**options)(fn)


def kernel(module: str, name: str):
    """``module.name`` (a module of kernels, imported on first use), or ``None`` when kernels are
    switched off or numba is missing or fails to set itself up."""
    if not enabled():
        return None
    if module not in _loaded:
        try:
            _loaded[module] = importlib.import_module(module)
        except Exception:  # ImportError, or numba failing at import or compile time: the numpy path
            _loaded[module] = None
    return getattr(_loaded[module], name, None) if _loaded[module] is not None else None
