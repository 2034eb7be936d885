"""Curation stages from outside the package: ``[stages] extra`` in the pipeline config.

Each entry of ``extra`` is a ``"module:Class"`` (imported from the folder the curation was started
in, or from the installed packages) or the name of an entry point of the group ``artuv_bench.stages``.
A plugin stage is a :class:`~.base.Stage`: ``name``, ``version``, ``inputs`` (earlier stages, built-in
or plugin, or ``sources``), ``schema`` (with ``object_id``, its ``key`` column and the status
columns), and ``process``; optionally ``config`` (built-in config sections it reads) and
``defaults`` (its own section, ``[stages.<name>]``, whose keys and types the config is checked
against).  Plugin stages run after every built-in stage, in the order their inputs need, so they
only add tables: the built-in tables, the dataset among them, are the same with or without them.

Everything is checked before any work: an unknown input, a name a built-in or another plugin has,
inputs that form a cycle, a stage with no schema or without the status columns are refused.
"""
from __future__ import annotations

import functools
import re
import sys

import pyarrow as pa

from ..config import _merge
from ..registry import load_spec
from .base import STATUS_FIELDS, Stage

ENTRY_POINT_GROUP = "artuv_bench.stages"
#: tables that are not stages' own but that a stage's name must not shadow
RESERVED = ("sources", "dataset")
NAME = re.compile(r"^[a-z][a-z0-9_-]*$")


class StageError(RuntimeError):
    """A plugin stage that is refused, or that raised on a shard (the message says which and where)."""


def specs(cfg: dict) -> list[str]:
    return list(cfg.get("stages", {}).get("extra", []))


def _entry_points() -> dict:
    from importlib.metadata import entry_points
    return {ep.name: ep for ep in entry_points(group=ENTRY_POINT_GROUP)}


@functools.lru_cache(maxsize=None)
def _load(spec: str, import_path: str | None) -> Stage:
    if import_path and import_path not in sys.path:
        sys.path.insert(0, import_path)
    try:
        if ":" in spec:
            obj = load_spec(spec, "a stage class")
        else:
            found = _entry_points()
            if spec not in found:
                known = ", ".join(sorted(found)) or "none installed"
                raise StageError(f"stage {spec!r} is neither 'module:Class' nor an entry point of the group "
                                 f"{ENTRY_POINT_GROUP} ({known})")
            obj = found[spec].load()
        return obj() if isinstance(obj, type) else obj
    except StageError:
        raise
    except Exception as exc:
        raise StageError(f"stage {spec!r} could not be loaded: {type(exc).__name__}: {exc}") from exc


def origin(stage) -> str:
    """The stage's class as ``module:Qualname`` (part of its fingerprint)."""
    return f"{type(stage).__module__}:{type(stage).__qualname__}"


def _check(spec: str, stage, cfg: dict) -> None:
    name = getattr(stage, "name", "")
    if not isinstance(name, str) or not NAME.match(name):
        raise StageError(f"stage {spec!r} needs a name of lower-case letters, digits, '_' or '-' "
                         f"(it is used as its folder), not {name!r}")
    if not callable(getattr(stage, "process", None)):
        raise StageError(f"stage {name!r} ({spec}) has no process(inputs, cfg) -> StageResult")
    if not isinstance(getattr(stage, "version", None), str):
        raise StageError(f"stage {name!r} ({spec}) needs a version string (bump it when its outputs change)")
    schema = getattr(stage, "schema", None)
    if not isinstance(schema, pa.Schema):
        raise StageError(f"stage {name!r} ({spec}) declares no schema: set schema = pa.schema([...]) with "
                         "object_id, its key column and the status columns (artuv_bench.curate.base.STATUS_FIELDS)")
    key = getattr(stage, "key", "island_id")
    missing = [f for f in ("object_id", key, *(f.name for f in STATUS_FIELDS)) if f not in schema.names]
    if missing:
        raise StageError(f"stage {name!r} ({spec}): its schema lacks {', '.join(missing)} (every stage's rows "
                         "carry object_id, their key and status/reason/error: add *STATUS_FIELDS)")
    inputs = getattr(stage, "inputs", None)
    if not isinstance(inputs, tuple) or not all(isinstance(i, str) for i in inputs):
        raise StageError(f"stage {name!r} ({spec}): inputs must be a tuple of stage names")
    sections = getattr(stage, "config", ())
    if not isinstance(sections, tuple) or not all(isinstance(c, str) for c in sections):
        raise StageError(f"stage {name!r} ({spec}): config must be a tuple of config section names")
    for section in sections:
        if section not in cfg or section == "stages":
            raise StageError(f"stage {name!r} ({spec}) reads config section {section!r}, which the pipeline "
                             f"config does not have (its own options go in defaults, set under [stages.{name}])")
    if not isinstance(getattr(stage, "defaults", {}), dict):
        raise StageError(f"stage {name!r} ({spec}): defaults must be a dict (its [stages.{name}] options)")


