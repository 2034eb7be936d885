"""The errors a method, a seam provider or an unwrap backend raises for one mesh or chart: a stable
reason code and a detail.

Kept apart from :mod:`artuv_bench.methods` so that the seam providers, the worker and the models
can raise it without importing the method registry.
"""
from __future__ import annotations


class MethodError(RuntimeError):
    """A method could not produce UVs for this mesh; ``reason`` is a stable code."""

    def __init__(self, reason: str, detail: str = "") -> None:
        super().__init__(f"{reason}: {detail}" if detail else reason)
        self.reason, self.detail = reason, detail


class UnwrapError(RuntimeError):
    """A curation unwrap backend could not flatten one chart; ``reason`` is a stable code."""

    def __init__(self, reason: str, detail: str = "") -> None:
        super().__init__(f"{reason}: {detail}" if detail else reason)
        self.reason, self.detail = reason, detail
