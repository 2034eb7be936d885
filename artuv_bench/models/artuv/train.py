"""Training the ArtUV network: ``artuv-bench train artuv --data CURATED --config small --out RUN``.

Deterministic and resumable: the batch order of epoch ``e`` is a permutation drawn
from ``seed + e`` and the augmentation of step ``s`` from ``seed, s``, so a run
resumed from ``RUN/last.pt`` continues with exactly the batches (and, on the CPU,
exactly the numbers) of an uninterrupted run.  Written to ``RUN``:

* ``last.pt``: model, optimiser, step, config (a checkpoint loadable with
  ``weights_only=True``), every ``ckpt_every`` steps and at the end;
* ``model.pt``: the weights and config only (what ``--method artuv --weights`` loads);
* ``log.csv``: every loss term per step; ``val.csv``: validation losses, and the
  same losses of the initialisation (``Q_pred = Q_i``) for reference;
* ``run.json``: data, split, budget and timing; ``loss_curves.png``.
"""
from __future__ import annotations

import csv
import json
import platform
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..training import batch_indices as shared_batch_indices
from ..training import pick_device, truncate_csv, warmup_cosine
from ..checkpoint import load_checkpoint, save_checkpoint
from ..plots import training_curves
from .model import ArtUVConfig, ArtUVNet

FORMAT = "artuv-bench/artuv-model"
LOG_FIELDS = ["step", "epoch", "total", "recon", "silhouette", "distortion", "overlap", "flips", "lr", "seconds"]
VAL_FIELDS = ["step", "total", "recon", "silhouette", "distortion", "overlap", "flips",
              "init_total", "init_recon", "init_silhouette", "init_distortion", "init_flips", "better", "worse"]
#: an island counts as better (worse) on validation when the network's L1 to the artist UV is
#: below (above) the initialisation's by more than this share
BETTER_MARGIN = 0.01
AUGMENTS = ("auto", "quarter", "rotation", "none")


@dataclass
class TrainConfig:
    data: str
    out: str
    model: str = "small"
    steps: int = 3000
    batch_size: int = 16
    lr: float = 1e-3
    weight_decay: float = 0.01
    warmup: int = 100
    seed: int = 0
    val_fraction: float = 0.1
    val_every: int = 100
    ckpt_every: int = 250
    pool: str = "dataset"
    #: another curated folder whose unwrap table gives the inputs (load_islands' ``init_from``)
    init_from: str = ""
    #: validation islands: the validation objects' islands of this pool (default ``scored``: every
    #: island, the distribution the method meets), at most ``val_max`` of them (by hash of id)
    val_pool: str = "scored"
    val_max: int = 1000
    augment_rotation: bool = True     # False: no augmentation at all
    #: ``quarter``: a random quarter turn of input and target (what the canonical frame leaves
    #: unstable: near-square boxes, near-symmetric shapes); ``rotation``: any angle (frame "input");
    #: ``auto``: quarter for the canonical frame, rotation for the input frame
    augment: str = "auto"
    grad_clip: float = 1.0
    device: str = "auto"
    progress: bool = True
    threads: int = 0                  # torch CPU threads (0: torch's default)
    max_seconds: float = 0.0          # stop early (cleanly, with a checkpoint) after this wall time; 0: no limit
    model_overrides: dict = field(default_factory=dict)
    #: target share of each loss term in the total at initialisation, e.g. {"recon": 0.5, "silhouette":
    #: 0.25, "distortion": 0.25}; empty: the paper's weights as configured (see :func:`calibrate_weights`)
    loss_shares: dict = field(default_factory=dict)




def model_from_checkpoint(path, map_location="cpu") -> tuple[ArtUVNet, dict]:
    """An :class:`ArtUVNet` with the weights of ``path`` (``model.pt`` or ``last.pt``)."""
    from ..checkpoint import CheckpointError

    state = load_checkpoint(path, map_location=map_location)
    if state.get("format") != FORMAT or "model" not in state or "config" not in state:
        raise CheckpointError(f"{path} is not an ArtUV checkpoint (format {state.get('format')!r}); "
                              "pass a model.pt or last.pt written by `artuv-bench train artuv`")
    net = ArtUVNet(ArtUVConfig.from_dict(state["config"]))
    try:
        net.load_state_dict(state["model"])
    except (RuntimeError, KeyError) as exc:
        raise CheckpointError(f"{path}: weights do not fit the ArtUV {state['config'].get('name')} config "
                              f"({str(exc).splitlines()[0]})") from None
    net.eval()
    return net, state


def _lr(step: int, cfg: TrainConfig) -> float:
    return warmup_cosine(step, cfg.lr, cfg.warmup, cfg.steps)


