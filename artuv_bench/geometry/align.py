"""Similarity alignment of two UV layouts of the same chart (Horn's closed form, SVD).

ArtUV (Sec. 4.3) aligns the initial UV ``Q_i`` to the artist UV ``Q_gt``:
``W = sum (p - p_bar)(q - q_bar)^T = U S V^T``, ``S = diag(1, sign(det U det V^T))``,
``R = U S V^T``; the sign correction keeps ``R`` a rotation.  We centre and
normalise scale first (RMS radius 1), and, when the two layouts have opposite
winding (the artist mirrored the island), mirror the source before rotating, so a
mirrored island is matched by a reflection instead of a bad rotation.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import ALIGN_REL_TOL, orientation


@dataclass
class Alignment:
    source: np.ndarray   # (n, 2) the source after mirror, centring, scaling and rotation
    target: np.ndarray   # (n, 2) the target after centring and scaling
    rotation: np.ndarray  # (2, 2) proper rotation applied to the (mirrored) normalised source
    reflected: bool

    @property
    def angle_deg(self) -> float:
        return float(np.degrees(np.arctan2(self.rotation[1, 0], self.rotation[0, 0])))

    @property
    def l1(self) -> float:
        """Mean per-vertex L1 distance after alignment (in units of the RMS radius)."""
        return float(np.abs(self.source - self.target).sum(axis=1).mean())


def normalise(P: np.ndarray) -> np.ndarray:
    """Centre at the mean and scale to RMS radius 1; ``(n, 2) -> (n, 2)``."""
    C = P - P.mean(axis=0)
    r = np.sqrt((C ** 2).sum(axis=1).mean())
    return C / r if r > 0 else C


def horn_rotation(Q: np.ndarray, P: np.ndarray) -> np.ndarray:
    """Rotation ``R`` (det +1) minimising ``sum |R q_i - p_i|^2`` for centred ``Q, P (n, 2)``."""
    W = P.T @ Q
    U, _s, Vt = np.linalg.svd(W)
    S = np.diag([1.0, np.sign(np.linalg.det(U) * np.linalg.det(Vt)) or 1.0])
    return U @ S @ Vt


def align(source: np.ndarray, target: np.ndarray, F: np.ndarray | None = None,
          allow_reflection: bool = True) -> Alignment:
    """Align ``source (n,2)`` onto ``target (n,2)`` (same vertices).

    Reflection is decided by winding (needs ``F``): mirrored when the two layouts'
    signed areas have opposite signs.
    """
    Q, P = normalise(np.asarray(source, float)), normalise(np.asarray(target, float))
    reflected = bool(allow_reflection and F is not None
                     and orientation(source, F) * orientation(target, F) < 0)
    if reflected:
        Q = Q * np.array([-1.0, 1.0])
    R = horn_rotation(Q, P)
    return Alignment(Q @ R.T, P, R, reflected)


def box_angle(P: np.ndarray) -> float:
    """Rotation (radians) that makes ``P``'s minimum-area bounding rectangle axis-aligned.

    The rectangle has a side on an edge of the convex hull (rotating calipers): every hull
    edge direction is tried.  Collinear or tiny point sets give 0.
    """
    from scipy.spatial import ConvexHull, QhullError

    try:
        hull = P[ConvexHull(P).vertices]
    except (QhullError, ValueError):
        return 0.0
    d = np.roll(hull, -1, axis=0) - hull
    theta = np.arctan2(d[:, 1], d[:, 0])
    c, s = np.cos(theta), np.sin(theta)
    x = hull[:, 0][None] * c[:, None] + hull[:, 1][None] * s[:, None]   # coordinates along each edge
    y = -hull[:, 0][None] * s[:, None] + hull[:, 1][None] * c[:, None]
    area = np.ptp(x, axis=1) * np.ptp(y, axis=1)
    return float(-theta[int(np.argmin(area))])


def rotation(theta: float) -> np.ndarray:
    """The 2x2 matrix of a counter-clockwise turn by ``theta`` radians (apply as ``P @ R.T``)."""
    c, s = np.cos(theta), np.sin(theta)
    return np.array([[c, -s], [s, c]])


def canonical_angle(P: np.ndarray, rel_tol: float = ALIGN_REL_TOL) -> float:
    """The turn (radians) that puts a centred layout ``P (n, 2)`` into its canonical frame.

    The frame: ``P``'s minimum-area bounding rectangle axis-aligned (:func:`box_angle`), and of
    its four quarter turns the first, in this order of rules, that has (1) the long side along
    ``u`` (width >= height), (2) a non-negative third moment along ``u`` (the heavier tail to
    the right), (3) a non-negative third moment along ``v``; remaining ties go to the smallest
    turn.  Each rule only decides between candidates it separates by more than ``rel_tol``
    (relative to the layout's size), so the choice is a deterministic function of ``P``; it is
    *unstable* near ties (a near-square box, a near-symmetric shape), which is why training
    augments by quarter turns (see ``models/artuv/train.py``).
    """
    P = np.asarray(P, np.float64)
    P = P - P.mean(axis=0)
    base = box_angle(P)
    size = float(np.sqrt((P ** 2).sum(axis=1).mean())) or 1.0
    keys = []
    for k in range(4):
        t = base + k * np.pi / 2
        Q = P @ rotation(t).T
        w, h = np.ptp(Q, axis=0) if len(Q) else (0.0, 0.0)
        m3 = (Q ** 3).mean(axis=0) / size ** 3 if len(Q) else np.zeros(2)
        keys.append((w < h - rel_tol * size, m3[0] < -rel_tol, m3[1] < -rel_tol, k, t))
    return float(min(keys)[-1])


def quarter_turn_nearest(Q: np.ndarray, P: np.ndarray, base: float = 0.0) -> np.ndarray:
    """``Q`` turned by ``base`` plus the quarter turn (0, 90, 180 or 270 degrees) closest to ``P`` (L2)."""
    best, err = Q, np.inf
    for k in range(4):
        t = base + k * np.pi / 2
        cand = Q @ rotation(t).T
        e = float(((cand - P) ** 2).sum())
        if e < err:
            best, err = cand, e
    return best
