"""SeamGPT's model configs and weights: the ``small`` and ``paper`` configs, and a :class:`.model.SeamGPT`
from a checkpoint written by :mod:`.train` (``model.pt`` or ``last.pt``, format :data:`FORMAT`; loaded with
``weights_only=True`` by :func:`artuv_bench.models.checkpoint.load_checkpoint`)."""
from __future__ import annotations

import dataclasses
import json

from ..checkpoint import CheckpointError, load_checkpoint
from .model import SeamGPT, SeamGPTConfig

FORMAT = "artuv-bench/seamgpt-model"


def model_config(name: str, overrides: dict | None = None) -> SeamGPTConfig:
    if name not in ("small", "paper"):
        raise ValueError(f"unknown SeamGPT config {name!r}; choose 'small' or 'paper'")
    base = SeamGPTConfig.small() if name == "small" else SeamGPTConfig.paper()
    return dataclasses.replace(base, **(overrides or {})) if overrides else base


def _tuples(x):
    return tuple(_tuples(v) for v in x) if isinstance(x, (list, tuple)) else x


def config_from_dict(d: dict) -> SeamGPTConfig:
    """A :class:`SeamGPTConfig` from :meth:`SeamGPTConfig.to_dict` (lists read back as tuples)."""
    names = {f.name for f in dataclasses.fields(SeamGPTConfig)}
    unknown = set(d) - names
    if unknown:
        raise ValueError(f"unknown SeamGPT config fields {sorted(unknown)}")
    return SeamGPTConfig(**{k: _tuples(v) for k, v in d.items()})


def plain(d: dict) -> dict:
    """``d`` as JSON reads it back (tuples as lists): how a checkpoint's config is compared."""
    return json.loads(json.dumps(d))


def model_from_checkpoint(path, map_location="cpu") -> tuple[SeamGPT, dict]:
    """A :class:`SeamGPT` with the weights of ``path`` (``model.pt`` or ``last.pt``), in eval mode.

    Any problem (missing, corrupt or unsafe file, another format, weights that do not fit the
    config) is a :class:`~artuv_bench.models.checkpoint.CheckpointError`.
    """
    state = load_checkpoint(path, map_location=map_location)
    if state.get("format") != FORMAT or "model" not in state or "config" not in state:
        raise CheckpointError(f"{path} is not a SeamGPT checkpoint (format {state.get('format')!r}); "
                              "pass a model.pt or last.pt written by `artuv-bench train seamgpt`")
    try:
        cfg = config_from_dict(dict(state["config"]))
    except (TypeError, ValueError) as exc:
        raise CheckpointError(f"{path}: its SeamGPT config is not valid ({exc})") from None
    net = SeamGPT(cfg)
    try:
        net.load_state_dict(state["model"])
    except (RuntimeError, KeyError, TypeError) as exc:
        raise CheckpointError(f"{path}: weights do not fit its SeamGPT config "
                              f"({str(exc).splitlines()[0] if str(exc) else type(exc).__name__})") from None
    net.eval()
    return net, state
