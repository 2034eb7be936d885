"""Training SeamGPT: ``artuv-bench train seamgpt --data CURATED --config small --out RUN``.

Data
    The artist seams of the curated objects: every ``ingest/`` row with status ``ok`` is loaded
    (:func:`artuv_bench.benchmarks.load_mesh`), welded (:func:`artuv_bench.loaders.weld`) and its
    seams are the boundaries of its UV islands on the welded mesh
    (:func:`artuv_bench.charts.uv_seams`).  Objects without UVs on every primitive, or
    whose file cannot be found or read, are skipped and counted in ``run.json``.  Every object of
    the test split of every benchmark (:func:`artuv_bench.benchmarks.all_test_objects`, by
    sha256) is excluded, and :func:`load_objects` asserts that none is left
    (:class:`TestObjectLeak`).  Train and validation are split by object (a salted hash of the
    sha256).  The welded meshes and seams are loaded once per run and kept in memory.

Augmentation (a function of ``(seed, step, slot)`` only), on the welded mesh normalised into the
unit cube (:func:`tokens.normalize`, longest side 1):

1. a rotation about the up axis (glTF ``+y``) by a uniform angle in ``[0, 2 pi)`` -- chosen over
   full SO(3) because the base meshes are upright and the token order starts with ``y``, so
   "up" carries meaning that a full rotation would throw away;
2. a scaling by an independent factor in ``[0.95, 1.05]`` per axis (anisotropic: a uniform
   scaling would be undone by the normalisation in :func:`tokens.tokenize`);
3. a jitter: every welded vertex moves by an independent uniform offset in ``[-0.01, 0.01]`` per
   coordinate, relative to the normalised cube (10 quantisation cells; connectivity and seams
   are unchanged).

The augmented mesh is normalised again and tokenised (:func:`tokens.tokenize`: the order of the
segments depends on the augmented coordinates), and the condition is sampled on it
(:func:`model.sample_condition` with the config's point counts, from the same generator).
Validation uses the un-augmented meshes and a fixed condition per object.

Long sequences
    A sequence longer than the config's ``max_len`` is *truncated*: it keeps ``SOS`` and the first
    whole segments that fit, and no ``EOS`` (so the model is never taught to stop where the
    truncation happens).  Truncation rather than skipping keeps the largest objects, whose
    beginnings are as good training data as any.  ``run.json`` counts the truncated objects
    (un-augmented) and ``log.csv`` the truncated sequences of every batch.

Optimisation
    AdamW (weight decay 0.01), gradient clipping at 0.5 (the paper), a linear warmup then a cosine
    schedule down to 0.1 x ``lr``.  ``lr``: 1e-4 for ``paper`` (the paper's), 1e-3 for ``small``
    (chosen: a 2.6M-parameter model sees only a few million tokens in the ~40 minutes it gets on
    one CPU thread, and 1e-3 with warmup trains it stably).  Batches: ``batch_size`` objects, the
    epoch's shuffled order cut into runs of 8 batches sorted by sequence length (little padding),
    right-padded with PAD, ``pad_mask`` True on real tokens.

Deterministic and resumable like ``artuv-bench train artuv``: the batch order and augmentation of
step ``s`` are functions of ``(seed, s)``, so a run resumed from ``RUN/last.pt`` continues with
exactly the batches (and, on the CPU, exactly the numbers) of an uninterrupted run.  Written to
``RUN``:

* ``last.pt``: model, optimiser, step, config (loads with ``weights_only=True``), every
  ``ckpt_every`` steps and at the end;
* ``model.pt``: the weights and config only (format ``artuv-bench/seamgpt-model``, what the
  ``seamgpt`` seam provider loads);
* ``log.csv``: loss and token accuracy per step; ``val.csv``: the same on the validation objects;
* ``run.json``: data, split, exclusions, truncation, budget and timing; ``loss_curves.png``.
"""
from __future__ import annotations

import csv
import dataclasses
import hashlib
import json
import math
import platform
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..training import batch_indices as shared_batch_indices
from ..training import pick_device, truncate_csv, warmup_cosine
from ..checkpoint import CheckpointError, load_checkpoint, save_checkpoint
from .model import SeamGPT, SeamGPTConfig, sample_condition

FORMAT = "artuv-bench/seamgpt-model"
LOG_FIELDS = ["step", "epoch", "loss", "token_acc", "tokens", "truncated", "lr", "seconds"]
VAL_FIELDS = ["step", "loss", "token_acc", "tokens"]
VAL_SALT = "seamgpt-val-v1"


