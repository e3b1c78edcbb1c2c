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


@njit(cache=True)
def arm_solve(J: np.ndarray, r: np.ndarray, w: np.ndarray, J_a: np.ndarray, w_a: np.ndarray,
              v_fist: np.ndarray, eps2: float,
              lam2_max: float) -> tuple[np.ndarray, np.ndarray, float]:
    """Both halves in one call: q'_1, q' = q'_1 + N k and s of the primary task."""
    J_pinv, q1, s = primary_solve(J, r, w, eps2, lam2_max)
    return q1, null_space_solve(J, J_pinv, q1, J_a, w_a, v_fist, eps2, lam2_max), s


@njit(cache=True)
def task_velocity(v_com: np.ndarray, sole_pos: np.ndarray, held_rel: np.ndarray,
                  e_r: np.ndarray, e_l: np.ndarray, K: float) -> np.ndarray:
    """r' of :mod:`.com_ik`, (12,), from the target's sole positions (2, 3) (left, right),
    the held p_l - p_r and the feet's orientation errors e_r, e_l:

    r' = [v_C - e_p; v_C + e_p; -K e_r; -K e_l],  e_p = K/2 [(p_l - p_r) - (p_l - p_r)_held]
    """
    e_p = 0.5 * K * ((sole_pos[0] - sole_pos[1]) - held_rel)
    return np.concatenate((v_com - e_p, v_com + e_p, -K * e_r, -K * e_l))


@njit(cache=True)
def outward(q: np.ndarray, qd: np.ndarray, dt: float, mid: np.ndarray,
            half: np.ndarray) -> tuple[np.ndarray, bool]:
    """Joints whose next target q + q' dt is in the limit band, |q + q' dt - mid| > half,
    while moving outwards, (21,) bool; and whether there is any."""
    off = q + qd * dt - mid
    out = (np.abs(off) > half) & (off * qd > 0.0)
    return out, out.any()


@njit(cache=True)
def fit_speed(q1: np.ndarray, qd: np.ndarray, v_max: np.ndarray) -> tuple[np.ndarray, bool]:
    """q'_1 + s N k with N k = q' - q'_1 and the largest s in [0, 1] such that
    |q'_1,i + s (N k)_i| <= v_max,i for every joint i over its limit; and whether any was."""
    over = np.abs(qd) > v_max
    if not over.any():
        return qd, False
    arm = qd - q1
    i = over & (arm != 0.0)
    s = 1.0
    if i.any():
        s_i = (np.sign(arm[i]) * v_max[i] - q1[i]) / arm[i]  # where each joint hits its limit
        s = min(1.0, max(0.0, s_i.min()))
    return q1 + s * arm, True


def warm_up(J: np.ndarray, r: np.ndarray, w: np.ndarray, J_a: np.ndarray,
            w_a: np.ndarray) -> None:
    """Compile (or load from the cache) the kernels for arrays like these, before the loop.

    The arguments only give the kernels' types (float64, C-contiguous); their values
    do not matter and are not modified.
    """
    J_pinv, q1, _ = primary_solve(J, r, w, 1e-4, 1e-4)
    null_space_solve(J, J_pinv, q1, J_a, w_a, np.zeros(len(J_a)), 1e-4, 1e-4)
    arm_solve(J, r, w, J_a, w_a, np.zeros(len(J_a)), 1e-4, 1e-4)
    outward(q1, q1, 1e-3, q1, q1)
    fit_speed(q1, q1, q1)
    x = np.zeros(18)
    sole_pos = x[6:18].reshape(2, 6)[:, :3]  # as TargetPositions holds them: strided views
    task_velocity(np.zeros(3), sole_pos, np.zeros(3), np.zeros(3), np.zeros(3), 1.0)
