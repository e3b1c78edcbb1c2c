"""The ZMP measured from the eight sole force sensors, and the support polygon.

With the feet flat on the ground (z = 0) each sensor i at the fixed ground
point s_i measures a normal force f_i >= 0. The ground reaction is then a
set of parallel vertical forces; its centre of pressure is the point about
which their horizontal moment vanishes, which for flat feet is the ZMP:

.. math::

    \\sum_i f_i\\,(s_i - p) \\times e_z = 0
    \\;\\Rightarrow\\; p = \\frac{\\sum_i f_i s_i}{\\sum_i f_i}

The support polygon is the convex hull of the sensor points (the sole
corners); its half-planes n_k . x <= b_k give the margin of a point,
min_k (b_k - n_k . p), positive inside.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from hoapstack.geometry import convex_hull
from hoapstack.hal.types import SOLE_FORCE_ORDER


class SupportPolygon:
    """A convex CCW polygon with precomputed edge half-planes.

    Args:
        vertices: hull vertices [m], (k, 2), counter-clockwise.
    """

    def __init__(self, vertices: np.ndarray):
        v = np.asarray(vertices, dtype=float)
        if v.ndim != 2 or v.shape[1] != 2 or len(v) < 3:
            raise ValueError(f"a support polygon needs >= 3 vertices (k, 2), got {v.shape}")
        self.vertices = v
        d = np.roll(v, -1, axis=0) - v
        self.normals = np.stack([d[:, 1], -d[:, 0]], axis=1) / np.linalg.norm(d, axis=1)[:, None]
        self.offsets = np.einsum("ij,ij->i", self.normals, v)  # n_k . a_k = b_k

    def margin(self, p: np.ndarray) -> float:
        """Signed distance [m] from p (2,) to the nearest edge line, min_k (b_k - n_k . p);
        positive inside."""
        return polygon_margin(self.normals, self.offsets, p)

    def shrunk(self, by: float) -> SupportPolygon:
        """The polygon with every edge moved inwards by ``by`` [m] (stays convex)."""
        c = self.vertices.mean(axis=0)
        # move each vertex towards the centroid far enough that both its edges move by `by`
        k = len(self.vertices)
        out = np.empty_like(self.vertices)
        for i in range(k):
            n1, n2 = self.normals[i - 1], self.normals[i]
            b1, b2 = self.offsets[i - 1] - by, self.offsets[i] - by
            A = np.array([n1, n2])
            if abs(np.linalg.det(A)) < 1e-12:
                d = c - self.vertices[i]
                out[i] = self.vertices[i] + by * d / np.linalg.norm(d)
            else:
                out[i] = np.linalg.solve(A, [b1, b2])
        return SupportPolygon(out)

    def project(self, p: np.ndarray) -> np.ndarray:
        """The point itself when inside, else the nearest point of the polygon (2,) [m]
        (:func:`project_point`)."""
        return project_point(self.normals, self.offsets, np.asarray(p, dtype=float))


@dataclass(frozen=True, slots=True)
class SoleGeometry:
    """Where the eight sole force sensors touch the ground: points [m], (8, 2), world x-y,
    in SOLE_FORCE_ORDER (fixed with the feet; the readings are in ``SensorFrame``)."""

    points: np.ndarray

    @classmethod
    def from_model(cls, model, q: np.ndarray, base) -> SoleGeometry:
        """Sensor points from the model frames ``l_fsr_*``, ``r_fsr_*`` at q, base placed."""
        corners = model.sole_corners(q, base)
        names = model.sensor_frames()
        order = [names.index(n) for n in SOLE_FORCE_ORDER]
        pts = np.ascontiguousarray(corners[order, :2])
        pts.setflags(write=False)
        return cls(pts)

    def polygon(self) -> SupportPolygon:
        """Double-support polygon: the hull of the sensor points."""
        return SupportPolygon(convex_hull(self.points))


def zmp_from_forces(forces: np.ndarray, points: np.ndarray,
                    min_force: float = 1e-6) -> tuple[np.ndarray | None, float]:
    """Centre of pressure of the sole forces: p = sum f_i s_i / sum f_i.

    Args:
        forces: normal forces [N], (8,); negative readings count as 0 (a sensor cannot pull).
        points: sensor ground points [m], (8, 2).
        min_force: below this total [N] there is no contact and no ZMP.

    Returns:
        (p, f_total): ZMP [m], (2,), or None without contact; total normal force [N].
    """
    p, total = centre_of_pressure(forces, points, min_force)
    return (p if total >= min_force else None), total


# Compiled (numba) forms of the two per-tick formulas above: each is a few operations on
# small arrays, one call instead of one interpreter dispatch per operation;
# tests/wholebody checks them against numpy.
@njit(cache=True)
def polygon_margin(normals: np.ndarray, offsets: np.ndarray, p: np.ndarray) -> float:
    """min_k (b_k - n_k . p) of a point p, (2,) or (3,) (x-y used)."""
    return (offsets - normals @ p[:2]).min()


@njit(cache=True)
def centre_of_pressure(forces: np.ndarray, points: np.ndarray,
                       min_force: float) -> tuple[np.ndarray, float]:
    """p = sum f_i s_i / sum f_i with f_i = max(f_i, 0), and sum f_i; p = 0 below min_force."""
    f = np.maximum(forces, 0.0)
    total = f.sum()
    if not total >= min_force:
        return np.zeros(2), total
    return (f @ points) / total, total


@njit(cache=True)
def project_point(normals: np.ndarray, offsets: np.ndarray, p: np.ndarray) -> np.ndarray:
    """p itself when inside the polygon n_k . x <= b_k, else the nearest point of it (2,).

    Moves p onto the most violated edge line, q -= (n_k . q - b_k) n_k, up to three times
    (at most two edges are violated near a corner): exact for points outside a single
    edge or a corner; adequate for clamping an objective ZMP that only ever leaves the
    polygon by a little.
    """
    q = p[:2].copy()
    for _ in range(3):
        viol = normals @ q - offsets
        k = np.argmax(viol)
        if viol[k] <= 0.0:
            break
        q -= viol[k] * normals[k]
    return q


def warm_up() -> None:
    """Compile (or load from numba's cache) the kernels before a controller's loop."""
    forces, points = np.ones(8), np.zeros((8, 2))
    forces.setflags(write=False)  # a sensor frame's arrays are read-only (another numba type)
    points.setflags(write=False)  # as SoleGeometry keeps them
    centre_of_pressure(forces, points, 1e-6)
    polygon_margin(np.ones((4, 2)), np.ones(4), np.zeros(2))
    project_point(np.ones((4, 2)), np.ones(4), np.zeros(2))