def _order(extras: list, known: set[str]) -> list:
    """The plugin stages in an order where every input comes first (ties: as listed)."""
    placed, out, pending = set(known), [], list(extras)
    names = {s.name for s in extras}
    for s in extras:
        unknown = [i for i in s.inputs if i not in placed and i not in names]
        if unknown:
            raise StageError(f"stage {s.name!r} has input {unknown[0]!r}, which is no stage; known: "
                             f"{', '.join(sorted(placed | names))}")
    while pending:
        ready = [s for s in pending if all(i in placed for i in s.inputs)]
        if not ready:
            cycle = ", ".join(f"{s.name} <- {'/'.join(i for i in s.inputs if i not in placed)}" for s in pending)
            raise StageError(f"plugin stages whose inputs form a cycle cannot be ordered: {cycle}")
        s = ready[0]
        out.append(s)
        placed.add(s.name)
        pending.remove(s)
    return out


def pipeline(cfg: dict, builtins: tuple, import_path: str | None = None) -> tuple:
    """``builtins`` and then the config's plugin stages, loaded, checked and ordered."""
    listed = specs(cfg)
    extras = [_load(spec, import_path) for spec in listed]
    names = {s.name for s in builtins} | set(RESERVED)
    seen: dict[str, str] = {}
    for spec, stage in zip(listed, extras):
        _check(spec, stage, cfg)
        if stage.name in names:
            raise StageError(f"stage {spec!r} is named {stage.name!r}, a built-in stage's or table's name "
                             f"({', '.join(sorted(names))}): choose another")
        if stage.name in seen:
            raise StageError(f"stages {seen[stage.name]!r} and {spec!r} are both named {stage.name!r}")
        seen[stage.name] = spec
    for section in cfg.get("stages", {}):
        if section != "extra" and section not in seen:
            raise StageError(f"config [stages.{section}] names no stage in [stages] extra "
                             f"({', '.join(seen) or 'none'})")
    ordered = _order(extras, {"sources", *(s.name for s in builtins)})
    for stage in ordered:
        own_config(stage, cfg)
    return (*builtins, *ordered)


def own_config(stage, cfg: dict) -> dict:
    """The stage's ``[stages.<name>]`` options over its ``defaults`` (unknown keys, wrong types refused)."""
    try:
        return _merge(getattr(stage, "defaults", {}), cfg.get("stages", {}).get(stage.name, {}),
                      f"stages.{stage.name}.")
    except ValueError as exc:
        raise StageError(str(exc)) from None


def config_parts(stage, cfg: dict) -> list:
    """What of the config enters a plugin stage's fingerprint: the sections it reads and its own options."""
    return [origin(stage), [cfg[k] for k in getattr(stage, "config", ())], own_config(stage, cfg)]


def stage_cfg(stage, cfg: dict) -> dict:
    """The config a plugin stage's ``process`` receives: the run's, with its own section filled in."""
    stages = {**cfg.get("stages", {}), stage.name: own_config(stage, cfg)}
    return {**cfg, "stages": stages}
