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


#: optional dependencies and the extra (``pip install 'artuv-bench[EXTRA]'``) that installs each
EXTRAS = {"bpy": "blender", "torch": "models", "torch_geometric": "models", "pymeshlab": "meshlab",
          "dask": "scale", "distributed": "scale", "ray": "scale"}


class MissingExtra(ImportError):
    """An optional dependency is not installed; ``reason`` is ``missing_extra`` and the message names
    the extra that installs it."""

    reason = "missing_extra"

    def __init__(self, module: str, what: str) -> None:
        self.module, self.extra = module, EXTRAS[module]
        self.detail = (f"{what} needs {module!r}, which is not installed: "
                       f"pip install 'artuv-bench[{self.extra}]' (or make venv, which installs every extra)")
        super().__init__(self.detail, name=module)


def require(module: str, what: str):
    """Import the optional dependency ``module`` for ``what``, or raise :class:`MissingExtra`.

    Only a missing ``module`` itself is reported so: an import error from inside an installed
    package (a broken install, a symbol clash) propagates as it came.
    """
    import importlib

    try:
        return importlib.import_module(module)
    except ModuleNotFoundError as exc:
        if exc.name != module.split(".")[0]:
            raise
        raise MissingExtra(module.split(".")[0], what) from None
