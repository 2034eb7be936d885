"""Every ArtUV training run on one validation set (issue 12: the pool mix and the ablations).

Runs trained on different pools validate on their own pool's islands; to compare them, this
evaluates each run's ``model.pt`` on one fixed set: the validation objects' islands of
``--data`` (pool ``--pool``, inputs from ``--init-from``), at most ``--n`` by hash of id.
Per run: the losses of the network and of its initialisation, and the shares of islands it
brings closer to the artist UV (``better``) or further (``worse``) by more than 1% in L1.

    python benchmarks/artuv_validation.py runs/t10-* --data runs/final --init-from runs/final10
"""
from __future__ import annotations

import argparse
import hashlib
import json
from pathlib import Path


def main(argv=None) -> int:
    import torch

    from artuv_bench.models.artuv.data import load_islands, split_train_val, to_graph
    from artuv_bench.models.artuv.train import _evaluate, model_from_checkpoint

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("runs", nargs="+")
    ap.add_argument("--data", required=True)
    ap.add_argument("--init-from")
    ap.add_argument("--pool", default="scored")
    ap.add_argument("--n", type=int, default=1000)
    ap.add_argument("--json", help="write the rows here too")
    args = ap.parse_args(argv)
    torch.set_num_threads(1)
    isl = load_islands(args.data, pool=args.pool, init_from=args.init_from)
    _, val = split_train_val(isl, 0.1)
    val = sorted(sorted(val, key=lambda i: hashlib.sha256(i.island_id.encode()).hexdigest())[:args.n],
                 key=lambda i: i.island_id)
    graphs: dict[str, list] = {}
    rows = []
    print(f"{len(val)} validation islands from {len({i.object_sha256 for i in val})} objects of {args.data} "
          f"(pool {args.pool}, inputs from {args.init_from or args.data})")
    print("| run | steps | pool | frame | weights (recon, silhouette, distortion, overlap) | val recon, network / init "
          "| silhouette | distortion | better / worse |")
    print("|---|---:|---|---|---|---|---|---|---|")
    for run in args.runs:
        p = Path(run) / "model.pt"
        if not p.is_file():
            continue
        net, state = model_from_checkpoint(p)
        cfg = net.cfg
        if cfg.frame not in graphs:
            graphs[cfg.frame] = [to_graph(i.V, i.F, i.uv_init, i.uv_artist, cfg.frame)[0] for i in val]
        v = _evaluate(net, graphs[cfg.frame], cfg, "cpu")
        info = json.loads((Path(run) / "run.json").read_text()) if (Path(run) / "run.json").is_file() else {}
        pool = info.get("train", {}).get("pool", "?")
        w = f"{cfg.w_recon:.3g}, {cfg.w_silhouette:.3g}, {cfg.w_distortion:.3g}, {cfg.w_overlap:.3g}"
        rows.append({"run": Path(run).name, "steps": state.get("step"), "pool": pool, "frame": cfg.frame,
                     "weights": w, **v})
        print(f"| {Path(run).name} | {state.get('step')} | {pool} | {cfg.frame} | {w} | {v['recon']:.5f} / "
              f"{v['init_recon']:.5f} | {v['silhouette']:.5f} / {v['init_silhouette']:.5f} | "
              f"{v['distortion']:.4f} / {v['init_distortion']:.4f} | {v['better']:.1%} / {v['worse']:.1%} |",
              flush=True)
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
