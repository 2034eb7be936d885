"""Pieces both reference models' training loops share."""
from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np


def warmup_cosine(step: int, lr: float, warmup: int, steps: int) -> float:
    """Linear warm-up over ``warmup`` steps, then a cosine from ``lr`` down to ``0.1 lr`` at ``steps``."""
    if step < warmup:
        return lr * (step + 1) / warmup
    t = (step - warmup) / max(1, steps - warmup)
    return lr * (0.1 + 0.9 * 0.5 * (1 + math.cos(math.pi * min(1.0, t))))


#: how an epoch's generator is seeded: ArtUV's runs used ``seed + epoch``, SeamGPT's ``[seed, epoch]``.
#: Both stay, so a run resumes with the batches it started with.
SEEDINGS = {"sum": lambda seed, epoch: seed + epoch, "pair": lambda seed, epoch: [seed, epoch]}


def batch_indices(n: int, batch_size: int, seed: int, step: int, sizes: np.ndarray | None = None,
                  bucket: int = 8, seeding: str = "sum") -> tuple[int, np.ndarray]:
    """The epoch and the sample indices of ``step``: a function of (seed, step) only.

    With ``sizes``, each epoch's shuffled order is cut into runs of ``bucket`` batches, each run
    sorted by size (so a batch pads little: attention is quadratic in the largest sample of the
    batch), then the batches are shuffled again.
    """
    per_epoch = max(1, n // batch_size)
    epoch, k = divmod(step, per_epoch)
    rng = np.random.default_rng(SEEDINGS[seeding](seed, epoch))
    perm = rng.permutation(n)[:per_epoch * batch_size] if n >= batch_size else rng.permutation(n)
    if sizes is not None and len(perm) > batch_size:
        run = bucket * batch_size
        perm = np.concatenate([c[np.argsort(sizes[c], kind="stable")]
                               for c in np.split(perm, range(run, len(perm), run))])
        return epoch, perm.reshape(-1, batch_size)[rng.permutation(per_epoch)][k]
    return epoch, perm[k * batch_size:(k + 1) * batch_size]


def pick_device(name: str):
    """``auto``: CUDA when present, else the CPU; otherwise the named torch device."""
    import torch

    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    return torch.device(name)


def truncate_csv(path: Path, handle, step: int, fields: list[str]) -> None:
    """Drop rows after ``step`` (written after the last checkpoint of an interrupted run)."""
    handle.flush()
    with open(path) as fh:
        rows = list(csv.DictReader(fh))
    keep = [r for r in rows if int(r["step"]) <= step]
    if len(keep) != len(rows):
        handle.seek(0)
        handle.truncate()
        w = csv.DictWriter(handle, fields)
        w.writeheader()
        w.writerows(keep)
        handle.flush()
