"""Training SeamGPT: ``artuv-bench train seamgpt --data CURATED --config small --out RUN``.

The data (the artist seams of the curated objects, the test objects excluded, the augmentation and
the truncation of long sequences) is :mod:`.data`; the model configs and checkpoints :mod:`.weights`.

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
import json
import platform
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..checkpoint import load_checkpoint, save_checkpoint
from ..plots import training_curves
from ..training import batch_indices as shared_batch_indices
from ..training import pick_device, truncate_csv, warmup_cosine
from .data import collate, example, load_objects, split_train_val
from .model import SeamGPT
from .weights import FORMAT, model_config, plain

LOG_FIELDS = ["step", "epoch", "loss", "token_acc", "tokens", "truncated", "lr", "seconds"]
VAL_FIELDS = ["step", "loss", "token_acc", "tokens"]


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
                plain(state.get("config", {})) != plain(mcfg.to_dict()):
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
    return training_curves(run, [("loss", "next-token cross-entropy", False), ("token_acc", "token accuracy", False)],
                           (1, 2), (10, 4), f"SeamGPT training: {run.name}")
