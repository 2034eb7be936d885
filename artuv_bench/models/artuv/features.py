"""Per-island inputs of the ArtUV parameterization network (numpy; no torch here).

An island is ``V (n, 3)``, ``F (m, 3)`` and its initial UV ``Q_i (n, 2)`` (Blender's
Minimum Stretch).  Inputs per vertex, in the paper's order of importance
(``Q_i > V > C = N = D``):

* ``uv0 (n, 2)``: ``Q_i`` centred at its mean and scaled to UV area 1;
* ``pos (n, 3)``: positions centred and scaled to surface area 1 (so UV and 3D share
  a scale and the Jacobians of the distortion loss are meaningful);
* ``normal (n, 3)``: area-weighted vertex normals (libigl ``per_vertex_normals``);
* ``curv (n, 2)``: curvature from libigl: the angle defect (``gaussian_curvature``,
  integrated, dimensionless; boundary vertices carry ~pi, which marks the boundary)
  and ``asinh`` of the signed mean curvature from the cotangent Laplacian
  (``cotmatrix``/``massmatrix``) on the area-1 surface;
* ``deg (n, 1)``: vertex valence / 6.

Graph: vertices as nodes, mesh edges (vertices sharing a face) as edges, both
directions.  Per face: the inverse of the 3D triangle's local 2x2 frame (so the
UV Jacobian is ``[u1-u0, u2-u0] @ minv``) and the 3D area.

Winding: the network always sees a counter-clockwise ``Q_i`` (a clockwise one is
mirrored in ``u`` first, and the prediction mirrored back; :func:`canonical_uv`).

Frame (``frame``): ``"canonical"`` (models since ``small-5``) also turns ``Q_i`` into its
canonical orientation (:func:`artuv_bench.geometry.align.canonical_angle`: minimum-area rectangle
axis-aligned, long side along ``u``, fixed rules for the remaining quarter turns), the same
rule in training and at inference, and the target stays in the artist's orientation up to a
quarter turn (:func:`aligned_target`), so the artist's choice of angle is learnable.
``"input"`` (the models before) keeps ``Q_i``'s orientation and Horn-rotates the target into it.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ...geometry.align import canonical_angle, horn_rotation, quarter_turn_nearest, rotation
from ...geometry import signed_areas_2d, triangle_areas_3d


@dataclass
class IslandFeatures:
    uv0: np.ndarray       # (n, 2) float32
    pos: np.ndarray       # (n, 3)
    normal: np.ndarray    # (n, 3)
    curv: np.ndarray      # (n, 2)
    deg: np.ndarray       # (n, 1)
    edge_index: np.ndarray  # (2, e) int64, both directions
    faces: np.ndarray     # (m, 3) int64
    face_minv: np.ndarray  # (m, 4) inverse local frame per face (row-major 2x2)
    face_area: np.ndarray  # (m,) 3D area on the area-1 surface
    uv_center: np.ndarray  # (2,) and uv_scale: to map predictions back to Q_i's frame
    uv_scale: float
    mirrored: bool
    uv_rotation: float = 0.0  # the canonical turn applied after mirroring, centring and scaling


FRAMES = ("input", "canonical")


def uv_area(UV: np.ndarray, F: np.ndarray) -> float:
    return float(np.abs(signed_areas_2d(UV, F)).sum())


def canonical_uv(UV: np.ndarray, F: np.ndarray) -> tuple[np.ndarray, np.ndarray, float, bool]:
    """``UV`` mirrored to counter-clockwise, centred, scaled to area 1: ``(uv, centre, scale, mirrored)``.

    ``uv_original = unmirror(uv * scale + centre)``; see :func:`uncanonical_uv`.
    """
    UV = np.asarray(UV, np.float64)
    mirrored = bool(signed_areas_2d(UV, F).sum() < 0)
    if mirrored:
        UV = UV * np.array([-1.0, 1.0])
    c = UV.mean(axis=0)
    a = uv_area(UV, F)
    s = float(np.sqrt(a)) if a > 0 else 1.0
    return (UV - c) / s, c, s, mirrored


def uncanonical_uv(uv: np.ndarray, centre: np.ndarray, scale: float, mirrored: bool, turn: float = 0.0) -> np.ndarray:
    """Back from the network's frame: undo ``turn`` (pass 0 to keep the canonical orientation),
    the scale, the centring and the mirroring."""
    uv = np.asarray(uv, np.float64)
    if turn:
        uv = uv @ rotation(-turn).T
    out = uv * scale + centre
    return out * np.array([-1.0, 1.0]) if mirrored else out


def mesh_edges(F: np.ndarray) -> np.ndarray:
    """Unique undirected edges ``(e, 2)`` of a triangle list, ``lo < hi``, sorted."""
    E = np.sort(F[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2), axis=1).astype(np.int64)
    n = int(E.max()) + 1 if len(E) else 1
    key = np.unique(E[:, 0] * n + E[:, 1])
    return np.column_stack([key // n, key % n])


def face_frames(V: np.ndarray, F: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per face the inverse of its local 2D frame ``(m, 4)`` and its area ``(m,)``.

    The local frame has ``e1`` along edge 0->1 and ``e2`` in the triangle's plane; with
    ``M = [p1 p2]`` (columns, local coordinates of corners 1 and 2 relative to 0) the UV
    Jacobian is ``J = [u1-u0  u2-u0] M^-1``.  Degenerate faces get zeros.
    """
    x0, x1, x2 = V[F[:, 0]], V[F[:, 1]], V[F[:, 2]]
    d1, d2 = x1 - x0, x2 - x0
    l1 = np.linalg.norm(d1, axis=1)
    n = np.cross(d1, d2)
    area2 = np.linalg.norm(n, axis=1)
    ok = (l1 > 1e-12) & (area2 > 1e-14)
    e1 = d1 / np.where(ok, l1, 1.0)[:, None]
    nn = n / np.where(ok, area2, 1.0)[:, None]
    e2 = np.cross(nn, e1)
    M = np.zeros((len(F), 2, 2))
    M[:, 0, 0] = l1
    M[:, 0, 1] = (d2 * e1).sum(axis=1)
    M[:, 1, 1] = (d2 * e2).sum(axis=1)
    minv = np.zeros_like(M)
    det = M[:, 0, 0] * M[:, 1, 1]
    safe = ok & (np.abs(det) > 1e-18)
    d = np.where(safe, det, 1.0)
    minv[:, 0, 0] = M[:, 1, 1] / d
    minv[:, 0, 1] = -M[:, 0, 1] / d
    minv[:, 1, 1] = M[:, 0, 0] / d
    minv[~safe] = 0.0
    return minv.reshape(-1, 4), np.where(ok, area2 / 2, 0.0)


