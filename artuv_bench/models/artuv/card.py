"""The model card of a trained ArtUV run, written from the run folder (nothing typed by hand).

    python -m artuv_bench.models.artuv.card RUN_DIR DEST_DIR [--name artuv-small] [--command "..."]

Copies ``model.pt`` to ``DEST/NAME.pt`` and the loss curves to ``DEST/NAME-loss.png``, and writes
``DEST/NAME.md`` from ``run.json``, ``log.csv`` and ``val.csv``.
"""
from __future__ import annotations

import argparse
import json
import shutil
import sys
from pathlib import Path


def _fmt(x: float) -> str:
    return f"{x:.4g}"


def write_card(run: Path, dest: Path, name: str = "artuv-small", command: str = "") -> Path:
    import pandas as pd

    run, dest = Path(run), Path(dest)
    dest.mkdir(parents=True, exist_ok=True)
    summary = json.loads((run / "run.json").read_text())
    log = pd.read_csv(run / "log.csv")
    val = pd.read_csv(run / "val.csv")
    shutil.copyfile(run / "model.pt", dest / f"{name}.pt")
    if (run / "loss_curves.png").is_file():
        shutil.copyfile(run / "loss_curves.png", dest / f"{name}-loss.png")
    size_mb = (dest / f"{name}.pt").stat().st_size / 2 ** 20
    tr = summary["train"]
    last = log.tail(min(100, len(log)))
    v = val.iloc[-1] if len(val) else None
    best = val.loc[val["recon"].idxmin()] if len(val) else None
    minutes = log["seconds"].sum() / 60
    pools = {"dataset": "the kept 'manually adjusted' islands, SSIM 0.5-0.8",
             "scored": "every scored island, kept or not",
             "dataset+identity": "the kept islands plus identity samples: islands Minimum Stretch already "
                                 "gets right (score >= 0.95), target = the artist UV"}
    pool_text = pools.get(tr["pool"].partition(":")[0], tr["pool"])
    frame = summary.get("frame", summary["model"].get("frame", "input"))
    augment = summary.get("augment", "rotation" if tr.get("augment_rotation", True) else "none")
    it = summary.get("input_iterations") or {}
    inputs = (f"inputs from `{summary['init_from']}`'s unwrap table" if summary.get("init_from") else
              "inputs from the same folder's unwrap table")
    if it:
        inputs += f" (Minimum Stretch iterations: min {it['min']}, median {it['median']:g}, max {it['max']})"
    targets = {
        "canonical": "the artist UV, mirrored back when the artist mirrored the island, scaled to UV area 1, in "
                     "its own orientation up to a quarter turn (the one closest to the input); the input in its "
                     "canonical frame (minimum-area rectangle axis-aligned, long side along u, fixed tie rules)",
        "input": "the artist UV, mirrored back when the artist mirrored the island, both layouts scaled to UV "
                 "area 1, the artist UV rotated into the Minimum Stretch frame by Horn's SVD rotation"}[frame]
    aug_text = {"quarter": "a random quarter turn of input and target together per sample (what the canonical "
                           "frame cannot fix: near-square boxes, near-symmetric islands)",
                "rotation": "a random rotation of input and target together per sample",
                "none": "none"}.get(augment, augment)
    from .model import ArtUVConfig
    paper = ArtUVConfig()
    is_paper = all(abs(summary["model"][f"w_{k}"] - getattr(paper, f"w_{k}")) < 1e-12
                   for k in ("recon", "silhouette", "distortion", "overlap"))
    shares = (summary.get("loss_shares_at_init") or {}).get("used_weights") or {}
    share_text = (" Shares of the loss at initialisation: " + ", ".join(f"{k} {100 * v:.3g}%" for k, v in
                  shares.items() if v == v) + ".") if shares else ""
    lines = [
        f"# Model card: `{name}` (ArtUV parameterization network, `{summary['model']['name']}` config)",
        "",
        "## What it is",
        "A reimplementation of the ArtUV parameterization network (Chen et al. 2025, Sec. 4.2): Res-M MLP, "
        f"{summary['model']['sage_layers']} SAGEConv layers to {summary['model']['width']} features, a pyramid "
        f"attention encoder-decoder ({summary['model']['enc_layers']} encoder layers, {summary['model']['heads']} "
        "heads, decoder at 1/4, 1/2 and full length), tanh offsets added to Blender's Minimum Stretch UV. "
        f"{summary['parameters']:,} parameters; checkpoint {size_mb:.1f} MB (weights and config only; load with "
        "`weights_only=True`, as `artuv_bench.models.artuv.train.model_from_checkpoint` does).",
        "",
        "## What it is not",
        "- Not the paper's model. The paper trained the `paper`-size network (512-d, 8 layers) for 700k steps on "
        "24 GPUs, on ArtUV-200K (about 200,000 islands from 350,000 Objaverse objects). This one is the `small` "
        f"config, trained for {summary['steps_done']} steps (about {minutes:.0f} minutes) on one machine's CPU, on "
        f"{summary['n_train']} islands.",
        "- No hand-picking: the paper also kept islands 'with meaningful semantic information and well-organized "
        "layouts' by hand; we keep every island of the SSIM band (see the curated dataset card).",
        "- Its numbers on the benchmarks, the pool comparison and the ablations are in `docs/models.md` and "
        "`leaderboards/`, beside its own initialisation (`blender-minstretch`).",
        "",
        "## Data",
        f"- Curated folder: `{tr['data']}` (`artuv-bench curate`), pool `{tr['pool']}` ({pool_text}); {inputs}.",
        f"- {summary['n_islands']} islands after excluding {summary['excluded_test_objects']}; split by object: "
        f"{summary['n_train']} training islands from {summary['n_train_objects']} objects, {summary['n_val']} "
        f"validation islands from {summary['n_val_objects']} objects. Data fingerprint `{summary['data_fingerprint']}`.",
        f"- Targets: {targets}.",
        f"- Augmentation: {aug_text}.",
        f"- Validation: pool `{tr.get('val_pool') or tr['pool']}` of the validation objects (at most "
        f"{tr.get('val_max') or 'all'} islands): what the method meets at inference.",
        "",
        "## Training",
        f"- Steps: {summary['steps_done']} of {tr['steps']} planned "
        f"({'stopped by the time limit of ' + _fmt(tr['max_seconds'] / 60) + ' minutes' if summary['steps_done'] < tr['steps'] else 'completed'}); "
        f"batch {tr['batch_size']} islands, AdamW lr {tr['lr']} (warm-up {tr['warmup']}, cosine to 10%), weight "
        f"decay {tr['weight_decay']}, gradient clip {tr['grad_clip']}, seed {tr['seed']}.",
        f"- Loss weights ({'the paper' + chr(39) + 's' if is_paper else 'not the paper' + chr(39) + 's'}): recon "
        f"{summary['model']['w_recon']:.4g}, silhouette "
        f"{summary['model']['w_silhouette']:.4g} (soft raster {summary['model']['raster_resolution']} px, L2), distortion "
        f"{summary['model']['w_distortion']:.4g}, overlap {summary['model']['w_overlap']:.4g} (hinge surrogate of the "
        f"flip count).{share_text}",
        f"- Machine: {summary['device']} ({summary['machine']}), torch {summary['torch']}, "
        f"{tr.get('threads') or 'default'} thread(s); {minutes:.1f} minutes of step time in the log.",
        "",
        "## Results on the validation islands (last evaluation)",
        "",
        "| | total | recon (L1) | silhouette | distortion | flipped faces | islands better / worse |",
        "|---|---:|---:|---:|---:|---:|---|",
    ]

    def bw(r):
        return f"{r.better:.1%} / {r.worse:.1%}" if "better" in r and r.better == r.better else "–"
    if v is not None:
        lines += [
            f"| initialisation (Minimum Stretch, Q_pred = Q_i) | {_fmt(v.init_total)} | {_fmt(v.init_recon)} | "
            f"{_fmt(v.init_silhouette)} | {_fmt(v.init_distortion)} | {int(v.init_flips)} | |",
            f"| network, step {int(v.step)} | {_fmt(v.total)} | {_fmt(v.recon)} | {_fmt(v.silhouette)} | "
            f"{_fmt(v.distortion)} | {int(v.flips)} | {bw(v)} |",
            f"| network, best validation recon (step {int(best.step)}) | {_fmt(best.total)} | {_fmt(best.recon)} | "
            f"{_fmt(best.silhouette)} | {_fmt(best.distortion)} | {int(best.flips)} | {bw(best)} |",
        ]
        lines += ["", "*Better / worse*: share of validation islands whose L1 to the artist UV the network "
                  "lowers / raises by more than 1% against its input."]
    lines += [
        "",
        f"Training loss over the last {len(last)} steps: total {_fmt(last['total'].mean())}, recon "
        f"{_fmt(last['recon'].mean())}.  The shipped weights are the last step's, not the best validation step's.",
        "",
        f"![loss curves]({name}-loss.png)",
        "",
        "## Reproduce",
        "```",
        command or f"artuv-bench train artuv --data CURATED --config {summary['model']['name']} --out RUN",
        "```",
    ]
    from ...publish.perfdoc import relative_paths

    path = dest / f"{name}.md"
    path.write_text(relative_paths("\n".join(lines) + "\n"))  # no machine's absolute folders in a card
    return path


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("run")
    ap.add_argument("dest")
    ap.add_argument("--name", default="artuv-small")
    ap.add_argument("--command", default="")
    a = ap.parse_args(argv)
    print(write_card(Path(a.run), Path(a.dest), a.name, a.command))
    return 0


if __name__ == "__main__":
    sys.exit(main())