def batch_indices(n: int, batch_size: int, seed: int, step: int, sizes: np.ndarray | None = None,
                  bucket: int = 8) -> tuple[int, np.ndarray]:
    """The epoch and the island indices of ``step`` (:func:`..training.batch_indices`, ArtUV's seeding)."""
    return shared_batch_indices(n, batch_size, seed, step, sizes, bucket, seeding="sum")


LOSS_TERMS = ("recon", "silhouette", "distortion", "overlap")


def loss_shares(terms: dict, mcfg) -> dict:
    """Each term's share of the weighted total for the unweighted ``terms`` (``{name: value}``)."""
    weighted = {k: getattr(mcfg, f"w_{k}") * float(terms[k]) for k in LOSS_TERMS}
    total = sum(weighted.values())
    return {k: (v / total if total > 0 else float("nan")) for k, v in weighted.items()}


def calibrate_weights(terms: dict, shares: dict, mcfg) -> dict:
    """Loss weights ``{"w_<term>": w}`` giving each term in ``shares`` that share of the total at ``terms``.

    The weights are scaled so the total equals the paper-weighted total (the learning rate keeps
    its meaning).  A term zero at initialisation (the overlap term on an injective input) cannot be
    calibrated and keeps its configured weight; terms not named keep theirs too.
    """
    unknown = set(shares) - set(LOSS_TERMS)
    if unknown:
        raise ValueError(f"unknown loss terms {sorted(unknown)}; choose from {LOSS_TERMS}")
    if not shares:
        return {}
    fixed = {k: getattr(mcfg, f"w_{k}") * float(terms[k]) for k in LOSS_TERMS
             if k not in shares or float(terms[k]) <= 0}
    total = sum(getattr(mcfg, f"w_{k}") * float(terms[k]) for k in LOSS_TERMS)
    free = {k: float(v) for k, v in shares.items() if float(terms[k]) > 0}
    budget = total - sum(fixed.values())
    norm = sum(free.values())
    if budget <= 0 or norm <= 0:
        return {}
    return {f"w_{k}": budget * v / norm / float(terms[k]) for k, v in free.items()}


def _init_terms(graphs, mcfg, device, batch_size=32) -> dict:
    """The unweighted loss terms of the initialisation (prediction = Minimum Stretch) over ``graphs``."""
    import torch

    from .data import collate
    from .losses import batch_losses

    sums, n = dict.fromkeys(LOSS_TERMS, 0.0), 0
    with torch.no_grad():
        for i in range(0, len(graphs), batch_size):
            b = collate(graphs[i:i + batch_size]).to(device)
            L = batch_losses(b.uv0, b, mcfg)
            for k in LOSS_TERMS:
                sums[k] += float(L[k]) * b.num_graphs
            n += b.num_graphs
    return {k: v / max(1, n) for k, v in sums.items()}


def _input_iterations(curated, islands) -> dict:
    """How many Minimum Stretch iterations the inputs had (the unwrap table's ``iterations``)."""
    import pyarrow.dataset as ds

    try:
        t = ds.dataset(str(Path(curated) / "unwrap"), format="parquet").to_table(
            columns=["island_id", "iterations"]).to_pandas().set_index("island_id")["iterations"]
    except Exception:  # an older curation without the column
        return {}
    it = t.reindex([i.island_id for i in islands]).dropna().to_numpy()
    if not len(it):
        return {}
    return {"min": int(it.min()), "median": float(np.median(it)), "max": int(it.max())}


def per_island_l1(pred, y, batch, n: int):
    """Mean per-vertex L1 of ``pred - y`` per island ``(n,)``."""
    import torch

    d = (pred - y).abs().sum(dim=-1)
    s = torch.zeros(n, dtype=d.dtype, device=d.device).index_add_(0, batch, d)
    c = torch.zeros(n, dtype=d.dtype, device=d.device).index_add_(0, batch, torch.ones_like(d))
    return s / c.clamp(min=1)