def curvature(V: np.ndarray, F: np.ndarray, normals: np.ndarray) -> np.ndarray:
    """``(n, 2)``: angle defect and asinh(signed mean curvature), from libigl; NaN-free."""
    import igl

    Vf = np.asfortranarray(V, dtype=np.float64)
    Fi = np.asfortranarray(F, dtype=np.int32)
    with np.errstate(all="ignore"):
        K = np.asarray(igl.gaussian_curvature(Vf, Fi), dtype=np.float64).reshape(-1)
        L = igl.cotmatrix(Vf, Fi)
        M = igl.massmatrix(Vf, Fi, igl.MASSMATRIX_TYPE_VORONOI)
        m = np.asarray(M.diagonal()).reshape(-1)
        Hn = -(L @ Vf) / np.where(m > 1e-18, m, np.inf)[:, None] / 2.0
        H = np.linalg.norm(Hn, axis=1) * np.sign((Hn * normals).sum(axis=1))
    out = np.column_stack([K, np.arcsinh(H)])
    return np.clip(np.nan_to_num(out, nan=0.0, posinf=0.0, neginf=0.0), -10.0, 10.0)


def canonical_input(Q_i: np.ndarray, F: np.ndarray, frame: str = "input"):
    """``(uv, centre, scale, mirrored, turn)``: :func:`canonical_uv`, then the canonical turn when
    ``frame == "canonical"`` (``turn`` 0 otherwise)."""
    if frame not in FRAMES:
        raise ValueError(f"unknown frame {frame!r}; choose from {FRAMES}")
    uv, c, s, mirrored = canonical_uv(Q_i, F)
    t = canonical_angle(uv) if frame == "canonical" else 0.0
    if t:
        uv = uv @ rotation(t).T
    return uv, c, s, mirrored, t


def island_features(V: np.ndarray, F: np.ndarray, Q_i: np.ndarray, frame: str = "input") -> IslandFeatures:
    """Network inputs of one island; ``V (n,3)``, ``F (m,3)`` local indices, ``Q_i (n,2)``."""
    import igl

    V = np.asarray(V, np.float64)
    F = np.asarray(F, np.int64)
    uv, c, s, mirrored, turn = canonical_input(Q_i, F, frame)
    A = triangle_areas_3d(V, F).sum()
    pos = (V - V.mean(axis=0)) / (np.sqrt(A) if A > 0 else 1.0)
    with np.errstate(all="ignore"):
        N = np.asarray(igl.per_vertex_normals(np.asfortranarray(pos), np.asfortranarray(F, dtype=np.int32)))
    N = np.nan_to_num(N)
    E = mesh_edges(F)
    deg = np.bincount(E.reshape(-1), minlength=len(V)).astype(np.float64)[:, None] / 6.0
    minv, area = face_frames(pos, F)
    f32 = np.float32
    return IslandFeatures(uv.astype(f32), pos.astype(f32), N.astype(f32), curvature(pos, F, N).astype(f32),
                          deg.astype(f32), np.concatenate([E.T, E.T[::-1]], axis=1).astype(np.int64), F,
                          minv.astype(f32), area.astype(f32), c, s, mirrored, turn)


def aligned_target(Q_i: np.ndarray, Q_gt: np.ndarray, F: np.ndarray, frame: str = "input") -> np.ndarray:
    """The training target: the artist UV, counter-clockwise, centred, area 1, ``(n, 2)``.

    ``frame = "input"``: Horn's rotation aligns ``Q_i`` to the artist UV
    (``W = sum q p^T = U S V^T``, ``R = U diag(1, sign det) V^T``), and the inverse rotation
    brings the artist UV into ``Q_i``'s frame: the paper's alignment expressed in the input's
    frame; the artist's angle is thrown away.

    ``frame = "canonical"``: the artist UV keeps its own orientation up to a quarter turn: of
    its four quarter turns, the one closest (L2) to the canonical input.  An axis-aligned
    artist island stays axis-aligned, and an angle the artist chose is kept; only which of
    the four sides points up is taken from the input, because nothing the network sees can
    say it (and an L1 target that could be any of four turns would teach their average).
    """
    q, *_ = canonical_input(Q_i, F, frame)
    p, *_ = canonical_uv(Q_gt, F)
    if frame == "canonical":
        return quarter_turn_nearest(p, q)
    R = horn_rotation(q, p)       # R q ~ p
    return p @ R                 # R^T p, row vectors: back into q's frame