class TestObjectLeak(AssertionError):
    """An artuv benchmark test object reached the training data."""

    __test__ = False  # not a pytest test class


@dataclass
class TrainConfig:
    data: str
    out: str
    model: str = "small"
    steps: int = 800
    batch_size: int = 4
    lr: float | None = None           # None: 1e-3 for small, 1e-4 for paper
    weight_decay: float = 0.01
    warmup: int = 50
    grad_clip: float = 0.5
    seed: int = 0
    val_fraction: float = 0.1
    val_every: int = 200
    ckpt_every: int = 50
    scale: tuple = (0.95, 1.05)       # per-axis scaling range
    jitter: float = 0.01              # per-vertex uniform offset, in the normalised cube
    rotation: str = "up"              # "up" (about +y), "so3" (uniform random rotation) or "none"
    device: str = "auto"
    progress: bool = True
    threads: int = 0                  # torch CPU threads (0: torch's default)
    max_seconds: float = 0.0          # stop early (cleanly, with a checkpoint) after this wall time; 0: no limit
    model_overrides: dict = field(default_factory=dict)

    def learning_rate(self) -> float:
        if self.lr is not None:
            return float(self.lr)
        return 1e-4 if self.model == "paper" else 1e-3


# ------------------------------------------------------------------------------------------- config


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


def _plain(d: dict) -> dict:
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


# --------------------------------------------------------------------------------------------- data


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

    from ... import benchmarks
    from ...geometry import weld
    from ...charts import uv_seams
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