def _evaluate(net, graphs, mcfg, device, batch_size=32) -> dict:
    """Validation losses of the network and of the initialisation, and the shares of islands the
    network brings closer to (``better``) or further from (``worse``) the artist UV."""
    import torch

    from .data import collate
    from .losses import batch_losses

    sums: dict[str, float] = {"better": 0.0, "worse": 0.0}
    n = 0
    net.eval()
    with torch.no_grad():
        for i in range(0, len(graphs), batch_size):
            b = collate(graphs[i:i + batch_size]).to(device)
            pred = net(b)
            for prefix, p in (("", pred), ("init_", b.uv0)):
                L = batch_losses(p, b, mcfg)
                k = b.num_graphs
                for name, v in L.items():
                    w = 1 if name == "flips" else k
                    sums[prefix + name] = sums.get(prefix + name, 0.0) + float(v) * w
            e_net = per_island_l1(pred, b.y, b.batch, b.num_graphs)
            e_init = per_island_l1(b.uv0, b.y, b.batch, b.num_graphs)
            sums["better"] += float((e_net < e_init * (1 - BETTER_MARGIN)).sum())
            sums["worse"] += float((e_net > e_init * (1 + BETTER_MARGIN)).sum())
            n += b.num_graphs
    net.train()
    return {k: (v if k.endswith("flips") else v / max(1, n)) for k, v in sums.items()}


