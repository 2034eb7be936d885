"""Tiny meshes with known UV islands, built in code (no files, no Blender).

Each returns a :class:`Mesh` with corner UVs (``FUV``) whose islands are known
by construction; tests and the embedded default corpus use them.
"""
from __future__ import annotations

import numpy as np

from .mesh import Mesh


def grid(n: int = 4, m: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    """``(n+1)(m+1)`` vertices of the unit square and its ``2nm`` triangles (counter-clockwise)."""
    m = n if m is None else m
    u, v = np.meshgrid(np.linspace(0, 1, n + 1), np.linspace(0, 1, m + 1), indexing="xy")
    P = np.column_stack([u.ravel(), v.ravel()])
    idx = np.arange((n + 1) * (m + 1)).reshape(m + 1, n + 1)
    a, b, c, d = idx[:-1, :-1].ravel(), idx[:-1, 1:].ravel(), idx[1:, 1:].ravel(), idx[1:, :-1].ravel()
    F = np.concatenate([np.column_stack([a, b, c]), np.column_stack([a, c, d])])
    return P, F


def cube_six_islands() -> Mesh:
    """A unit cube, 8 welded corners, each face its own UV island (6 islands, 4 vertices each)."""
    V = np.array([[x, y, z] for z in (0, 1) for y in (0, 1) for x in (0, 1)], dtype=float)
    quads = [[0, 2, 3, 1], [4, 5, 7, 6], [0, 1, 5, 4], [2, 6, 7, 3], [0, 4, 6, 2], [1, 3, 7, 5]]
    F, UV, FUV = [], [], []
    for k, (a, b, c, d) in enumerate(quads):
        off = np.array([1.1 * (k % 3), 1.1 * (k // 3)])
        base = len(UV)
        UV += [off + p for p in ([0, 0], [1, 0], [1, 1], [0, 1])]
        F += [[a, b, c], [a, c, d]]
        FUV += [[base, base + 1, base + 2], [base, base + 2, base + 3]]
    return Mesh(V, F, np.array(UV), FUV, name="cube6")


def cylinder_three_islands(n: int = 12, height: float = 2.0) -> Mesh:
    """An open-seamed capped cylinder: side (a rectangle cut along one line) and two cap disks."""
    t = np.linspace(0, 2 * np.pi, n, endpoint=False)
    ring = np.column_stack([np.cos(t), np.sin(t)])
    V = np.concatenate([np.c_[ring, np.zeros(n)], np.c_[ring, np.full(n, height)], [[0, 0, 0], [0, 0, height]]])
    F, UV, FUV = [], [], []
    # side: n+1 columns of UV (the seam column is duplicated in UV, not in 3D)
    for i in range(n + 1):
        UV += [[i / n * 2 * np.pi, 0.0], [i / n * 2 * np.pi, height]]
    for i in range(n):
        j = (i + 1) % n
        F += [[i, j, n + j], [i, n + j, n + i]]
        FUV += [[2 * i, 2 * i + 2, 2 * i + 3], [2 * i, 2 * i + 3, 2 * i + 1]]
    for cap, centre, sgn in ((0, 2 * n, -1), (n, 2 * n + 1, 1)):
        base = len(UV)
        UV += [list(ring[i] * [1, sgn] + [10 + 3 * (cap > 0), 0]) for i in range(n)]
        UV += [[10 + 3 * (cap > 0), 0]]
        for i in range(n):
            j = (i + 1) % n
            tri = [centre, cap + i, cap + j] if sgn > 0 else [centre, cap + j, cap + i]
            uvt = [base + n, base + i, base + j] if sgn > 0 else [base + n, base + j, base + i]
            F.append(tri)
            FUV.append(uvt)
    return Mesh(V, F, np.array(UV), FUV, name="cylinder3")


def mirrored_pair(n: int = 4) -> Mesh:
    """Two square sheets side by side in 3D; the second's UV is the first's, mirrored in u.

    Two islands; the mirrored one has clockwise winding and overlaps the first in UV.
    """
    P, F = grid(n)
    V = np.concatenate([np.c_[P, np.zeros(len(P))], np.c_[P + [1.5, 0], np.zeros(len(P))]])
    UV = np.concatenate([P, P * [-1, 1] + [1, 0]])
    return Mesh(V, np.concatenate([F, F + len(P)]), UV, name="mirrored_pair")


def bent_strip(n: int = 16, m: int = 4, bend: float = 1.5, straightened: bool = True) -> Mesh:
    """A strip bent into an arc in 3D; its "artist" UV is the straightened rectangle.

    With ``straightened=False`` the UV is the developed (isometric) arc instead.
    """
    P, F = grid(n, m)
    s, w = P[:, 0] * 4.0, P[:, 1]
    r = 4.0 / bend
    ang = s / r
    # a cone-like strip: the width direction tilts, so the surface is not developable into a rectangle
    rad = r + w * 0.8
    V = np.column_stack([rad * np.sin(ang), rad * (1 - np.cos(ang)), w * 0.6])
    UV = np.column_stack([s, w]) if straightened else np.column_stack([rad * np.sin(ang), -rad * np.cos(ang)])
    return Mesh(V, F, UV, name="bent_strip")


def all_shapes() -> list[Mesh]:
    return [cube_six_islands(), cylinder_three_islands(), mirrored_pair(), bent_strip(),
            bent_strip(24, 6, 2.5)]
