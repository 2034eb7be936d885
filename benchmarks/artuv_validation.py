"""Every ArtUV training run on one validation set (issue 12: the pool mix and the ablations).

Runs trained on different pools validate on their own pool's islands; to compare them, this
evaluates each run's ``model.pt`` on one fixed set: the validation objects' islands of
``--data`` (pool ``--pool``, inputs from ``--init-from``), at most ``--n`` by hash of id.
Per run: the losses of the network and of its initialisation, and the shares of islands it
brings closer to the artist UV (``better``) or further (``worse``) by more than 1% in L1.
With ``--gate``, per gate tolerance (the method's no-ground-truth check, ``models.artuv.method.gate``):
the share of islands whose prediction the gate would keep, and among those the better / worse
shares, so the tolerance is chosen on validation islands, never on a test split.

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
    ap.add_argument("--gate", default="", help="gate tolerances to try, e.g. 0,0.05,0.1,0.25")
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
        if args.gate:
            rows[-1]["gate"] = gate_table(net, graphs[cfg.frame], val, [float(t) for t in args.gate.split(",")])
            for g in rows[-1]["gate"]:
                print(f"|   gate tolerance {g['tolerance']:g} | | | | | kept {g['kept']:.1%} | "
                      f"better {g['better']:.1%} | worse {g['worse']:.1%} | mean L1 change {g['l1_change']:+.5f} |",
                      flush=True)
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=2))
    return 0


def gate_table(net, graphs, islands, tolerances):
    """Per tolerance: the share of islands the gate keeps and, over all islands (a kept prediction
    replaces the input, a refused one leaves it), the better / worse shares and the mean L1 change."""
    import numpy as np
    import torch

    from artuv_bench.models.artuv.data import collate
    from artuv_bench.models.artuv.method import gate
    from artuv_bench.models.artuv.train import BETTER_MARGIN

    preds = []
    with torch.no_grad():
        for k in range(0, len(graphs), 32):
            b = collate(graphs[k:k + 32])
            p = net(b).double().numpy()
            preds += [p[int(b.ptr[i]):int(b.ptr[i + 1])] for i in range(b.num_graphs)]
    out = []
    for tol in tolerances:
        kept = better = worse = 0
        change = 0.0
        for g, isl, p in zip(graphs, islands, preds):
            q, y = g.uv0.double().numpy(), g.y.double().numpy()
            e0 = np.abs(q - y).sum(axis=1).mean()
            if gate(isl.V, isl.F, p, q, tol) != "refined":
                continue
            kept += 1
            e1 = np.abs(p - y).sum(axis=1).mean()
            better += e1 < e0 * (1 - BETTER_MARGIN)
            worse += e1 > e0 * (1 + BETTER_MARGIN)
            change += e1 - e0
        n = max(1, len(graphs))
        out.append({"tolerance": tol, "kept": kept / n, "better": better / n, "worse": worse / n,
                    "l1_change": change / n})
    return out


if __name__ == "__main__":
    raise SystemExit(main())
