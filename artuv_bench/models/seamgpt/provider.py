"""The ``seamgpt`` seam provider: a trained SeamGPT writes seam tokens, decoded onto the mesh.

``SeamGPTProvider(weights=None, temperature=0.7, top_k=50, max_len=None, seed=0, threads=0)``
follows :class:`artuv_bench.evaluation.seam_providers.SeamProvider`:

1. the mesh is welded (:func:`artuv_bench.io.loaders.weld`) and normalised into the unit cube
   (:func:`tokens.normalize`), the frame the model was trained in;
2. the condition is sampled on it (:func:`model.sample_condition` with the checkpoint's point
   counts, ``numpy.random.default_rng(seed)``: the same points on every call);
3. :meth:`model.SeamGPT.generate` writes at most ``max_len`` tokens (default: the checkpoint's
   ``max_len``, 4096 for ``small``).  Default decoding: low-temperature sampling
   (``temperature=0.7``, ``top_k=50``) from ``seed`` (the same tokens on every call).  Greedy
   (``temperature=0``) is available but the packaged small model degenerates under it: on all 20
   validation objects tried its argmax writes coordinate 0 over and over (no seam survives the
   decoding), so the default samples;
4. :func:`tokens.detokenize` snaps the segments onto mesh edges (``repair=False``): ``seams``
   returns what the model wrote.  The provider is registered ``repaired=True``, so
   :func:`artuv_bench.evaluation.seam_providers.provide` / :func:`~artuv_bench.evaluation.seam_providers.seams_of` (what the worker calls)
   repair the cut (:func:`artuv_bench.geometry.cutgraph.repair_cuts`) once, so every chart is a disk --
   also when the model writes no seam at all (closed charts are then cut open by the repair).

Seams are ``(s, 2) int64`` welded vertex ids.  The protocol returns seams only, so the generation
of the last call is described in ``provider.last_stats`` (tokens generated, whether EOS was
reached, segments parsed, seam edges decoded, seconds) and every call's in ``provider.stats``.

Weights: ``weights`` (a ``model.pt`` or ``last.pt`` of ``artuv-bench train seamgpt``), default the
packaged ``artuv_bench/data/models/seamgpt-small.pt`` (see ``seamgpt-small.md`` beside it).  A
missing default is a ``FileNotFoundError`` (``get_provider`` turns it into
``MethodError("provider_unavailable")``); a bad file is a
:class:`~artuv_bench.models.checkpoint.CheckpointError` (:func:`model_from_checkpoint`).
"""
from __future__ import annotations

import time
from importlib import resources
from pathlib import Path

import numpy as np

from ...geometry.mesh import Mesh
from ...evaluation.seam_providers import PROVIDERS, ProviderInfo
from ...io.store import sha256_file
from .weights import model_from_checkpoint

__all__ = ["SeamGPTProvider", "default_weights", "model_from_checkpoint"]


def default_weights() -> Path:
    """The packaged small checkpoint (it may not exist in a checkout that has not trained it)."""
    return Path(str(resources.files("artuv_bench.data").joinpath("models", "seamgpt-small.pt")))


class SeamGPTProvider:
    """Seams from a SeamGPT checkpoint, as decoded; :func:`artuv_bench.evaluation.seam_providers.seams_of` repairs them (module docstring)."""

    def __init__(self, weights: str | Path | None = None, temperature: float = 0.7, top_k: int | None = 50,
                 max_len: int | None = None, seed: int = 0, threads: int = 0, device: str = "cpu") -> None:
        import torch

        path = Path(weights) if weights else default_weights()
        if not path.exists():
            raise FileNotFoundError(f"SeamGPT checkpoint {path} not found: train one with `artuv-bench train "
                                    "seamgpt` and pass weights=RUN/model.pt (or install the packaged model)")
        if threads:
            torch.set_num_threads(int(threads))
        self.net, state = model_from_checkpoint(path, map_location=device)
        self.net.to(device)
        self.device = device
        self.cfg = self.net.cfg
        self.weights = path
        self.temperature = float(temperature)
        self.top_k = None if top_k in (None, 0) else int(top_k)
        self.max_len = self.cfg.max_len if max_len is None else int(max_len)
        if not 2 <= self.max_len <= self.cfg.max_len:
            raise ValueError(f"max_len must be in [2, {self.cfg.max_len}]")
        self.seed = int(seed)
        self.stats: list[dict] = []
        self.last_stats: dict = {}
        base = PROVIDERS["seamgpt"]
        name = state.get("model_name", "custom")
        decoding = "greedy" if self.temperature <= 0 else \
            f"T{self.temperature:g}" + (f"-k{self.top_k}" if self.top_k else "") + f"-s{self.seed}"
        version = f"{name}-{sha256_file(path)[:10]}-step{int(state.get('step', 0))}-{decoding}-L{self.max_len}"
        self.info = ProviderInfo(base.name, version, base.reference, base.description, base.loader, base.repaired)

    def condition(self, mesh: Mesh) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(points (N, 7) float32, welded normalised V, welded F)`` of ``mesh``, as in training."""
        from ...geometry import weld
        from .model import sample_condition
        from .tokens import normalize

        index, W = weld(np.asarray(mesh.V, dtype=np.float64))
        Fw = index[np.asarray(mesh.F, dtype=np.int64).reshape(-1, 3)]
        Wn = normalize(W)[0]
        points = sample_condition(Wn, Fw, self.cfg.n_vertex_points, self.cfg.n_edge_points,
                                  np.random.default_rng(self.seed))
        return points, Wn, Fw

    def tokens(self, mesh: Mesh) -> np.ndarray:
        """The generated token sequence ``[SOS, ..., EOS]`` for ``mesh`` (``int64``)."""
        import torch

        points, _, _ = self.condition(mesh)
        with torch.inference_mode():
            out = self.net.generate(torch.from_numpy(points)[None].to(self.device), max_len=self.max_len,
                                    temperature=self.temperature, top_k=self.top_k, seed=self.seed)
        return out[0].cpu().numpy().astype(np.int64)

    def seams(self, mesh: Mesh) -> np.ndarray:
        from .tokens import EOS, detokenize, parse

        t0 = time.perf_counter()
        if len(mesh.F) == 0:
            self.last_stats = {"tokens": 0, "eos": False, "segments": 0, "seams_decoded": 0,
                               "seconds_generate": 0.0, "seconds": 0.0}
            self.stats.append(self.last_stats)
            return np.zeros((0, 2), np.int64)
        tok = self.tokens(mesh)
        t_gen = time.perf_counter() - t0
        seams = detokenize(tok, mesh.V, mesh.F, repair=False)
        self.last_stats = {"tokens": int(len(tok)), "eos": bool((tok == EOS).any()),
                           "segments": int(len(parse(tok))), "seams_decoded": int(len(seams)),
                           "seconds_generate": t_gen, "seconds": time.perf_counter() - t0}
        self.stats.append(self.last_stats)
        return seams