def train(cfg: TrainConfig) -> dict:
    """Train (or resume) into ``cfg.out``; returns the run summary."""
    import torch
    from tqdm import tqdm

    from ...config import fingerprint
    from .data import collate, load_islands, rotate, split_train_val, to_graph

    out = Path(cfg.out)
    out.mkdir(parents=True, exist_ok=True)
    torch.manual_seed(cfg.seed)
    device = pick_device(cfg.device)
    unknown = set(cfg.model_overrides) - set(ArtUVConfig.__dataclass_fields__)
    if unknown:
        raise ValueError(f"unknown ArtUV config keys {sorted(unknown)}; "
                         f"known: {sorted(ArtUVConfig.__dataclass_fields__)}")
    mcfg = ArtUVConfig.from_dict({**ArtUVConfig.named(cfg.model).as_dict(), **cfg.model_overrides})

    if cfg.augment not in AUGMENTS:
        raise ValueError(f"unknown augment {cfg.augment!r}; choose from {AUGMENTS}")
    augment = "none" if not cfg.augment_rotation else cfg.augment
    if augment == "auto":
        augment = "quarter" if mcfg.frame == "canonical" else "rotation"
    init_from = cfg.init_from or None
    islands = load_islands(cfg.data, pool=cfg.pool, init_from=init_from)
    if not islands:
        raise ValueError(f"no training islands in {cfg.data} (after excluding the artuv test objects)")
    train_isl, val_isl = split_train_val(islands, cfg.val_fraction)
    if cfg.val_pool and cfg.val_pool != cfg.pool:
        _, val_isl = split_train_val(load_islands(cfg.data, pool=cfg.val_pool, init_from=init_from),
                                     cfg.val_fraction)
    if cfg.val_max and len(val_isl) > cfg.val_max:
        import hashlib
        val_isl = sorted(sorted(val_isl, key=lambda i: hashlib.sha256(i.island_id.encode()).hexdigest())
                         [:cfg.val_max], key=lambda i: i.island_id)
    graphs = [to_graph(i.V, i.F, i.uv_init, i.uv_artist, mcfg.frame)[0] for i in train_isl]
    val_graphs = [to_graph(i.V, i.F, i.uv_init, i.uv_artist, mcfg.frame)[0] for i in val_isl]
    data_fp = fingerprint([i.island_id for i in islands], cfg.pool, str(init_from or ""),
                          [i.island_id for i in val_isl])
    sizes = np.array([g.num_nodes for g in graphs])
    if cfg.threads:
        torch.set_num_threads(cfg.threads)

    net = ArtUVNet(mcfg).to(device)
    # the loss shares at initialisation (the network's output is then Minimum Stretch), reported
    # whatever the weights, and the weights calibrated to ``loss_shares`` when asked (the loss only:
    # the network does not depend on them, so its initial weights are the same either way)
    init = _init_terms(graphs, mcfg, device)
    shares_configured = loss_shares(init, mcfg)
    weights = calibrate_weights(init, cfg.loss_shares, mcfg)
    if weights:
        mcfg = ArtUVConfig.from_dict({**mcfg.as_dict(), **weights})
    shares_used = loss_shares(init, mcfg)
    opt = torch.optim.AdamW(net.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
    step = 0
    last = out / "last.pt"
    if last.exists():
        state = load_checkpoint(last, map_location=device)
        if state.get("data_fingerprint") != data_fp or state.get("config") != mcfg.as_dict():
            raise ValueError(f"{last} was written for other data or another model config; "
                             "use a new --out folder (or delete it to start over)")
        net.load_state_dict(state["model"])
        opt.load_state_dict(state["optimizer"])
        step = int(state["step"])
    new_log = step == 0
    logf = open(out / "log.csv", "w" if new_log else "a", newline="")
    valf = open(out / "val.csv", "w" if new_log else "a", newline="")
    log, vlog = csv.DictWriter(logf, LOG_FIELDS), csv.DictWriter(valf, VAL_FIELDS)
    if new_log:
        log.writeheader()
        vlog.writeheader()
    if step > 0:  # a resumed log keeps only the rows up to the checkpoint's step
        truncate_csv(out / "log.csv", logf, step, LOG_FIELDS)
        truncate_csv(out / "val.csv", valf, step, VAL_FIELDS)

    def save(path: Path, with_optimizer: bool):
        state = {"format": FORMAT, "version": 1, "config": mcfg.as_dict(), "model": net.state_dict(),
                 "step": step, "seed": cfg.seed, "data_fingerprint": data_fp}
        if with_optimizer:
            state["optimizer"] = opt.state_dict()
        save_checkpoint(path, state)

    t_start = time.perf_counter()
    bar = tqdm(total=cfg.steps, initial=step, disable=not cfg.progress, desc=f"artuv {cfg.model}")
    net.train()
    while step < cfg.steps:
        t0 = time.perf_counter()
        epoch, idx = batch_indices(len(graphs), cfg.batch_size, cfg.seed, step, sizes)
        rng = np.random.default_rng([cfg.seed, step])
        if augment == "rotation":
            batch = [rotate(graphs[i], float(rng.uniform(0, 2 * np.pi))) for i in idx]
        elif augment == "quarter":
            batch = [rotate(graphs[i], float(rng.integers(4)) * np.pi / 2) for i in idx]
        else:
            batch = [graphs[i] for i in idx]
        b = collate(batch).to(device)
        for g in opt.param_groups:
            g["lr"] = _lr(step, cfg)
        from .losses import batch_losses
        L = batch_losses(net(b), b, mcfg)
        opt.zero_grad(set_to_none=True)
        L["total"].backward()
        if cfg.grad_clip > 0:
            torch.nn.utils.clip_grad_norm_(net.parameters(), cfg.grad_clip)
        opt.step()
        step += 1
        log.writerow({"step": step, "epoch": epoch, **{k: f"{float(L[k].detach()):.6g}" for k in
                      ("total", "recon", "silhouette", "distortion", "overlap", "flips")},
                      "lr": f"{_lr(step - 1, cfg):.3g}", "seconds": f"{time.perf_counter() - t0:.4f}"})
        bar.update(1)
        bar.set_postfix(loss=f"{float(L['total'].detach()):.4f}", recon=f"{float(L['recon'].detach()):.4f}")
        if val_graphs and (step % cfg.val_every == 0 or step == cfg.steps):
            v = _evaluate(net, val_graphs, mcfg, device)
            vlog.writerow({"step": step, **{k: f"{v[k]:.6g}" for k in VAL_FIELDS if k != "step"}})
            valf.flush()
        if step % cfg.ckpt_every == 0:
            logf.flush()
            save(last, True)
        if cfg.max_seconds and time.perf_counter() - t_start > cfg.max_seconds:
            break
    bar.close()
    logf.close()
    valf.close()
    save(last, True)
    save(out / "model.pt", False)
    summary = {
        "model": mcfg.as_dict(), "train": {k: v for k, v in vars(cfg).items()}, "steps_done": step,
        "parameters": net.n_parameters(), "device": str(device), "machine": platform.machine(),
        "torch": torch.__version__, "data_fingerprint": data_fp,
        "n_islands": len(islands), "n_train": len(train_isl), "n_val": len(val_isl),
        "n_train_objects": len({i.object_sha256 for i in train_isl}),
        "n_val_objects": len({i.object_sha256 for i in val_isl}),
        "excluded_test_objects": "every test object of every benchmark (artuv, artuv-real; asserted in data.load_islands)",
        "frame": mcfg.frame, "augment": augment, "init_from": str(init_from or ""),
        "input_iterations": _input_iterations(init_from or cfg.data, islands),
        "seconds_this_session": time.perf_counter() - t_start,
        "loss_terms_at_init": init,
        "loss_shares_at_init": {"configured_weights": shares_configured, "used_weights": shares_used,
                                "requested": dict(cfg.loss_shares)},
    }
    (out / "run.json").write_text(json.dumps(summary, indent=2, default=str))
    try:
        plot_curves(out)
    except Exception as exc:  # a plot never fails a finished training run
        print(f"loss curves not plotted: {exc}")
    return summary




def plot_curves(run: Path) -> Path:
    terms = ["total", "recon", "silhouette", "distortion", "overlap", "flips"]
    return training_curves(run, [(t, t, t != "flips") for t in terms], (2, 3), (12, 6.5), f"ArtUV training: {run.name}",
                           legend_size=7)
