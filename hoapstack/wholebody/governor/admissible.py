"""The governor's search: the admissible velocity nearest the command (compiled).

The bounds are :mod:`.governor`'s: the speed disk |v| <= v_max, the acceleration disk
|v - v_prev| <= c and one half-plane n_k . v <= s_k per edge of the shrunk polygon, with
s_k the discrete braking bound of :func:`edge_bounds`.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

TOL = 1e-12
"""Slack [m/s] when checking a candidate velocity against the bounds (rounding only)."""


@njit(cache=True)
def brake(v: np.ndarray, r_acc: float) -> np.ndarray:
    """v shortened by at most r_acc [m/s], toward rest along its own direction."""
    speed = math.hypot(v[0], v[1])
    if speed <= r_acc:
        return np.zeros(2)
    return v * (1.0 - r_acc / speed)


@njit(cache=True)
def edge_bounds(normals: np.ndarray, offsets: np.ndarray, x: float, y: float,
                a_edge: float, dt: float) -> np.ndarray:
    """s_k = sqrt(2 a_e h_k) - a_e dt / 2 [m/s], (k,), h_k = max(b_k - n_k . (x, y), 0)."""
    s = np.empty(len(offsets))
    for i in range(len(offsets)):
        h = max(offsets[i] - normals[i, 0] * x - normals[i, 1] * y, 0.0)
        s[i] = math.sqrt(2.0 * a_edge * h) - 0.5 * a_edge * dt
    return s


# Compiled (numba): the search below is a few dozen 2-vector operations, one call instead
# of hundreds of interpreter dispatches on the ticks that clip; tests/wholebody checks it
# against an independent numpy projection (Dykstra's alternating projections).
@njit(cache=True)
def nearest_admissible(v_c: np.ndarray, v_prev: np.ndarray, v_max: float, r_acc: float,
                       normals: np.ndarray, s: np.ndarray) -> tuple[np.ndarray, bool]:
    """The point of {|v| <= v_max} ∩ {|v - v_prev| <= r_acc} ∩ {n_k . v <= s_k} nearest
    v_c (2,), and whether that set has one (False: v_c returned).

    The set is convex, so its nearest point to v_c is v_c itself, or the projection of
    v_c onto one constraint's boundary, or a point where two boundaries meet: the
    admissible candidate nearest v_c among those is it (exact, no iteration).
    """
    if admissible(v_c, v_prev, v_max, r_acc, normals, s):
        return v_c.copy(), True
    k = len(s)
    cands = np.empty((3 + k + k * (k - 1) // 2 + 4 * k + 2, 2))
    m = 0
    for c0, c1, r in ((0.0, 0.0, v_max), (v_prev[0], v_prev[1], r_acc)):
        dx, dy = v_c[0] - c0, v_c[1] - c1
        d = math.hypot(dx, dy)
        if d > 0.0:
            cands[m, 0], cands[m, 1] = c0 + r * dx / d, c1 + r * dy / d
            m += 1
    for i in range(k):
        e = normals[i, 0] * v_c[0] + normals[i, 1] * v_c[1] - s[i]
        cands[m, 0], cands[m, 1] = v_c[0] - e * normals[i, 0], v_c[1] - e * normals[i, 1]
        m += 1
        for j in range(i + 1, k):  # two edge lines
            det = normals[i, 0] * normals[j, 1] - normals[i, 1] * normals[j, 0]
            if abs(det) > 1e-12:
                cands[m, 0] = (s[i] * normals[j, 1] - normals[i, 1] * s[j]) / det
                cands[m, 1] = (normals[i, 0] * s[j] - s[i] * normals[j, 0]) / det
                m += 1
        for c0, c1, r in ((0.0, 0.0, v_max), (v_prev[0], v_prev[1], r_acc)):
            d = s[i] - (normals[i, 0] * c0 + normals[i, 1] * c1)  # line from the centre
            if abs(d) <= r:  # an edge line and a circle
                t = math.sqrt(max(r * r - d * d, 0.0))
                fx, fy = c0 + d * normals[i, 0], c1 + d * normals[i, 1]
                for sign in (1.0, -1.0):
                    cands[m, 0] = fx - sign * t * normals[i, 1]
                    cands[m, 1] = fy + sign * t * normals[i, 0]
                    m += 1
    dx, dy = v_prev[0], v_prev[1]  # the two circles
    d = math.hypot(dx, dy)
    if 0.0 < d <= v_max + r_acc and d >= abs(v_max - r_acc):
        a = (v_max * v_max - r_acc * r_acc + d * d) / (2.0 * d)
        h = math.sqrt(max(v_max * v_max - a * a, 0.0))
        ux, uy = dx / d, dy / d
        for sign in (1.0, -1.0):
            cands[m, 0], cands[m, 1] = a * ux - sign * h * uy, a * uy + sign * h * ux
            m += 1
    best, best_d = -1, np.inf
    for i in range(m):
        d = math.hypot(cands[i, 0] - v_c[0], cands[i, 1] - v_c[1])
        if d < best_d and admissible(cands[i], v_prev, v_max, r_acc, normals, s):
            best, best_d = i, d
    if best < 0:
        return v_c.copy(), False
    return cands[best].copy(), True


@njit(cache=True)
def admissible(v: np.ndarray, v_prev: np.ndarray, v_max: float, r_acc: float,
               normals: np.ndarray, s: np.ndarray) -> bool:
    """Whether v meets the three bounds (module docstring), to :data:`TOL`."""
    if math.hypot(v[0], v[1]) > v_max + TOL:
        return False
    if math.hypot(v[0] - v_prev[0], v[1] - v_prev[1]) > r_acc + TOL:
        return False
    for i in range(len(s)):
        if normals[i, 0] * v[0] + normals[i, 1] * v[1] > s[i] + TOL:
            return False
    return True
