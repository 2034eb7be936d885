"""Chart parameterizers used by curation: Blender's Minimum Stretch and libigl's SLIM.

``unwrap_chart(V, F, backend, iterations, tolerance=...) -> ChartUV``; failures raise
:class:`UnwrapError` with a stable reason, including the ones Blender reports
only as a console warning.

Convergence.  Both backends minimise the symmetric Dirichlet energy (SLIM).  With
``tolerance == 0`` the solver runs exactly ``iterations`` iterations (Blender's
default is 10, which is often far from converged).  With ``tolerance > 0`` it runs
in rounds of ``first_round, 2 first_round, 4 first_round, ...`` total iterations, never
more than ``iterations`` (the budget), and stops after the first round whose energy
changed by at most ``tolerance`` relative to the round before.  The energy is
:func:`sd_energy`, the scale-free symmetric Dirichlet energy (4 = isometric), so
Blender's arbitrary output scale does not enter it.  Blender's operator cannot be
warm-started, so each Blender round is a fresh solve with more iterations (a round
of ``k`` costs ``k`` iterations: total work at most twice the last round); libigl's
SLIM continues from the previous round.  A chart still changing when the budget
is spent raises :class:`NotConverged`, which carries the layout reached.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from ..errors import UnwrapError
from ..geometry import UV_COLLAPSED_EXTENT, signed_areas_2d



@dataclass
class ChartUV:
    uv: np.ndarray          # (n, 2) float64, one UV per chart vertex
    call_seconds: float     # time inside the backend's own solve calls (all rounds)
    iterations: int = 0     # solver iterations of the returned layout
    energy: float = float("nan")      # sd_energy of the returned layout
    rel_change: float = float("nan")  # relative energy change of the last round (NaN: one round)
    converged: bool = False           # the stopping rule was met (False for a fixed budget)
    rounds: list = field(default_factory=list)  # (iterations, energy) per round


class NotConverged(UnwrapError):
    """The budget was spent while the energy still changed by more than the tolerance."""

    def __init__(self, result: ChartUV, tolerance: float) -> None:
        super().__init__("unwrap_not_converged",
                         f"energy still changed by {result.rel_change:.2e} (> {tolerance:g}) after "
                         f"{result.iterations} iterations")
        self.result = result


BACKENDS = ("blender", "slim")


def sd_energy(V: np.ndarray, F: np.ndarray, uv: np.ndarray, frames: tuple | None = None) -> float:
    """Area-weighted symmetric Dirichlet energy at the best global UV scale (>= 4; 4 = isometric).

    With ``A = sum_f a_f (s1^2 + s2^2)`` and ``B = sum_f a_f (s1^-2 + s2^-2)`` (``a_f`` the 3D
    area, ``s`` the singular values of the face Jacobian), scaling the UV by ``t`` gives
    ``(t^2 A + B / t^2) / sum a_f``, smallest at ``t^4 = B / A``: ``2 sqrt(A B) / sum a_f``.
    A UV-degenerate face (``s2 = 0``) makes it infinite; 3D-degenerate faces do not count.
    ``frames``: :func:`~artuv_bench.metrics.jacobian.triangle_frames` of ``V[F]`` (the 3D half, the
    same for every layout of the chart), when the caller has it; the value is the same bits.
    """
    from ..metrics.jacobian import triangle_frames

    return sd_energies([(V, F)], [uv], [triangle_frames(V[F]) if frames is None else frames])[0]


def sd_energies(charts: list, uvs: list, frames: list) -> list[float]:
    """``[sd_energy(V, F, uv, fr) for (V, F), uv, fr in zip(charts, uvs, frames)]``, bit for bit, with
    the per-face arithmetic done once over all the charts' faces (every value of it is per face) and
    only the sums per chart, over the same values in the same order."""
    from ..metrics.jacobian import face_jacobians, singular_values

    if not charts:
        return []
    U = np.concatenate([uv[F] for (_V, F), uv in zip(charts, uvs)])
    fr = tuple(np.concatenate(parts) for parts in zip(*frames))
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        J, valid = face_jacobians(None, U, fr)
        s1, s2, _ = singular_values(J)
        a = 0.5 * fr[3]
        up = a * (s1 ** 2 + s2 ** 2)
        down = a * (s1 ** -2.0 + s2 ** -2.0)
    # each chart's sums run over its valid faces, in order, as contiguous runs of the valid faces of
    # all charts: a row of a (3, n) array summed along the row is numpy's pairwise sum of that run,
    # the bits of ``a[lo:hi][v].sum()`` (a gathered or a 3-d layout would be summed in another order)
    at = np.r_[0, np.cumsum(valid)][np.r_[0, np.cumsum([len(F) for _V, F in charts])]]
    sums = np.stack([a[valid], up[valid], down[valid]])
    flat_uv = np.r_[0, np.cumsum(s2[valid] <= 0)][at]  # UV-degenerate valid faces before each chart
    out = []
    with np.errstate(invalid="ignore", over="ignore"):
        for lo, hi, bad in zip(at[:-1].tolist(), at[1:].tolist(), (flat_uv[1:] > flat_uv[:-1]).tolist()):
            if lo == hi:
                out.append(float("nan"))
                continue
            total, A, B = sums[:, lo:hi].sum(axis=1).tolist()
            if total <= 0:
                out.append(float("nan"))
            elif bad:
                out.append(float("inf"))
            else:
                out.append(2.0 * np.sqrt(A * B) / total)
    return out


def check_uv(uv: np.ndarray, F: np.ndarray, backend: str) -> np.ndarray:
    """Refuse results that are not a layout: NaN/Inf, collapsed, or every face flat."""
    if not np.isfinite(uv).all():
        raise UnwrapError(f"{backend}_nan", "the solver returned NaN or Inf UVs")
    extent = np.ptp(uv, axis=0) if len(uv) else np.zeros(2)
    if extent.min() <= UV_COLLAPSED_EXTENT:
        raise UnwrapError(f"{backend}_failed", f"UVs collapsed (extent {extent.tolist()}): the unwrap did not run")
    if not np.any(np.abs(signed_areas_2d(uv, F)) > 0):
        raise UnwrapError(f"{backend}_failed", "every UV triangle has zero area")
    return uv


def check_uvs(uvs: list, faces: list, backend: str) -> list:
    """:func:`check_uv` of every layout ``uv (n_i, 2)`` of the charts ``F (m_i, 3)``: per chart ``None``
    (a layout) or the exception :func:`check_uv` raises.

    The charts with vertices and faces, whose faces index their own vertices, are checked in one
    pass over all of them.  Each test is per UV or per face, and each chart's reductions (all,
    min, max, any) are exact, so every chart gets the verdict of its own call, in its order, extent
    included.  The others are given to :func:`check_uv` one by one.
    """
    from ..geometry import faces_inside

    out: list = [None] * len(uvs)
    together = []
    faces = [np.asarray(F) for F in faces]
    inside = faces_inside(faces, [len(uv) if isinstance(uv, np.ndarray) and uv.ndim else 0 for uv in uvs])
    for k, (uv, F) in enumerate(zip(uvs, faces)):
        if inside[k] and uv.dtype == np.float64 and uv.ndim == 2:
            together.append(k)
            continue
        try:
            check_uv(uv, F, backend)
        except Exception as exc:  # noqa: BLE001 (returned, for the caller to record)
            out[k] = exc
    if not together:
        return out
    n = np.array([len(uvs[k]) for k in together], dtype=np.int64)
    m = np.array([len(faces[k]) for k in together], dtype=np.int64)
    at = np.r_[0, np.cumsum(n)]
    U = np.concatenate([uvs[k] for k in together])
    G = np.concatenate([faces[k] for k in together]) + np.repeat(at[:-1], m)[:, None]
    vs, fs = at[:-1], np.r_[0, np.cumsum(m)[:-1]]
    finite = np.logical_and.reduceat(np.isfinite(U).all(axis=1), vs).tolist()
    extent = np.maximum.reduceat(U, vs) - np.minimum.reduceat(U, vs)
    collapsed = (extent.min(axis=1) <= UV_COLLAPSED_EXTENT).tolist()
    with np.errstate(invalid="ignore", over="ignore"):
        some = np.logical_or.reduceat(np.abs(signed_areas_2d(U, G)) > 0, fs).tolist()
    for j, k in enumerate(together):
        if not finite[j]:
            out[k] = UnwrapError(f"{backend}_nan", "the solver returned NaN or Inf UVs")
        elif collapsed[j]:
            out[k] = UnwrapError(f"{backend}_failed",
                                 f"UVs collapsed (extent {extent[j].tolist()}): the unwrap did not run")
        elif not some[j]:
            out[k] = UnwrapError(f"{backend}_failed", "every UV triangle has zero area")
    return out


def schedule(iterations: int, tolerance: float, first_round: int = 10) -> list[int]:
    """Total iterations after each round: ``[iterations]`` for a fixed budget, else doubling."""
    iterations = int(iterations)
    if iterations < 1:
        raise ValueError(f"unwrap iterations must be at least 1, not {iterations}")
    if tolerance <= 0:
        return [iterations]
    out, k = [], max(1, min(int(first_round), iterations))
    while k < iterations:
        out.append(k)
        k *= 2
    return out + [iterations]


def relative_change(before: float, after: float) -> float:
    if not (np.isfinite(before) and np.isfinite(after)):
        return 0.0 if before == after else float("inf")
    return abs(before - after) / max(abs(after), 1e-300)


def unwrap_chart(V: np.ndarray, F: np.ndarray, backend: str = "blender", iterations: int = 10,
                 tolerance: float = 0.0, first_round: int = 10, frames: tuple | None = None,
                 defer_energy: bool = False) -> ChartUV:
    """Parameterize one disk-topology chart ``V (n,3)``, ``F (m,3)`` (module docstring: convergence).

    ``frames``: :func:`~artuv_bench.metrics.jacobian.triangle_frames` of ``V[F]`` when the caller has
    it (the curation computes a shard's in one call); each round's energy reuses it.
    ``defer_energy``: with a single round (``tolerance <= 0``) no energy is needed to stop, so none is
    computed (``energy`` NaN); the caller computes many at once (:func:`sd_energies`)."""
    if backend not in BACKENDS:
        raise ValueError(f"unknown unwrap backend {backend!r}; choose from {BACKENDS}")
    plan = schedule(iterations, tolerance, first_round)
    if backend == "blender":  # lazily, round by round: a converged chart stops the solves
        from .blender import minimum_stretch
        rounds = ((k, minimum_stretch(V, F, k)) for k in plan)
    else:
        from .slim import slim_rounds
        rounds = zip(plan, slim_rounds(V, F, plan))
    secs, history, res = 0.0, [], None
    for k, (uv, s) in rounds:
        secs += s
        uv = check_uv(uv, F, backend)
        if defer_energy and len(plan) == 1:
            energy = float("nan")
        else:
            if frames is None:  # computed once, for every round
                from ..metrics.jacobian import triangle_frames
                frames = triangle_frames(V[F])
            energy = sd_energy(V, F, uv, frames)
        change = relative_change(history[-1][1], energy) if history else float("nan")
        history.append((k, energy))
        res = ChartUV(uv, secs, k, energy, change, bool(tolerance > 0 and change <= tolerance), list(history))
        if res.converged:
            break
    if tolerance > 0 and not res.converged:
        raise NotConverged(res, tolerance)
    return res


def unwrap_each(charts: list[tuple[np.ndarray, np.ndarray]], backend: str = "blender", iterations: int = 10,
                tolerance: float = 0.0, first_round: int = 10, frames: list | None = None) -> tuple[list, list]:
    """:func:`unwrap_chart` of every chart ``(V, F)``, in order: ``(results, seconds)``, per chart a
    :class:`ChartUV` or the exception raised instead (a chart that fails does not stop the
    others), and the seconds it took.

    ``frames``: per chart its :func:`~artuv_bench.metrics.jacobian.triangle_frames` (or None).
    With a fixed budget (``tolerance <= 0``: one round) no energy decides anything, so the
    energies are computed at the end, for all charts at once (:func:`sd_energies`), and their
    time is shared by faces.  With Blender, the solves are then :func:`.blender.minimum_stretch_each`
    (one call per chart, in order) and the layouts are checked in one pass (:func:`check_uvs`),
    so that what Python does around Blender's calls is done once per shard, not once per chart;
    every result, reason and message is the one :func:`unwrap_chart` gives, bit for bit.
    """
    frames = [None] * len(charts) if frames is None else frames
    one_round = tolerance <= 0
    if backend == "blender" and one_round and charts and all(fr is not None for fr in frames):
        return _blender_one_round(charts, schedule(iterations, tolerance, first_round)[0], frames)
    results, seconds = [], []
    for (V, F), fr in zip(charts, frames):
        t0 = time.perf_counter()
        try:
            res = unwrap_chart(V, F, backend, iterations, tolerance, first_round, frames=fr,
                               defer_energy=one_round and fr is not None)
        except Exception as exc:  # noqa: BLE001 (an UnwrapError, or a solver crash: recorded per chart)
            res = exc
        results.append(res)
        seconds.append(time.perf_counter() - t0)
    if one_round:
        # (a chart without frames, whose corners cannot be gathered, had its energy, or its failure, inside its try)
        _deferred_energies(charts, results, frames, seconds, [i for i, res in enumerate(results)
                                                              if isinstance(res, ChartUV) and frames[i] is not None])
    return results, seconds


def _blender_one_round(charts: list, k: int, frames: list) -> tuple[list, list]:
    from .blender import minimum_stretch_each

    solved = minimum_stretch_each(charts, k)
    seconds = [0.0 if isinstance(r, Exception) else r[2] for r in solved]
    t0 = time.perf_counter()
    ok = [i for i, r in enumerate(solved) if not isinstance(r, Exception)]
    errors = check_uvs([solved[i][0] for i in ok], [charts[i][1] for i in ok], "blender")
    results: list = list(solved)
    for i, err in zip(ok, errors):
        results[i] = err if err is not None else ChartUV(solved[i][0], solved[i][1], k)
    _share(charts, ok, seconds, time.perf_counter() - t0)
    _deferred_energies(charts, results, frames, seconds, [i for i in ok if isinstance(results[i], ChartUV)])
    return results, seconds


def _deferred_energies(charts: list, results: list, frames: list, seconds: list, done: list) -> None:
    """The energies of the one-round results ``done``, computed at once; their time shared by faces."""
    t0 = time.perf_counter()
    for i, e in zip(done, sd_energies([charts[i] for i in done], [results[i].uv for i in done],
                                      [frames[i] for i in done])):
        results[i].energy = e
        results[i].rounds = [(results[i].iterations, e)]
    _share(charts, done, seconds, time.perf_counter() - t0)


def _share(charts: list, which: list, seconds: list, spent: float) -> None:
    """Add ``spent`` seconds to the charts ``which``, shared by their faces."""
    faces = sum(len(charts[i][1]) for i in which) or 1
    for i in which:
        seconds[i] += spent * len(charts[i][1]) / faces


#: most charts per Blender call: above 1024 islands Blender's packer also tries arbitrary turns
#: (``rotate_inside_square``), which :func:`.blender.normalise_like_single` does not undo
MAX_BATCH = 1024


@dataclass
class BatchCall:
    """One many-chart solver call: the round's iterations, its charts and faces, its seconds."""
    iterations: int
    charts: int
    faces: int
    call_seconds: float   # inside bpy.ops.uv.unwrap
    seconds: float        # the whole call: mesh, modes, read-back, normalisation


def unwrap_charts(charts: list[tuple[np.ndarray, np.ndarray]], iterations: int = 10, tolerance: float = 0.0,
                  first_round: int = 10, max_batch: int = MAX_BATCH) -> tuple[list, list[BatchCall]]:
    """Blender's Minimum Stretch on many charts, each round one call for every chart still going.

    ``charts``: ``[(V (n_i, 3), F (m_i, 3))]``.  Returns ``(results, calls)``: per chart a
    :class:`ChartUV` or the :class:`UnwrapError` (:class:`NotConverged` included) that
    :func:`unwrap_chart` would raise, and the calls made.  The rounds and the stopping rule are
    :func:`unwrap_chart`'s; a chart whose batched layout is non-finite, split or fails
    :func:`check_uv` is redone alone by :func:`unwrap_chart` from its first round, so its reason
    is the per-chart one.  ``call_seconds`` of a chart: its share, by faces, of each call it was in
    (a chart redone alone adds its own calls).

    The layouts are not those of :func:`unwrap_chart`: Blender's result for a chart depends on
    the other charts of its call (:func:`.blender.minimum_stretch_many`).
    """
    from .blender import minimum_stretch_many

    plan = schedule(iterations, tolerance, first_round)
    results: list = [None] * len(charts)
    history: list[list] = [[] for _ in charts]
    secs = [0.0] * len(charts)
    calls: list[BatchCall] = []
    active = list(range(len(charts)))
    for k in plan:
        going = []
        for lo in range(0, len(active), max_batch):
            group = active[lo:lo + max_batch]
            t0 = time.perf_counter()
            uvs, call = minimum_stretch_many([charts[i] for i in group], k)
            faces = np.array([len(charts[i][1]) for i in group], dtype=np.float64)
            calls.append(BatchCall(k, len(group), int(faces.sum()), call, time.perf_counter() - t0))
            for i, uv, share in zip(group, uvs, faces / max(faces.sum(), 1.0)):
                V, F = charts[i]
                secs[i] += call * share
                try:
                    if uv is None:
                        raise UnwrapError("blender_batch_unusable", "")
                    uv = check_uv(uv, F, "blender")
                except UnwrapError:  # redo it alone, from the first round: the per-chart reason
                    try:
                        results[i] = unwrap_chart(V, F, "blender", iterations, tolerance, first_round)
                        results[i].call_seconds += secs[i]
                    except UnwrapError as exc:
                        if isinstance(exc, NotConverged):
                            exc.result.call_seconds += secs[i]
                        results[i] = exc
                    continue
                energy = sd_energy(V, F, uv)
                hist = history[i]
                change = relative_change(hist[-1][1], energy) if hist else float("nan")
                hist.append((k, energy))
                res = ChartUV(uv, secs[i], k, energy, change, bool(tolerance > 0 and change <= tolerance), list(hist))
                results[i] = res
                if not res.converged:
                    going.append(i)
        active = going
    for i in active:
        if tolerance > 0:
            results[i] = NotConverged(results[i], tolerance)
    return results, calls
