"""Pieces both reference models' training loops share."""
from __future__ import annotations

import csv
from pathlib import Path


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
