"""SeamGPT's training data: the artist seams of curated objects, augmented and tokenised.

Data
    The artist seams of the curated objects: every ``ingest/`` row with status ``ok`` is loaded
    (:func:`artuv_bench.evaluation.benchmarks.load_mesh`), welded (:func:`artuv_bench.io.loaders.weld`) and its
    seams are the boundaries of its UV islands on the welded mesh
    (:func:`artuv_bench.geometry.charts.uv_seams`).  Objects without UVs on every primitive, or
    whose file cannot be found or read, are skipped and counted in ``run.json``.  Every object of
    the test split of every benchmark (:func:`artuv_bench.evaluation.benchmarks.all_test_objects`, by
    sha256) is excluded, and :func:`load_objects` asserts that none is left
    (:class:`TestObjectLeak`).  Train and validation are split by object (a salted hash of the
    sha256).  The welded meshes and seams are loaded once per run and kept in memory.

Augmentation (a function of ``(seed, step, slot)`` only), on the welded mesh normalised into the
unit cube (:func:`.tokens.normalize`, longest side 1):

1. a rotation about the up axis (glTF ``+y``) by a uniform angle in ``[0, 2 pi)`` -- chosen over
   full SO(3) because the base meshes are upright and the token order starts with ``y``, so
   "up" carries meaning that a full rotation would throw away;
2. a scaling by an independent factor in ``[0.95, 1.05]`` per axis (anisotropic: a uniform
   scaling would be undone by the normalisation in :func:`tokens.tokenize`);
3. a jitter: every welded vertex moves by an independent uniform offset in ``[-0.01, 0.01]`` per
   coordinate, relative to the normalised cube (10 quantisation cells; connectivity and seams
   are unchanged).

The augmented mesh is normalised again and tokenised (:func:`.tokens.tokenize`: the order of the
segments depends on the augmented coordinates), and the condition is sampled on it
(:func:`model.sample_condition` with the config's point counts, from the same generator).
Validation uses the un-augmented meshes and a fixed condition per object.

Long sequences
    A sequence longer than the config's ``max_len`` is *truncated*: it keeps ``SOS`` and the first
    whole segments that fit, and no ``EOS`` (so the model is never taught to stop where the
    truncation happens).  Truncation rather than skipping keeps the largest objects, whose
    beginnings are as good training data as any.  ``run.json`` counts the truncated objects
    (un-augmented) and ``log.csv`` the truncated sequences of every batch.

Every function here is of its arguments only (the augmentation of a training example is a function of
the generator it is given), so :mod:`.train` decides the seeds and this module the data.
"""
from __future__ import annotations

import hashlib
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .model import SeamGPTConfig, sample_condition

VAL_SALT = "seamgpt-val-v1"


class TestObjectLeak(AssertionError):
    """An artuv benchmark test object reached the training data."""

    __test__ = False  # not a pytest test class


@dataclass
class SeamObject:
    object_id: str
    sha256: str
    W: np.ndarray       # (n, 3) welded vertices, normalised into the unit cube
    F: np.ndarray       # (m, 3) welded face ids
    seams: np.ndarray   # (s, 2) welded vertex pairs (the artist's island boundaries)
    n_tokens: int       # length of the un-augmented, un-truncated sequence


def _resolve(path: str, curated: Path) -> Path | None:
    p = Path(path)
    for c in ([p] if p.is_absolute() else [p, curated / p, curated.parent / p]):
        if c.is_file():
            return c
    return None


def load_objects(curated: str | Path, exclude_sha256: set[str] | None = None) -> tuple[list[SeamObject], dict]:
    """Objects of a curated folder with their artist seams, test objects removed; sorted by sha256.

    Returns ``(objects, stats)``, ``stats`` counting the rows read, excluded and skipped (by reason).
    """
    import pyarrow.dataset as ds

    from ...evaluation import benchmarks
    from ...geometry import weld
    from ...geometry.charts import uv_seams
    from .tokens import normalize, tokenize

    curated = Path(curated)
    folder = curated / "ingest"
    if not folder.is_dir():
        raise FileNotFoundError(f"{folder} not found: is this a curated folder (artuv-bench curate --out ...)?")
    table = ds.dataset(str(folder), format="parquet").to_table(
        columns=["object_id", "path", "sha256", "status"]).to_pandas()
    test = benchmarks.all_test_objects() if exclude_sha256 is None else set(exclude_sha256)
    stats = {"ingest_rows": len(table), "ingest_ok": 0, "excluded_test_objects": 0, "skipped": {}}
    out: list[SeamObject] = []
    seen: set[str] = set()

    def skip(reason: str) -> None:
        stats["skipped"][reason] = stats["skipped"].get(reason, 0) + 1

    for r in table.sort_values("object_id").itertuples():
        if r.status != "ok":
            continue
        stats["ingest_ok"] += 1
        sha = str(r.sha256 or "")
        if sha in test:
            stats["excluded_test_objects"] += 1
            continue
        if not sha or sha in seen:
            skip("duplicate_or_no_sha256")
            continue
        path = _resolve(str(r.path or ""), curated)
        if path is None:
            skip("file_not_found")
            continue
        try:
            mesh = benchmarks.load_mesh(path)
        except Exception:  # a file that loaded at ingest but not now: skip it, count it
            skip("load_error")
            continue
        if not mesh.has_uv or len(mesh.F) == 0:
            skip("no_uv")
            continue
        seams = uv_seams(mesh)
        index, W = weld(mesh.V)
        F = index[mesh.F]
        seen.add(sha)
        out.append(SeamObject(str(r.object_id), sha, normalize(W)[0], F, seams, len(tokenize(W, seams))))
    leaked = {o.sha256 for o in out} & test
    if leaked:  # never train on the benchmark's test objects
        raise TestObjectLeak(f"{len(leaked)} artuv test objects in the SeamGPT training data")
    return sorted(out, key=lambda o: o.sha256), stats


