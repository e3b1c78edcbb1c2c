"""The CoM IK's solve as compiled kernels (numba): the equations of :mod:`.com_ik`.

The weighted, damped pseudo-inverse and the null-space solve are a fixed chain
of small matrix products and two inversions per tick; compiled, the chain runs
without one interpreter dispatch per product. The kernels are the formulas of
:mod:`.com_ik` and :mod:`.damped` line for line, and ``tests/wholebody``
checks them against those plain numpy references:

.. math::

    J^\\# = W^{-1} J^T (J W^{-1} J^T + \\lambda^2 I)^{-1},\\qquad q'_1 = J^\\# r'

    k = W_a^{-1} \\hat J_a^T (\\hat J_a W_a^{-1} \\hat J_a^T + \\lambda^2 I)^{-1}
        (r_a' - J_a q'_1),\\quad \\hat J_a = J_a N,\\quad N = I - J^\\# J

    q' = q'_1 + N k

with lambda^2 from Nakamura's rule (:mod:`.damped`). :func:`warm_up` compiles
them (or loads them from numba's on-disk cache, ``cache=True``) before a
controller's first tick; :class:`~hoapstack.wholebody.ik.com_ik.ComIk` calls it in
its constructor.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from hoapstack.wholebody.ik.damped import TINY


@njit(cache=True)
def damped_inverse(A: np.ndarray, eps2: float, lam2_max: float) -> tuple[np.ndarray, float]:
    """:func:`hoapstack.wholebody.ik.damped.damped_inverse`, compiled."""
    I = np.eye(len(A))  # noqa: E741 - the identity, as in the equations
    A = A + TINY * I
    A_inv = np.linalg.inv(A)
    norm = math.sqrt(np.sum(A_inv * A_inv))  # ||A^-1||_F
    s = 1.0 / norm if 0.0 < norm < math.inf else 0.0
    if s < eps2:
        lam2 = lam2_max * (1.0 - s / eps2)
        A_inv = np.linalg.inv(A + (lam2 + TINY) * I)
    return A_inv, s


@njit(cache=True)
def primary_solve(J: np.ndarray, r: np.ndarray, w: np.ndarray, eps2: float,
                  lam2_max: float) -> tuple[np.ndarray, np.ndarray, float]:
    """J^# and q'_1 = J^# r' with the inverse weights w (the diagonal of W^-1), and s."""
    JW = J * w                                          # J W^-1, (12, 21)
    A_inv, s = damped_inverse(JW @ J.T, eps2, lam2_max)
    J_pinv = JW.T @ A_inv                               # J^#, (21, 12)
    return J_pinv, J_pinv @ r, s


@njit(cache=True)
def null_space_solve(J: np.ndarray, J_pinv: np.ndarray, q1: np.ndarray, J_a: np.ndarray,
                     w_a: np.ndarray, v_fist: np.ndarray, eps2: float,
                     lam2_max: float) -> np.ndarray:
    """q'_1 + N k: the fist task (J_a, r_a' = v_fist, inverse weights w_a) in the null space.

    N = I - J^# J is applied as x - J^# (J x), never formed as a (21, 21) matrix.
    """
    J_hat = J_a - (J_a @ J_pinv) @ J                    # J_a N, (3, 21)
    JhW = J_hat * w_a                                   # J_hat W_a^-1, (3, 21)
    B_inv, _ = damped_inverse(JhW @ J_hat.T, eps2, lam2_max)
    k = JhW.T @ (B_inv @ (v_fist - J_a @ q1))           # (21,)
    return q1 + (k - J_pinv @ (J @ k))                  # q'_1 + N k


def warm_up(J: np.ndarray, r: np.ndarray, w: np.ndarray, J_a: np.ndarray,
            w_a: np.ndarray) -> None:
    """Compile (or load from the cache) the kernels for arrays like these, before the loop.

    The arguments only give the kernels' types (float64, C-contiguous); their values
    do not matter and are not modified.
    """
    J_pinv, q1, _ = primary_solve(J, r, w, 1e-4, 1e-4)
    null_space_solve(J, J_pinv, q1, J_a, w_a, np.zeros(len(J_a)), 1e-4, 1e-4)
