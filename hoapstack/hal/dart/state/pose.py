"""The torso's pose as the ground truth gives it: position and unit quaternion (x, y, z, w).

:func:`base_pose` is one compiled call for what ``np.concatenate([p,
pin.Quaternion(R).coeffs()])`` computes with two interpreter dispatches and a pinocchio
object per tick. The quaternion of a rotation matrix R (Shepperd's method: take the
square root of the largest of 1 + tr R and the 1 + 2 R_ii - tr R, so that it is never
small), with t = tr R:

.. math::

    t > 0:\\quad w = \\tfrac12 \\sqrt{1 + t},\\quad
    (x, y, z) = \\frac{(R_{21} - R_{12},\\; R_{02} - R_{20},\\; R_{10} - R_{01})}{4 w}

else, with i the largest diagonal element and (i, j, k) cyclic:

.. math::

    q_i = \\tfrac12 \\sqrt{1 + R_{ii} - R_{jj} - R_{kk}},\\quad
    w = \\frac{R_{kj} - R_{jk}}{4 q_i},\\quad q_j = \\frac{R_{ji} + R_{ij}}{4 q_i},\\quad
    q_k = \\frac{R_{ki} + R_{ik}}{4 q_i}

``tests/hal/dart/test_pose.py`` holds it to pinocchio's (Eigen's) quaternion.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit


@njit(cache=True)
def base_pose(p: np.ndarray, R: np.ndarray) -> np.ndarray:
    """[p; x, y, z, w] (7,) of the pose (R, p) (module docstring)."""
    out = np.empty(7)
    out[:3] = p
    q = out[3:]  # x, y, z, w
    t = R[0, 0] + R[1, 1] + R[2, 2]
    if t > 0.0:
        s = math.sqrt(t + 1.0)
        q[3] = 0.5 * s
        s = 0.5 / s
        q[0] = (R[2, 1] - R[1, 2]) * s
        q[1] = (R[0, 2] - R[2, 0]) * s
        q[2] = (R[1, 0] - R[0, 1]) * s
        return out
    i = 0
    if R[1, 1] > R[0, 0]:
        i = 1
    if R[2, 2] > R[i, i]:
        i = 2
    j, k = (i + 1) % 3, (i + 2) % 3
    s = math.sqrt(R[i, i] - R[j, j] - R[k, k] + 1.0)
    q[i] = 0.5 * s
    s = 0.5 / s
    q[3] = (R[k, j] - R[j, k]) * s
    q[j] = (R[j, i] + R[i, j]) * s
    q[k] = (R[k, i] + R[i, k]) * s
    return out


def warm_up() -> None:
    """Compile (or load from numba's cache) :func:`base_pose` for DART's arrays (Eigen's
    rotation comes column-major)."""
    base_pose(np.zeros(3), np.asfortranarray(np.eye(3)))
