"""Small data types passed between engine stages.

They hold numpy arrays and plain numbers only, so every stage's output can be written to JSON
(see :mod:`freecad_pcs.engine.resultio`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


class MeshError(ValueError):
    """A mesh that cannot be used: the message is one line a user can act on."""


class Cancelled(Exception):
    """Raised by a stage when the caller's cancel flag is set."""


@dataclass(frozen=True)
class Section:
    """One prominent cross-section (PCS) of the paper.

    Attributes
    ----------
    id : int
        Index of the section in its result.
    seed_vertex : int
        Vertex of the working mesh the section was grown from.
    origin : (3,) float
        A point of the cutting plane (the seed vertex position).
    normal : (3,) float
        Unit normal of the cutting plane: the local sweep direction.
    points : (k, 3) float
        Ordered crossing points of the plane with the mesh, along the connected chain through
        the seed. For a closed section the last point is *not* a repeat of the first.
    normals : (k, 3) float
        Unit surface normals interpolated at ``points``.
    closed : bool
        True for a full PCS (FPCS, a closed loop); False for a partial one (PPCS).
    gauss_fit_error : float
        Weighted mean squared residual of the plane fitted to the normals on the Gauss map.
    iterations : int
        Gauss-map iterations done for the winning start plane.
    start_plane : str
        ``"kmax"`` (plane normal Kmax x N) or ``"kmin"`` (Kmin x N): which start won.
    """

    id: int
    seed_vertex: int
    origin: np.ndarray
    normal: np.ndarray
    points: np.ndarray
    normals: np.ndarray
    closed: bool
    gauss_fit_error: float
    iterations: int = 0
    start_plane: str = "kmax"

    @property
    def centroid(self) -> np.ndarray:
        """Arc-length weighted centroid of the section polyline, (3,) float."""
        return polyline_centroid(self.points, self.closed)

    @property
    def length(self) -> float:
        p = self.points
        if len(p) < 2:
            return 0.0
        seg = np.linalg.norm(np.diff(p, axis=0), axis=1).sum()
        if self.closed:
            seg += float(np.linalg.norm(p[0] - p[-1]))
        return float(seg)


def polyline_centroid(points: np.ndarray, closed: bool) -> np.ndarray:
    """Centroid of a polyline weighted by segment length (robust to uneven point spacing)."""
    p = np.asarray(points, dtype=np.float64)
    if len(p) == 0:
        return np.zeros(3)
    if len(p) == 1:
        return p[0].copy()
    q = np.vstack([p, p[:1]]) if closed else p
    mid = 0.5 * (q[1:] + q[:-1])
    w = np.linalg.norm(q[1:] - q[:-1], axis=1)
    if w.sum() <= 0:
        return p.mean(axis=0)
    return (mid * w[:, None]).sum(axis=0) / w.sum()
