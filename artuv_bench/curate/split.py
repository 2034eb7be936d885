"""Stage 2: UV islands, each row carrying its own compact mesh.

Run by the runner, it cuts the primitives ingest parsed (:mod:`.parsed`) and parses only the
files it does not find there, or finds changed since ingest.
"""
from __future__ import annotations

import numpy as np
import pyarrow as pa

from ..geometry import triangle_areas_3d, signed_areas_2d
from ..geometry.islands import Island, split_islands, topology, topology_many
from ..io.loaders import load_object
from ..geometry.mesh import MeshError
from . import parsed
from .base import STATUS_FIELDS, Shard, Stage, StageResult, ok_rows, status

ISLAND_KEY_FIELDS = [
    ("island_id", pa.string()), ("object_id", pa.string()),
    ("primitive", pa.int32()), ("primitive_name", pa.string()), ("island", pa.int32()),
]
GEOMETRY_FIELDS = [
    ("vertices", pa.list_(pa.float64())),  # (n, 3) flattened row-major
    ("faces", pa.list_(pa.int32())),       # (m, 3) flattened
    ("uv", pa.list_(pa.float64())),        # (n, 2) flattened: the artist UV of each island vertex
]


def island_arrays(row: dict) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(V (n,3), F (m,3), UV (n,2))`` of a split row."""
    return (*island_mesh(row), np.asarray(row["uv"], dtype=np.float64).reshape(-1, 2))


def island_mesh(row: dict) -> tuple[np.ndarray, np.ndarray]:
    """``(V (n,3), F (m,3))`` of a split row (its ``vertices`` and ``faces``)."""
    return (np.asarray(row["vertices"], dtype=np.float64).reshape(-1, 3),
            np.asarray(row["faces"], dtype=np.int64).reshape(-1, 3))


def island_id(object_id: str, primitive: int, island: int) -> str:
    return f"{object_id}#p{primitive}i{island}" if island >= 0 else f"{object_id}#p{primitive}"


def island_row(object_id: str, primitive: int, primitive_name: str, k: int, isl: Island,
               topo: dict | None = None) -> dict:
    """The split table's row for one island (counts, areas, topology, compact mesh); ``topo``: its
    :func:`topology`, when computed for many islands at once (:func:`topology_many`)."""
    topo = topology(isl.F, len(isl.V)) if topo is None else topo
    su = signed_areas_2d(isl.UV, isl.F)
    return {
        "island_id": island_id(object_id, primitive, k), "object_id": object_id, "primitive": primitive,
        "primitive_name": primitive_name, "island": k,
        "n_vertices": len(isl.V), "n_faces": len(isl.F),
        "area_3d": float(triangle_areas_3d(isl.V, isl.F).sum()),
        "area_uv": float(np.abs(su).sum()), "signed_area_uv": float(su.sum()),
        "boundary_loops": topo["boundary_loops"], "euler": topo["euler"],
        "nonmanifold_edges": topo["nonmanifold_edges"],
        "vertices": isl.V.reshape(-1), "faces": isl.F.reshape(-1), "uv": isl.UV.reshape(-1),
        **status()}


class Split(Stage):
    name = "split"
    version = "1"
    inputs = ("ingest",)
    schema = pa.schema([
        *ISLAND_KEY_FIELDS,
        ("n_vertices", pa.int32()), ("n_faces", pa.int32()),
        ("area_3d", pa.float64()), ("area_uv", pa.float64()), ("signed_area_uv", pa.float64()),
        ("boundary_loops", pa.int32()), ("euler", pa.int32()), ("nonmanifold_edges", pa.int32()),
        *GEOMETRY_FIELDS, *STATUS_FIELDS,
    ])

    def process(self, inputs, cfg):
        return self._split(inputs, cfg, None)

    def process_shard(self, inputs, cfg, shard: Shard):
        return self._split(inputs, cfg, parsed.Reader.open(shard.out, shard.index))

    def shard_done(self, shard: Shard) -> None:
        parsed.discard(shard.out, shard.index)

    def _split(self, inputs, cfg, cache: parsed.Reader | None) -> StageResult:
        ci, cs = cfg["ingest"], cfg["split"]
        rows = []
        empty = dict(n_vertices=0, n_faces=0, area_3d=0.0, area_uv=0.0, signed_area_uv=0.0, boundary_loops=0,
                     euler=0, nonmanifold_edges=0, vertices=[], faces=[], uv=[])
        for obj in ok_rows(inputs["ingest"]).to_dict("records"):
            oid = obj["object_id"]
            prims = cache.get(oid, obj["path"], obj["sha256"]) if cache is not None else None
            try:
                if prims is None:
                    prims = load_object(obj["path"], obj["format"], max_faces=ci["max_faces"],
                                        max_file_bytes=ci["max_file_bytes"], weld_tolerance=ci["weld_tolerance"])
            except MeshError as exc:  # the file changed or vanished since ingest
                rows.append({"island_id": island_id(oid, -1, -1), "object_id": oid, "primitive": -1,
                             "primitive_name": "", "island": -1, **empty, **status(exc.reason, exc.detail, False)})
                continue
            for p, prim in enumerate(prims):
                if not prim.has_uv:
                    rows.append({"island_id": island_id(oid, p, -1), "object_id": oid, "primitive": p,
                                 "primitive_name": prim.name, "island": -1, **empty,
                                 **status("primitive_without_uv", "this primitive has no texture coordinates")})
                    continue
                islands = split_islands(prim, cs["weld_tolerance"], cs["uv_tolerance"])
                topos = topology_many([isl.F for isl in islands], [len(isl.V) for isl in islands])
                for k, (isl, topo) in enumerate(zip(islands, topos)):
                    rows.append(island_row(oid, p, prim.name, k, isl, topo))
        return StageResult(rows)
