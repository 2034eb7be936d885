"""ArtUV network speed on the CPU: inference per island of 500 vertices, and one training step.

    python benchmarks/bench_artuv.py [--weights PATH] [--threads N] [--write docs/performance.md]

Inference is timed two ways: the network's forward pass alone, and the whole per-chart path
of the ``artuv`` method (features with libigl, the forward pass, mapping back), both on one
island of 500 vertices (a bent 25 x 20 grid), median of repeated runs after a warm-up.  The
Minimum Stretch initialisation is Blender's and is not part of either figure.  The training
step is one forward + backward + AdamW step on a batch of 16 islands of the training set's
median size (50 vertices), with the small config.
"""
from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from artuv_bench.publish.perfdoc import publish  # noqa: E402


def grid_island(nx: int, ny: int, bend: float = 0.4):
    xs, ys = np.meshgrid(np.linspace(0, 1, nx), np.linspace(0, 1, ny))
    V = np.column_stack([xs.ravel(), ys.ravel(), bend * np.sin(3 * xs.ravel())])
    F = []
    for i in range(ny - 1):
        for j in range(nx - 1):
            a, b, c, d = i * nx + j, i * nx + j + 1, (i + 1) * nx + j, (i + 1) * nx + j + 1
            F += [[a, b, d], [a, d, c]]
    return V, np.array(F), V[:, :2] * [1.1, 0.9]


def timed(fn, repeats: int) -> float:
    fn()
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def main() -> int:
    import torch

    from artuv_bench.models.artuv.data import collate, to_graph
    from artuv_bench.models.artuv.losses import batch_losses
    from artuv_bench.models.artuv.method import DEFAULT_WEIGHTS, predict_charts
    from artuv_bench.models.artuv.model import ArtUVConfig, ArtUVNet
    from artuv_bench.models.artuv.train import model_from_checkpoint

    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--weights", default=str(DEFAULT_WEIGHTS))
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--repeats", type=int, default=20)
    ap.add_argument("--write", help="rewrite this section of docs/performance.md")
    args = ap.parse_args()
    torch.set_num_threads(args.threads)

    if Path(args.weights).is_file():
        net, _ = model_from_checkpoint(args.weights)
        source = f"weights {Path(args.weights).name}"
    else:
        net = ArtUVNet(ArtUVConfig.small()).eval()
        source = "untrained small config (no weights found)"
    V, F, Q = grid_island(25, 20)
    g = collate([to_graph(V, F, Q)[0]])
    with torch.no_grad():
        fwd = timed(lambda: net(g), args.repeats)
    path = timed(lambda: predict_charts(net, [(V, F, Q)]), args.repeats)

    cfg = ArtUVConfig.small()
    train_net = ArtUVNet(cfg)
    opt = torch.optim.AdamW(train_net.parameters(), lr=1e-3)
    islands = [grid_island(10, 5, 0.1 * k) for k in range(16)]
    batch = collate([to_graph(V_, F_, Q_, Q_ @ np.array([[1.0, 0.1], [0.0, 1.0]]))[0] for V_, F_, Q_ in islands])

    def step():
        out = batch_losses(train_net(batch), batch, cfg)
        opt.zero_grad()
        out["total"].backward()
        opt.step()
    step_s = timed(step, max(5, args.repeats // 2))
    import os
    load = os.getloadavg()[0]
    body = "\n".join([
        f"ArtUV `small` on the CPU ({args.threads} torch thread(s)), {source}; median of {args.repeats} runs; "
        f"load average {load:.1f} on {os.cpu_count()} cores during the run (other jobs inflate these times).", "",
        "| what | time |", "|---|---:|",
        f"| network forward, one island of 500 vertices | {1000 * fwd:.1f} ms |",
        f"| per-chart path of the `artuv` method (features + forward + back to the chart's frame), 500 vertices "
        f"| {1000 * path:.1f} ms |",
        f"| one training step, 16 islands of 50 vertices (forward, 4 losses, backward, AdamW) | {1000 * step_s:.0f} ms |",
        "", f"- Aim: under 100 ms per island: {'met' if path < 0.1 else 'missed'} "
        f"({1000 * path:.1f} ms for the whole per-chart path).",
        "- The Minimum Stretch initialisation (Blender) and the common packer come on top; the evaluation "
        "records the whole method's time as `runtime_s`."])
    publish(args.write, "artuv", "ArtUV network (inference and training step)", body,
            f"`python benchmarks/bench_artuv.py --threads {args.threads}`")
    return 0


if __name__ == "__main__":
    sys.exit(main())
