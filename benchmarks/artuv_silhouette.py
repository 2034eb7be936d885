"""Can the ArtUV silhouette loss see the difference it is meant to see?  (issue 12)

For validation islands of a curated folder (10-iteration or converged Minimum Stretch input,
the artist UV as target, in the network's frame), the soft-silhouette L2 between input and target
at several raster resolutions, against the L1 between them (what the reconstruction term sees):

* ``blind``: share of islands whose input is visibly off (L1 above ``--visible``) but whose
  silhouette term is below 1e-3 of its largest value over the islands: the term gives them
  (almost) no gradient;
* ``spearman``: rank correlation of the silhouette term with the L1 over the islands;
* ``seconds``: wall time of the forward and backward pass over all islands (a ratio between
  resolutions measured in this run; nothing else should be running).

    python benchmarks/artuv_silhouette.py --data runs/final --init-from runs/final10 --n 400
"""
from __future__ import annotations

import argparse
import hashlib
import time

import numpy as np


def main(argv=None) -> int:
    import torch
    from scipy.stats import spearmanr

    from artuv_bench.models.artuv.data import collate, load_islands, split_train_val, to_graph
    from artuv_bench.models.artuv.losses import batch_silhouette

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", required=True)
    ap.add_argument("--init-from")
    ap.add_argument("--pool", default="scored")
    ap.add_argument("--frame", default="canonical")
    ap.add_argument("--n", type=int, default=400)
    ap.add_argument("--visible", type=float, default=0.02, help="L1 above which an input is visibly off")
    ap.add_argument("--resolutions", default="16,32,64,128")
    args = ap.parse_args(argv)
    torch.set_num_threads(1)

    isl = load_islands(args.data, pool=args.pool, init_from=args.init_from)
    _, val = split_train_val(isl, 0.1)
    val = sorted(val, key=lambda i: hashlib.sha256(i.island_id.encode()).hexdigest())[:args.n]
    graphs = [to_graph(i.V, i.F, i.uv_init, i.uv_artist, args.frame)[0] for i in val]
    l1 = np.array([float((g.uv0 - g.y).abs().sum(-1).mean()) for g in graphs])
    print(f"{len(graphs)} validation islands of {args.data} (pool {args.pool}, inputs from "
          f"{args.init_from or args.data}, frame {args.frame}); L1 input-target median {np.median(l1):.4f}, "
          f"{(l1 > args.visible).mean():.0%} above {args.visible}")
    print("| raster px | blind (visibly off, silhouette < 1e-3 of max) | spearman with L1 | seconds (fwd+bwd) |")
    print("|---:|---:|---:|---:|")
    for R in (int(r) for r in args.resolutions.split(",")):
        vals, t = [], 0.0
        for k in range(0, len(graphs), 16):
            b = collate(graphs[k:k + 16])
            faces = b.face.t()                    # torch-geometric offsets ``face`` per island
            fb = b.batch[faces[:, 0]]
            pred = b.uv0.clone().requires_grad_(True)
            t0 = time.perf_counter()
            s = batch_silhouette(pred, b.y, faces, b.batch, fb, b.num_graphs, R)
            s.sum().backward()
            t += time.perf_counter() - t0
            vals.append(s.detach().numpy())
        s = np.concatenate(vals)
        blind = float(((l1 > args.visible) & (s < 1e-3 * s.max())).sum() / max(1, (l1 > args.visible).sum()))
        print(f"| {R} | {blind:.1%} | {spearmanr(s, l1).statistic:.3f} | {t:.2f} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