def augment(obj: SeamObject, rng: np.random.Generator, cfg: TrainConfig) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(W, F, seams)`` of the augmented object, welded again (ids remapped), normalised."""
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


def example(obj: SeamObject, rng: np.random.Generator | None, cfg: TrainConfig, mcfg: SeamGPTConfig,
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


def batch_indices(n: int, batch_size: int, seed: int, step: int, sizes: np.ndarray | None = None,
                  bucket: int = 8) -> tuple[int, np.ndarray]:
    """The epoch and the object indices of ``step`` (:func:`..training.batch_indices`, SeamGPT's seeding)."""
    return shared_batch_indices(n, batch_size, seed, step, sizes, bucket, seeding="pair")


def _lr(step: int, cfg: TrainConfig) -> float:
    return warmup_cosine(step, cfg.learning_rate(), cfg.warmup, cfg.steps)


def loss_and_accuracy(net: SeamGPT, tokens, mask, cond):
    """Mean next-token cross-entropy over real targets (as :meth:`SeamGPT.loss`), token accuracy, target count."""
    import torch
    import torch.nn.functional as nnf

    pad = net.cfg.pad
    logits = net(tokens, cond, mask)[:, :-1]
    target = tokens.masked_fill(~mask, pad)[:, 1:]
    loss = nnf.cross_entropy(logits.reshape(-1, logits.shape[-1]), target.reshape(-1), ignore_index=pad)
    real = target != pad
    with torch.no_grad():
        correct = int(((logits.argmax(-1) == target) & real).sum())
    n = int(real.sum())
    return loss, correct / max(1, n), n


def _evaluate(net, val_batches, device) -> dict:
    import torch

    total, correct, n = 0.0, 0.0, 0
    net.eval()
    with torch.no_grad():
        for tokens, mask, cond in val_batches:
            loss, acc, k = loss_and_accuracy(net, tokens.to(device), mask.to(device), cond.to(device))
            total += float(loss) * k
            correct += acc * k
            n += k
    net.train()
    return {"loss": total / max(1, n), "token_acc": correct / max(1, n), "tokens": n}


# -------------------------------------------------------------------------------------------- train


def train(cfg: TrainConfig) -> dict:
    """Train (or resume) into ``cfg.out``; returns the run summary (also ``run.json``)."""
    import torch
    from tqdm import tqdm

    from ...config import fingerprint

    out = Path(cfg.out)
    out.mkdir(parents=True, exist_ok=True)
    if cfg.threads:
        torch.set_num_threads(cfg.threads)
    torch.manual_seed(cfg.seed)
    device = pick_device(cfg.device)
    mcfg = model_config(cfg.model, cfg.model_overrides)

    t_load = time.perf_counter()
    objects, data_stats = load_objects(cfg.data)
    if not objects:
        raise ValueError(f"no training objects in {cfg.data} (after excluding the artuv test objects)")
    train_obj, val_obj = split_train_val(objects, cfg.val_fraction)
    if not train_obj:
        train_obj, val_obj = objects, []
    load_seconds = time.perf_counter() - t_load
    data_fp = fingerprint([o.sha256 for o in objects], "seamgpt-data-v1")
    sizes = np.array([min(o.n_tokens, mcfg.max_len) for o in train_obj])
    val_batches = []
    val_sorted = sorted(val_obj, key=lambda o: (o.n_tokens, o.sha256))  # batches of similar length
    for i in range(0, len(val_sorted), cfg.batch_size):
        ex = [example(o, None, cfg, mcfg, np.random.default_rng([cfg.seed, 1_000_003, i + j]))
              for j, o in enumerate(val_sorted[i:i + cfg.batch_size])]
        val_batches.append(collate([e[0] for e in ex], [e[1] for e in ex], mcfg.pad))

    net = SeamGPT(mcfg).to(device)
    lr0 = cfg.learning_rate()
    opt = torch.optim.AdamW(net.parameters(), lr=lr0, weight_decay=cfg.weight_decay)
    step = 0
    last = out / "last.pt"
    if last.exists():
        state = load_checkpoint(last, map_location=device)
        if state.get("format") != FORMAT or state.get("data_fingerprint") != data_fp or \
                _plain(state.get("config", {})) != _plain(mcfg.to_dict()):
            raise ValueError(f"{last} was written for other data or another model config; "
                             "use a new --out folder (or delete it to start over)")
        net.load_state_dict(state["model"])
        opt.load_state_dict(state["optimizer"])
        step = int(state["step"])
    new_log = step == 0 or not (out / "log.csv").exists()
    logf = open(out / "log.csv", "w" if new_log else "a", newline="")
    valf = open(out / "val.csv", "w" if new_log else "a", newline="")
    log, vlog = csv.DictWriter(logf, LOG_FIELDS), csv.DictWriter(valf, VAL_FIELDS)
    if new_log:
        log.writeheader()
        vlog.writeheader()
    else:  # a resumed log keeps only the rows up to the checkpoint's step
        truncate_csv(out / "log.csv", logf, step, LOG_FIELDS)
        truncate_csv(out / "val.csv", valf, step, VAL_FIELDS)

    def save(path: Path, with_optimizer: bool):
        state = {"format": FORMAT, "version": 1, "config": mcfg.to_dict(), "model": net.state_dict(),
                 "step": step, "seed": cfg.seed, "data_fingerprint": data_fp, "model_name": cfg.model}
        if with_optimizer:
            state["optimizer"] = opt.state_dict()
        save_checkpoint(path, state)

    t_start = time.perf_counter()
    bar = tqdm(total=cfg.steps, initial=step, disable=not cfg.progress, desc=f"seamgpt {cfg.model}")
    net.train()
    if step == 0 and val_batches:
        v = _evaluate(net, val_batches, device)
        vlog.writerow({"step": 0, **{k: f"{v[k]:.6g}" for k in VAL_FIELDS if k != "step"}})
        valf.flush()
    while step < cfg.steps:
        t0 = time.perf_counter()
        epoch, idx = batch_indices(len(train_obj), cfg.batch_size, cfg.seed, step, sizes)
        ex = [example(train_obj[i], np.random.default_rng([cfg.seed, step, j]), cfg, mcfg)
              for j, i in enumerate(idx.tolist())]
        tokens, mask, cond = collate([e[0] for e in ex], [e[1] for e in ex], mcfg.pad)
        for g in opt.param_groups:
            g["lr"] = _lr(step, cfg)
        loss, acc, n_tok = loss_and_accuracy(net, tokens.to(device), mask.to(device), cond.to(device))
        opt.zero_grad(set_to_none=True)
        loss.backward()
        if cfg.grad_clip > 0:
            torch.nn.utils.clip_grad_norm_(net.parameters(), cfg.grad_clip)
        opt.step()
        step += 1
        log.writerow({"step": step, "epoch": epoch, "loss": f"{float(loss.detach()):.6g}", "token_acc": f"{acc:.6g}",
                      "tokens": n_tok, "truncated": sum(e[2] for e in ex), "lr": f"{_lr(step - 1, cfg):.3g}",
                      "seconds": f"{time.perf_counter() - t0:.4f}"})
        bar.update(1)
        bar.set_postfix(loss=f"{float(loss.detach()):.4f}", acc=f"{acc:.3f}")
        if val_batches and (step % cfg.val_every == 0 or step == cfg.steps):
            v = _evaluate(net, val_batches, device)
            vlog.writerow({"step": step, **{k: f"{v[k]:.6g}" for k in VAL_FIELDS if k != "step"}})
            valf.flush()
        if step % cfg.ckpt_every == 0:
            logf.flush()
            save(last, True)
        if cfg.max_seconds and time.perf_counter() - t_start > cfg.max_seconds:
            break
    bar.close()
    if val_batches and step % cfg.val_every != 0 and step != cfg.steps:  # stopped early: validate where it stopped
        v = _evaluate(net, val_batches, device)
        vlog.writerow({"step": step, **{k: f"{v[k]:.6g}" for k in VAL_FIELDS if k != "step"}})
    logf.close()
    valf.close()
    save(last, True)
    save(out / "model.pt", False)
    summary = _summary(cfg, mcfg, net, device, data_fp, objects, train_obj, val_obj, data_stats, step,
                       load_seconds, time.perf_counter() - t_start, out)
    (out / "run.json").write_text(json.dumps(summary, indent=2, default=str))
    try:
        plot_curves(out)
    except Exception as exc:  # a plot never fails a finished training run
        print(f"loss curves not plotted: {exc}")
    return summary


def _summary(cfg, mcfg, net, device, data_fp, objects, train_obj, val_obj, data_stats, step, load_seconds,
             seconds, out: Path) -> dict:
    import torch

    rows = list(csv.DictReader(open(out / "log.csv")))
    vrows = list(csv.DictReader(open(out / "val.csv")))
    tail = rows[-max(1, min(50, len(rows) // 10)):] if rows else []
    lengths = np.array([o.n_tokens for o in objects])
    return {
        "model": mcfg.to_dict(), "model_name": cfg.model, "train": {k: v for k, v in vars(cfg).items()},
        "lr": cfg.learning_rate(), "steps_done": step, "parameters": net.num_parameters(), "device": str(device),
        "machine": platform.machine(), "processor": platform.processor() or platform.machine(),
        "torch": torch.__version__, "torch_threads": torch.get_num_threads(), "data_fingerprint": data_fp,
        "data": {**data_stats, "objects": len(objects), "n_train_objects": len(train_obj),
                 "n_val_objects": len(val_obj), "sequence_tokens_median": float(np.median(lengths)),
                 "sequence_tokens_max": int(lengths.max()),
                 "objects_truncated": int((lengths > mcfg.max_len).sum()),
                 "train_objects_truncated": int(sum(o.n_tokens > mcfg.max_len for o in train_obj))},
        "excluded_test_objects": "every test object of every benchmark (artuv, artuv-real), by sha256 (asserted in train.load_objects)",
        "long_sequences": f"truncated to max_len {mcfg.max_len} as a prefix of whole segments without EOS",
        "augmentation": {"rotation": cfg.rotation, "scale_per_axis": list(cfg.scale),
                         "jitter_per_vertex_uniform": cfg.jitter, "frame": "the normalised unit cube"},
        "truncated_sequences_in_batches": int(sum(int(r["truncated"]) for r in rows)),
        "sequences_in_batches": int(len(rows) * cfg.batch_size),
        "target_tokens_seen": int(sum(int(r["tokens"]) for r in rows)),
        "final_train_loss_mean_last": float(np.mean([float(r["loss"]) for r in tail])) if tail else None,
        "final_train_token_acc_mean_last": float(np.mean([float(r["token_acc"]) for r in tail])) if tail else None,
        "final_train_window_steps": len(tail),
        "final_val": ({k: float(vrows[-1][k]) for k in ("loss", "token_acc")} | {"step": int(vrows[-1]["step"])})
        if vrows else None,
        "load_seconds": load_seconds, "seconds_this_session": seconds,
        "seconds_training_total": float(sum(float(r["seconds"]) for r in rows)),
    }


def plot_curves(run: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import pandas as pd

    log = pd.read_csv(run / "log.csv")
    val = pd.read_csv(run / "val.csv") if (run / "val.csv").stat().st_size > 0 else None
    fig, axes = plt.subplots(1, 2, figsize=(10, 4))
    w = max(1, len(log) // 50)
    for ax, t, title in zip(axes, ("loss", "token_acc"), ("next-token cross-entropy", "token accuracy")):
        ax.plot(log["step"], log[t].rolling(w, min_periods=1).mean(), label=f"train (mean of {w})", lw=1)
        if val is not None and len(val):
            ax.plot(val["step"], val[t], "o-", ms=3, label="validation")
        ax.set_title(title)
        ax.set_xlabel("step")
    axes[0].legend(fontsize=8)
    fig.suptitle(f"SeamGPT training: {run.name}")
    fig.tight_layout()
    path = run / "loss_curves.png"
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path