def split_train_val(objects: list[SeamObject], val_fraction: float = 0.1, salt: str = VAL_SALT):
    def is_val(o: SeamObject) -> bool:
        h = int(hashlib.sha256((salt + o.sha256).encode()).hexdigest()[:8], 16)
        return h / 0xFFFFFFFF < val_fraction
    return [o for o in objects if not is_val(o)], [o for o in objects if is_val(o)]


def rotation_matrix(kind: str, rng: np.random.Generator) -> np.ndarray:
    if kind == "none":
        return np.eye(3)
    if kind == "up":  # about +y
        a = rng.uniform(0.0, 2 * np.pi)
        c, s = math.cos(a), math.sin(a)
        return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])
    if kind == "so3":  # uniform: QR of a Gaussian matrix, signs fixed, det +1
        q, r = np.linalg.qr(rng.standard_normal((3, 3)))
        q = q * np.sign(np.diag(r))
        if np.linalg.det(q) < 0:
            q[:, 0] = -q[:, 0]
        return q
    raise ValueError(f"unknown rotation {kind!r}; choose 'up', 'so3' or 'none'")


def augment(obj: SeamObject, rng: np.random.Generator, cfg) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(W, F, seams)`` of the augmented object, welded again (ids remapped), normalised; ``cfg`` gives
    ``rotation``, ``scale`` and ``jitter`` (a :class:`.train.TrainConfig`)."""
    from ...geometry import weld
    from .tokens import normalize

    R = rotation_matrix(cfg.rotation, rng)
    s = rng.uniform(cfg.scale[0], cfg.scale[1], size=3)
    V = (obj.W @ R.T) * s
    if cfg.jitter > 0:
        V = V + rng.uniform(-cfg.jitter, cfg.jitter, size=V.shape)
    index, W = weld(V)  # the welded order is by coordinates: remap faces and seams
    return normalize(W)[0], index[obj.F], index[obj.seams]


def sequence(W: np.ndarray, seams: np.ndarray, max_len: int) -> tuple[np.ndarray, bool]:
    """The token sequence of ``seams`` on ``W``, truncated (no EOS) to ``max_len``; and whether it was."""
    from .tokens import TOKENS_PER_SEGMENT, tokenize

    tok = tokenize(W, seams)
    if len(tok) <= max_len:
        return tok, False
    room = TOKENS_PER_SEGMENT * ((max_len - 1) // TOKENS_PER_SEGMENT)
    return tok[:1 + room], True


def example(obj: SeamObject, rng: np.random.Generator | None, cfg, mcfg: SeamGPTConfig,
            cond_rng: np.random.Generator | None = None) -> tuple[np.ndarray, np.ndarray, bool]:
    """``(tokens, condition, truncated)`` of one object: augmented with ``rng``, or as it is when ``rng is None``."""
    if rng is None:
        W, F, seams = obj.W, obj.F, obj.seams
        rng = cond_rng
    else:
        W, F, seams = augment(obj, rng, cfg)
    tok, cut = sequence(W, seams, mcfg.max_len)
    cond = sample_condition(W, F, mcfg.n_vertex_points, mcfg.n_edge_points, rng)
    return tok, cond, cut


def collate(seqs: list[np.ndarray], conds: list[np.ndarray], pad: int):
    """Right-padded ``tokens (B, T)``, ``pad_mask (B, T)`` and ``cond (B, N, 7)`` tensors."""
    import torch

    T = max(len(s) for s in seqs)
    tokens = np.full((len(seqs), T), pad, np.int64)
    for i, s in enumerate(seqs):
        tokens[i, :len(s)] = s
    lengths = torch.tensor([len(s) for s in seqs])
    mask = torch.arange(T)[None, :] < lengths[:, None]
    return torch.from_numpy(tokens), mask, torch.from_numpy(np.stack(conds))
