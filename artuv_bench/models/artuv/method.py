"""``artuv`` as a method: Minimum Stretch per chart, the network, a fold check, then the common packer.

Per chart of the given seams (artist seams on the artuv benchmark, a seam provider's
on fam): Blender's Minimum Stretch gives ``Q_i``; the network predicts ``Q_pred``;
if ``Q_pred`` folds (any face's UV winding flips, or a face collapses, or the chart
overlaps itself more than ``Q_i``) the chart falls back to ``Q_i``.  **Gate** (no ground
truth needed): the prediction is also refused when its scale-free distortion is worse
than ``Q_i``'s by more than ``gate_tolerance`` (relative; default 0, chosen on validation islands:
see docs/models.md), and charts with
fewer than ``min_vertices`` vertices (default 5, the curation's fragment cut: the
network never saw smaller islands) keep ``Q_i`` without being predicted.  Charts over ``max_vertices`` (default 2000, four times the
largest training island) keep ``Q_i`` too, and so do charts whose Minimum Stretch
corners do not give one UV per chart vertex (Blender cut a non-disk chart its own
way) or collapse (out of the training distribution, and
the attention is quadratic).  The counts are reported per mesh as run metrics
(``artuv_refined_charts``, ``artuv_fallback_charts`` (folds), ``artuv_gated_charts``
(distortion), ``artuv_small_charts``, ``artuv_skipped_charts``), and per chart in the saved
UVs (``_uv/<mesh>.npz``: ``chart_branch``, ``chart_vertices``, in ``split_charts`` order).
The network is loaded when the method is made (torch import and weights: a few
seconds, recorded per mesh as the run metric ``load_seconds``), so ``runtime_s`` is
Minimum Stretch plus inference, as a tool's start-up is not in its runtime either.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from ...geometry import signed_areas_2d
from ...methods import BUILTIN, MethodError

DEFAULT_WEIGHTS = Path(__file__).resolve().parent.parent.parent / "data" / "models" / "artuv-small.pt"


def predict_charts(net, charts: list[tuple[np.ndarray, np.ndarray, np.ndarray]], batch_size: int = 32,
                   device: str = "cpu") -> list[np.ndarray]:
    """``Q_pred`` for ``charts = [(V, F, Q_i), ...]``, at ``Q_i``'s place, scale and winding.

    A network of the ``input`` frame answers in ``Q_i``'s orientation; one of the ``canonical``
    frame answers in the orientation it predicts (the artist's, up to a quarter turn), which is
    kept: that orientation is part of the prediction.
    """
    import torch

    from .data import collate, to_graph
    from .features import uncanonical_uv

    frame = getattr(getattr(net, "cfg", None), "frame", "input")
    out: list[np.ndarray] = []
    with torch.no_grad():
        for i in range(0, len(charts), batch_size):
            built = [to_graph(V, F, Q, frame=frame) for V, F, Q in charts[i:i + batch_size]]
            b = collate([g for g, _ in built]).to(device)
            pred = net(b).double().cpu().numpy()
            for k, (_, f) in enumerate(built):
                p = pred[int(b.ptr[k]):int(b.ptr[k + 1])]
                out.append(uncanonical_uv(p, f.uv_center, f.uv_scale, f.mirrored))
    return out


def folds(uv: np.ndarray, F: np.ndarray, reference: np.ndarray) -> bool:
    """True when ``uv`` folds where ``reference`` does not.

    Locally: a face has the opposite winding of the same face in ``reference``, or collapses.
    Globally: the chart overlaps itself in more triangle pairs than ``reference`` does, or over a
    larger share of its area (a chart can fold over itself with every face keeping its winding).
    """
    from ...geometry.overlap import overlapping_pairs

    a, r = signed_areas_2d(uv, F), signed_areas_2d(reference, F)
    scale = np.abs(a).mean() if len(a) else 0.0
    if len(a) and (not np.isfinite(a).all() or scale <= 0 or np.any(a * np.sign(r) <= 1e-9 * scale)):
        return True
    pi, _, pa = overlapping_pairs(uv, F)
    ri, _, ra = overlapping_pairs(reference, F)
    if len(pi) > len(ri):
        return True
    # no new overlap either: the overlapped area, relative to the chart's area, may not grow
    rel_pred = float(pa.sum()) / max(float(np.abs(a).sum()), 1e-300)
    rel_ref = float(ra.sum()) / max(float(np.abs(r).sum()), 1e-300)
    return rel_pred > rel_ref * (1 + 1e-6) + 1e-12


def gate(V: np.ndarray, F: np.ndarray, pred: np.ndarray, init: np.ndarray, tolerance: float) -> str:
    """Which branch a chart takes: ``"refined"``, ``"fallback"`` (folds or new overlap) or ``"gated"``
    (scale-free distortion above the initialisation's by more than ``tolerance``, relative)."""
    if folds(pred, F, init):
        return "fallback"
    from ...metrics.distortion import layout_distortion_scale_free as d

    d_pred, d_init = d(V, F, pred), d(V, F, init)
    if not np.isfinite(d_pred) or d_pred > d_init * (1.0 + tolerance) + 1e-12:
        return "gated"
    return "refined"


class ArtUV:
    info = BUILTIN["artuv"]

    def __init__(self, weights: str | None = None, max_vertices: int = 2000, iterations: int = 10,
                 threads: int = 0, min_vertices: int = 5, gate_tolerance: float = 0.0):
        import time

        self.weights = str(weights or DEFAULT_WEIGHTS)
        self.max_vertices, self.iterations, self.threads = int(max_vertices), int(iterations), int(threads)
        self.min_vertices, self.gate_tolerance = int(min_vertices), float(gate_tolerance)
        t0 = time.perf_counter()
        self.net = self._net()         # loaded once, before the timed unwrap (like a tool's start-up)
        self.load_seconds = time.perf_counter() - t0
        self.stats: dict[str, float] = {}
        self.per_chart: dict[str, np.ndarray] = {}

    def _net(self):
        from ..checkpoint import CheckpointError
        from .train import model_from_checkpoint

        if self.threads:
            import torch
            torch.set_num_threads(self.threads)
        try:
            net, _ = model_from_checkpoint(self.weights)
        except CheckpointError as exc:
            raise MethodError("bad_checkpoint", str(exc)) from None
        return net

    def unwrap(self, mesh, seams=None):
        from ...geometry import weld
        from ...methods.blender_methods import MinStretch, compact
        from ...geometry.charts import split_charts

        if seams is None:
            raise MethodError("needs_seams", "artuv refines given charts; pass seams (or a seam provider on fam)")
        init_method = MinStretch(iterations=self.iterations)
        init = init_method.unwrap(mesh, seams)
        charts = split_charts(mesh, np.asarray(seams, dtype=np.int64).reshape(-1, 2))
        corner = init.UV[init.FUV]                         # (m, 3, 2) Blender's corner UVs
        q_init, todo = [], []
        branch_of = ["skipped"] * len(charts)
        for k, ch in enumerate(charts):
            q = np.zeros((len(ch.V), 2))
            c = corner[ch.faces]
            q[ch.F.reshape(-1)] = c.reshape(-1, 2)
            q_init.append(q)
            size = float(np.ptp(c.reshape(-1, 2), axis=0).max()) if len(c) else 0.0
            # Blender's islands must match the chart (one UV per chart vertex) and not be collapsed;
            # otherwise (a non-disk chart Blender cut its own way) the chart keeps Blender's corners
            consistent = size > 0 and np.abs(q[ch.F] - c).max() <= 1e-9 * size
            if consistent and len(ch.V) < self.min_vertices and len(ch.F) > 0:
                branch_of[k] = "small"
            elif consistent and 3 <= len(ch.V) <= self.max_vertices and len(ch.F) > 0:
                todo.append(k)
        preds = predict_charts(self.net, [(charts[k].V, charts[k].F, q_init[k]) for k in todo])
        chart_corners = [corner[ch.faces] for ch in charts]
        for k, p in zip(todo, preds):
            branch_of[k] = gate(charts[k].V, charts[k].F, p, q_init[k], self.gate_tolerance)
            if branch_of[k] == "refined":
                chart_corners[k] = p[charts[k].F]
        # the counts per branch are the run metrics: derived from the per-chart record
        self.stats = {f"artuv_{b}_charts": float(branch_of.count(b))
                      for b in ("refined", "fallback", "gated", "small", "skipped")}
        self.stats.update(init_method.stats)   # the initialisation's chart check (blender_charts_*)
        # per chart (in the order of charts.split_charts of the given seams), saved with the UVs
        self.per_chart = {"branch": np.array(branch_of, dtype="U8"),
                          "vertices": np.array([len(ch.V) for ch in charts], dtype=np.int64),
                          "init_failed": init_method.per_chart.get("failed", np.zeros(0, dtype="U12"))}
        # charts side by side (the common packer repacks them), then shared UV vertices per (vertex, UV)
        out = np.zeros_like(corner)
        x = 0.0
        for ch, c in zip(charts, chart_corners):
            flat = c.reshape(-1, 2)
            lo = flat.min(axis=0) if len(flat) else np.zeros(2)
            out[ch.faces] = c - lo + [x, 0.0]
            x += (float(np.ptp(flat[:, 0])) if len(flat) else 0.0) + 0.02
        index, _ = weld(mesh.V)
        return compact(mesh, index[mesh.F], out)
