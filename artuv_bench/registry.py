"""The two things every registry of the package does: import a ``"module:attribute"`` spec, and
refuse a name registered twice (methods, seam providers, metrics)."""
from __future__ import annotations

import importlib


def load_spec(spec: str, what: str = "a factory"):
    """The object named by ``"module:attribute"`` (``module`` is imported; ``ValueError`` without a colon)."""
    module, sep, attr = str(spec).partition(":")
    if not sep or not module or not attr:
        raise ValueError(f"{spec!r} must name {what} as 'module:attribute'")
    return getattr(importlib.import_module(module), attr)


def unique(items, kind: str) -> dict:
    """``{item.name: item}``; a name seen twice is a ``ValueError`` (never a silent overwrite)."""
    out: dict = {}
    for item in items:
        if item.name in out:
            raise ValueError(f"{kind} {item.name!r} is registered twice")
        out[item.name] = item
    return out
