"""Planar geometry for support polygons: convex hull and signed margin."""

from __future__ import annotations

import numpy as np

HULL_GRID = 1e-9
"""Points are snapped to this grid [m] before the hull is taken (see :func:`convex_hull`)."""


def convex_hull(points: np.ndarray) -> np.ndarray:
    """Convex hull of 2-D points, counter-clockwise, no repeated vertex (Andrew's monotone chain).

    The points are first snapped to a 1 nm grid (:data:`HULL_GRID`): sole corners computed
    by forward kinematics carry ~1e-17 m of rounding noise, and along an edge parallel to
    an axis that noise, not the other coordinate, decides the sorted order; the
    collinearity test then dropped a true corner of the polygon.

    Args:
        points: shape (n, 2) [m].

    Returns:
        Hull vertices, shape (k, 2), counter-clockwise, on the grid.
    """
    snapped = np.round(np.asarray(points, dtype=float)[:, :2] / HULL_GRID) * HULL_GRID
    pts = sorted(map(tuple, snapped))
    if len(pts) < 3:
        return np.array(pts)

    def cross(o, a, b) -> float:
        return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])

    lower: list[tuple[float, float]] = []
    upper: list[tuple[float, float]] = []
    for p in pts:
        while len(lower) >= 2 and cross(lower[-2], lower[-1], p) <= 1e-15:
            lower.pop()
        lower.append(p)
    for p in reversed(pts):
        while len(upper) >= 2 and cross(upper[-2], upper[-1], p) <= 1e-15:
            upper.pop()
        upper.append(p)
    return np.array(lower[:-1] + upper[:-1])


def polygon_margin(point: np.ndarray, polygon: np.ndarray) -> float:
    """Signed distance [m] from a point to the edges of a convex CCW polygon.

    Positive inside (distance to the nearest edge line), negative outside. For
    edge a -> b with outward normal n = (d_y, -d_x)/|d|, d = b - a, the margin
    is min over edges of n . (a - p).
    """
    p = np.asarray(point, dtype=float)[:2]
    a = polygon
    d = np.roll(polygon, -1, axis=0) - a
    normals = np.stack([d[:, 1], -d[:, 0]], axis=1) / np.linalg.norm(d, axis=1)[:, None]
    return float(np.min(np.einsum("ij,ij->i", normals, a - p)))
