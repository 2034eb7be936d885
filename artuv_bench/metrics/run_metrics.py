"""Metrics the evaluation measures itself, beside the layout metrics of :data:`artuv_bench.metrics.METRICS`:
run metrics (times, memory, a method's declared stats), the artist-similarity proxies and the seam
providers' scores.  One registry of every metric name is :data:`artuv_bench.metrics.ALL_METRICS`.
"""
from __future__ import annotations

from .definitions import MetricInfo

#: metrics measured by the evaluation itself (beside :data:`METRICS`)
RUN_METRICS: dict[str, MetricInfo] = {m.name: m for m in [
    MetricInfo("runtime_s", False, "s", "wall time of the method's unwrap call (seams excluded)", "run"),
    MetricInfo("seam_seconds", False, "s", "wall time of the seam provider (full protocol, seam-needing methods)", "run"),
    MetricInfo("load_seconds", False, "s", "a model method's start-up (torch import, weights) before the timed "
               "unwrap, from the method's load_seconds; not part of runtime_s", "run"),
    MetricInfo("runtime_total_s", False, "s", "runtime_s + seam_seconds: the whole pipeline of a method that "
               "needs a seam provider to cut its charts (equal to runtime_s otherwise)", "run"),
    MetricInfo("peak_memory_mb", False, "MB", "peak resident memory of the worker process", "run"),
    MetricInfo("pack_seconds", False, "s", "wall time of the common packer", "run"),
    MetricInfo("metrics_seconds", False, "s", "wall time of computing the metrics", "run"),
    MetricInfo("utilization_as_returned", True, "%", "utilization of the UVs as the method returned them", "packing"),
    MetricInfo("artuv_refined_charts", True, "", "charts the ArtUV network refined (its prediction kept)", "run"),
    MetricInfo("artuv_fallback_charts", False, "", "charts where the ArtUV prediction folded and the Minimum "
               "Stretch initialisation was kept", "run"),
    MetricInfo("artuv_gated_charts", False, "", "charts where the ArtUV prediction was more distorted than the "
               "initialisation (scale-free, beyond the gate's tolerance) and the initialisation was kept", "run"),
    MetricInfo("artuv_small_charts", False, "", "charts below the ArtUV training's minimum size (initialisation "
               "kept, not predicted)", "run"),
    MetricInfo("artuv_skipped_charts", False, "", "charts over the ArtUV size limit (initialisation kept)", "run"),
    MetricInfo("uvatlas_charts", False, "", "UVAtlas: charts it reports", "run"),
    MetricInfo("uvatlas_max_stretch", False, "", "UVAtlas: the largest chart stretch it reports (its own measure, "
               "in [0, 1])", "run"),
    MetricInfo("partuv_charts", False, "", "PartUV: charts of its layout", "run"),
    MetricInfo("partuv_parts", False, "", "PartUV: parts of the hierarchy it charted separately", "run"),
    MetricInfo("partuv_dropped_faces", False, "", "PartUV: faces it left out (zero area; given their vertices' "
               "UVs)", "run"),
    MetricInfo("partuv_distortion", False, "", "PartUV: its own distortion measure of the layout", "run"),
    MetricInfo("blender_charts", False, "", "Blender methods: charts of the layout (given seams, or the ones "
               "Smart Project cut)", "run"),
    MetricInfo("blender_charts_retried", False, "", "Blender methods: charts that came back broken (NaN, collapsed, "
               "folded over 1% of their area, or cut by the solver) and were unwrapped again", "run"),
    MetricInfo("blender_charts_failed", False, "", "Blender methods: charts still broken after the retry (kept as "
               "Blender left them; their reasons are saved per chart with the UVs)", "run"),
    MetricInfo("seam_precision", True, "", "seam providers: share of the provider's seam edges within the "
               "tolerance (1% of the bounding-box diagonal, along edges) of an artist seam", "seams"),
    MetricInfo("seam_recall", True, "", "seam providers: share of the artist's seam edges within the tolerance "
               "of a provider seam", "seams"),
    MetricInfo("seam_f1", True, "", "seam providers: harmonic mean of seam_precision and seam_recall", "seams"),
    MetricInfo("seam_f1_exact", True, "", "seam providers: seam_f1 at tolerance 0 (the same edges)", "seams"),
    MetricInfo("charts", False, "", "seam providers: charts of the provider's cut", "seams"),
    MetricInfo("charts_artist", False, "", "seam providers: charts of the artist's islands", "seams"),
    MetricInfo("all_disks", True, "", "seam providers: 1 when every chart of the cut is a disk", "seams"),
    MetricInfo("artist_all_disks", True, "", "seam providers: 1 when every artist island is a disk", "seams"),
    MetricInfo("ssim_artist", True, "", "proxy: mean over charts of the SSIM between the aligned silhouette of "
               "the method's chart and the artist's (given-seams protocol, seam-respecting methods only)", "neatness"),
    MetricInfo("ssim_artist_oriented", True, "", "orientation-aware proxy: as ssim_artist, but the method's chart "
               "keeps the orientation it was returned in, up to a quarter turn (and mirroring): an island "
               "turned by any other angle than the artist's scores lower", "neatness"),
    MetricInfo("ssim_artist_placed", True, "", "orientation-aware proxy, strict: as ssim_artist with only "
               "translation, uniform scale and mirroring removed (no turn at all, not even a quarter)", "neatness"),
    MetricInfo("l1_artist", False, "", "proxy: mean over charts of the aligned L1 to the artist UV", "neatness"),
]}
