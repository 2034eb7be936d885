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

from .geometry import orientation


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
