"""Checkpoints: atomic save, safe load (``weights_only=True``), clear errors.

A checkpoint is a ``dict`` of tensors and plain data (numbers, strings, ``None``, lists, tuples and
dicts of those, e.g. a ``state_dict`` and an optimiser's ``state_dict``).  :func:`save_checkpoint`
refuses anything else, so every file it writes loads with :func:`load_checkpoint`, which never
unpickles code: ``torch.load(..., weights_only=True)`` refuses any global outside torch's allowlist
(a class, a function, ``os.system`` in a ``__reduce__``) without calling it.  Every failure is a
:class:`CheckpointError` that says what is wrong and what to do.
"""
from __future__ import annotations

import re
from pathlib import Path

from ..io.store import atomic_file


class CheckpointError(RuntimeError):
    """A checkpoint cannot be written or is refused on load; the message says why and what to do."""


_PLAIN = (type(None), bool, int, float, str)


def _check(value, where: str) -> None:
    import torch

    if isinstance(value, (torch.Tensor, *_PLAIN)):
        return
    if isinstance(value, dict):
        for k, v in value.items():
            if not isinstance(k, (str, int)):
                raise CheckpointError(f"key {k!r} of {where} is a {type(k).__name__}; use str or int keys")
            _check(v, f"{where}[{k!r}]")
        return
    if isinstance(value, (list, tuple)):
        for i, v in enumerate(value):
            _check(v, f"{where}[{i}]")
        return
    hint = " (convert it with torch.from_numpy or .tolist())" if type(value).__module__.startswith("numpy") else \
        " (store its state_dict or plain fields instead)"
    raise CheckpointError(f"{where} is a {type(value).__module__}.{type(value).__qualname__}: a checkpoint holds "
                          f"tensors, numbers, strings, None, lists and dicts only{hint}")


def save_checkpoint(path, state: dict) -> None:
    """Write ``state`` to ``path`` atomically (:func:`artuv_bench.io.store.atomic_file`: a temp file in the
    same folder, fsync, rename): a crash leaves the old file or the new one, never half of one."""
    import torch

    if not isinstance(state, dict):
        raise CheckpointError(f"a checkpoint is a dict, not a {type(state).__name__}")
    _check(state, "state")
    with atomic_file(path) as fh:
        torch.save(state, fh)


def load_checkpoint(path, map_location="cpu") -> dict:
    """The dict saved at ``path``, loaded with ``weights_only=True`` (no code from the file runs)."""
    import pickle

    import torch

    path = Path(path)
    if not path.exists():
        raise CheckpointError(f"checkpoint {path} not found: check the path, or train / download it first")
    if not path.is_file():
        raise CheckpointError(f"checkpoint {path} is not a file")
    if path.stat().st_size == 0:
        raise CheckpointError(f"checkpoint {path} is empty (an interrupted copy?): copy or save it again")
    redo = "re-download or re-save it (save_checkpoint writes atomically)"
    try:
        state = torch.load(path, map_location=map_location, weights_only=True)
    except pickle.UnpicklingError as exc:
        text = str(exc)
        found = re.search(r"GLOBAL ([\w.]+)", text)
        if found:
            raise CheckpointError(
                f"checkpoint {path} is refused: it carries Python objects or code ({found.group(1)}), not just "
                "tensors and plain data; nothing from it was run. Use a checkpoint written by save_checkpoint; "
                "if you trust its source, load it once in a separate trusted process and re-save its tensors "
                "with save_checkpoint") from None
        why = re.search(r"WeightsUnpickler error:\s*(\S[^\n]*)", text)
        why = why.group(1) if why else text.strip().splitlines()[-1] if text.strip() else "unpickling failed"
        raise CheckpointError(f"checkpoint {path} is not a readable torch checkpoint (corrupted, or a plain pickle "
                              f"or another format; the safe unpickler says: {why.strip()[:200]}); nothing from it "
                              f"was run; {redo}") from None
    except (EOFError, RuntimeError) as exc:
        what = "truncated or corrupted" if isinstance(exc, EOFError) or "zip" in str(exc).lower() else "unreadable"
        first = (str(exc).splitlines() or ["unexpected end of file"])[0][:200]
        raise CheckpointError(f"checkpoint {path} is {what} ({type(exc).__name__}: {first}); {redo}") from None
    except Exception as exc:  # garbage: the unpickler trips over bytes that are no pickle at all
        raise CheckpointError(f"checkpoint {path} is not a torch checkpoint ({type(exc).__name__}: {exc}); "
                              f"{redo}") from None
    if not isinstance(state, dict):
        raise CheckpointError(f"checkpoint {path} holds a {type(state).__name__}, not a dict of tensors and plain "
                              "data: it was not written by save_checkpoint")
    return state
