"""Training data for the ArtUV network: curated islands -> torch-geometric graphs.

The curated folder is the output of ``artuv-bench curate``: its ``dataset/`` table
holds the kept ("manually adjusted") islands with the artist UV and the Minimum
Stretch UV; ``ingest/`` maps objects to their file's sha256.  Every object of the
artuv benchmark's test split is excluded (by sha256), and :func:`load_islands`
asserts that none is left.  Train and validation are split by object (a salted
hash of the sha256), so islands of one object never straddle the split.
"""
from __future__ import annotations

import hashlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .features import aligned_target, island_features


@dataclass
class Island:
    island_id: str
    object_sha256: str
    V: np.ndarray
    F: np.ndarray
    uv_artist: np.ndarray
    uv_init: np.ndarray


#: identity samples: Minimum Stretch already this close to the artist UV (the curation's score)
IDENTITY_MIN_SSIM = 0.95


class TestObjectLeak(AssertionError):
    pass


def _read(folder: Path, columns=None):
    import pyarrow.dataset as ds

    if not folder.is_dir():
        raise FileNotFoundError(f"{folder} not found: is this a curated folder (artuv-bench curate --out ...)?")
    return ds.dataset(str(folder), format="parquet").to_table(columns=columns).to_pandas()


def load_islands(curated: str | Path, exclude_sha256: set[str] | None = None, pool: str = "dataset",
                 init_from: str | Path | None = None) -> list[Island]:
    """Islands of a curated folder, test objects removed; sorted by island id (deterministic).

    ``pool``: ``dataset`` (the kept islands, the paper's recipe), ``scored`` (every
    island that was unwrapped and scored, whatever its SSIM: more data, mostly islands
    the artist did not adjust) or ``dataset+identity[:R]``: the kept islands plus ``R``
    (default 1) times as many *identity samples*, islands whose Minimum Stretch already
    scores at least ``IDENTITY_MIN_SSIM`` against the artist UV (the target is the artist
    UV, which equals its input up to the score's tolerance), chosen by the sha256 of their id,
    so the network also learns to leave a good layout alone.

    ``init_from``: another curated folder of the same source whose ``unwrap/`` table gives
    the network's input ``Q_i`` instead of this folder's (for example the same islands
    unwrapped with Blender's 10 iterations, the setting ``--method artuv`` starts from, while
    the selection comes from a converged curation).  Islands without an ``ok`` unwrap there
    are left out.
    """
    from ...evaluation.benchmarks import all_test_objects

    curated = Path(curated)
    test = all_test_objects() if exclude_sha256 is None else set(exclude_sha256)
    ingest = _read(curated / "ingest", ["object_id", "sha256"])
    sha = dict(zip(ingest["object_id"], ingest["sha256"]))
    if pool == "dataset":
        t = _read(curated / "dataset")
        rows = [(r.island_id, r.object_id, r.vertices, r.faces, r.uv, r.uv_minstretch) for r in t.itertuples()]
    elif pool == "scored" or pool.startswith("dataset+identity"):
        score = _read(curated / "score", ["island_id", "status", "ssim"])
        ok = set(score.loc[score["status"] == "ok", "island_id"])
        if pool != "scored":
            head, _, ratio = pool.partition(":")
            if head != "dataset+identity":
                raise ValueError(f"unknown pool {pool!r}")
            kept = _read(curated / "dataset", ["island_id"])["island_id"]
            good = score[(score["status"] == "ok") & (score["ssim"] >= IDENTITY_MIN_SSIM)
                         & ~score["island_id"].isin(set(kept))]["island_id"]
            n = int(round(float(ratio or 1.0) * len(kept)))
            ok = set(kept) | set(sorted(good, key=lambda i: hashlib.sha256(i.encode()).hexdigest())[:n])
        geo = _read(curated / "split", ["island_id", "object_id", "vertices", "faces", "uv"]).set_index("island_id")
        unw = _read(curated / "unwrap", ["island_id", "uv_unwrap"]).set_index("island_id")
        rows = [(i, geo.at[i, "object_id"], geo.at[i, "vertices"], geo.at[i, "faces"], geo.at[i, "uv"],
                 unw.at[i, "uv_unwrap"]) for i in sorted(ok)]
    else:
        raise ValueError(f"unknown pool {pool!r}; choose 'dataset', 'scored' or 'dataset+identity[:R]'")
    if init_from is not None:
        other = _read(Path(init_from) / "unwrap", ["island_id", "status", "uv_unwrap"])
        other = other[other["status"] == "ok"].set_index("island_id")["uv_unwrap"]
        rows = [(i, o, v, f, uv, other[i]) for i, o, v, f, uv, _ in rows if i in other.index]
    out = []
    for iid, oid, v, f, uv, q in rows:
        s = sha.get(oid, "")
        if s in test:
            continue
        out.append(Island(iid, s, np.asarray(v, float).reshape(-1, 3), np.asarray(f, np.int64).reshape(-1, 3),
                          np.asarray(uv, float).reshape(-1, 2), np.asarray(q, float).reshape(-1, 2)))
    leaked = {i.object_sha256 for i in out} & test
    if leaked:  # never train on the benchmark's test objects
        raise TestObjectLeak(f"{len(leaked)} artuv test objects in the training islands")
    return sorted(out, key=lambda i: i.island_id)


def split_train_val(islands: list[Island], val_fraction: float = 0.1, salt: str = "artuv-val-v1"):
    def is_val(i: Island) -> bool:
        h = int(hashlib.sha256((salt + i.object_sha256).encode()).hexdigest()[:8], 16)
        return h / 0xFFFFFFFF < val_fraction
    train = [i for i in islands if not is_val(i)]
    val = [i for i in islands if is_val(i)]
    return train, val


def to_graph(V, F, uv_init, uv_artist=None, frame: str = "input"):
    """A ``torch_geometric.data.Data`` of one island (``y`` only when the artist UV is given)."""
    import torch
    from torch_geometric.data import Data

    f = island_features(V, F, uv_init, frame)
    t = torch.from_numpy
    d = Data(uv0=t(f.uv0), pos=t(f.pos), normal=t(f.normal), curv=t(f.curv), deg=t(f.deg),
             edge_index=t(f.edge_index), face=t(np.ascontiguousarray(f.faces.T)),
             face_minv=t(f.face_minv), face_area=t(f.face_area),
             n_faces=torch.tensor([len(F)]), num_nodes=len(V))
    if uv_artist is not None:
        y = aligned_target(uv_init, uv_artist, F, frame)
        d.y = t(y.astype(np.float32))
    return d, f


def collate(graphs):
    import torch
    from torch_geometric.data import Batch

    b = Batch.from_data_list(graphs)
    b.face_ptr = torch.cat([torch.zeros(1, dtype=torch.long), torch.cumsum(b.n_faces, 0)])
    return b


def rotate(graph, angle: float):
    """A copy of ``graph`` with its UV input and target rotated by ``angle`` (augmentation)."""
    import math

    import torch

    c, s = math.cos(angle), math.sin(angle)
    R = torch.tensor([[c, -s], [s, c]], dtype=graph.uv0.dtype)
    g = graph.clone()
    g.uv0 = graph.uv0 @ R.T
    if getattr(graph, "y", None) is not None:
        g.y = graph.y @ R.T
    return g
