"""The IK's whole tick as one compiled call: :meth:`ComIk.prepare` and :meth:`ComIk.solve_prepared`.

The readable reference is :class:`~hoapstack.wholebody.ik.com_ik.ComIk`: its
``prepare`` and ``solve_prepared`` run the steps below one Python call each
(about ten interpreter dispatches and two ``pin.log3``). :func:`ik_tick` runs the
same steps, calling the same kernels of :mod:`.kernels`, in one call:

1. target positions by first order, x_t = x(q_kin) + J_all (q_t - q_kin), and the task
   Jacobian J = S J_all;
2. the feet's orientation errors e_f = log(R_f R_f,held^T) + J_w (q_t - q_kin) and
   r' (:func:`.kernels.task_velocity`);
3. q' = q'_1 + N k (:func:`.kernels.arm_solve`; :func:`.kernels.primary_solve`
   without an arm task), the arm part scaled to the velocity limits
   (:func:`.kernels.fit_speed`);
4. joints entering their limit band while moving outwards locked (inverse weight 0 in
   both tasks) and the solve repeated, at most ``LOCK_ROUNDS`` times.

``tests/wholebody/ik/test_tick_kernel.py`` holds it to the reference to 1e-12 over a
punch, the locking rounds included. :func:`log3` is SO(3)'s logarithm (the
rotation vector theta a of R), checked against ``pin.log3``.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from hoapstack.wholebody.ik import kernels

LOCK_ROUNDS = 3  # re-solves per tick after locking joints at a limit


@njit(cache=True)
def log3(R: np.ndarray) -> np.ndarray:
    """theta a with R = exp(theta [a]x), theta in [0, pi]:

    .. math::

        \\cos\\theta = (\\mathrm{tr} R - 1) / 2,\\qquad
        \\theta a = \\frac{\\theta}{2 \\sin\\theta}
        (R_{32} - R_{23},\\; R_{13} - R_{31},\\; R_{21} - R_{12})

    with theta / sin theta -> 1 as theta -> 0; within 1e-2 of pi, where the
    antisymmetric part vanishes, a_i^2 = (R_ii - cos theta) / (1 - cos theta) with
    the signs of the antisymmetric part.
    """
    c = min(1.0, max(-1.0, 0.5 * (R[0, 0] + R[1, 1] + R[2, 2] - 1.0)))
    theta = math.acos(c)
    out = np.empty(3)
    if theta < math.pi - 1e-2:
        t = 0.5 * theta / math.sin(theta) if theta > 1e-8 else 0.5
        out[0] = t * (R[2, 1] - R[1, 2])
        out[1] = t * (R[0, 2] - R[2, 0])
        out[2] = t * (R[1, 0] - R[0, 1])
        return out
    anti = (R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1])
    for i in range(3):
        a2 = max(0.0, (R[i, i] - c) / (1.0 - c))
        out[i] = theta * math.sqrt(a2) * (1.0 if anti[i] >= 0.0 else -1.0)
    return out


@njit(cache=True)
def orientation_errors(sole_rot: np.ndarray, held_rot_T: np.ndarray,
                       shift: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """e_r, e_l = log(R_f R_f,held^T) + J_w (q_t - q_kin) of the right and left sole
    (``shift``: the second, (2, 3), left then right)."""
    e_l = log3(np.ascontiguousarray(sole_rot[0]) @ held_rot_T[0]) + shift[0]
    e_r = log3(np.ascontiguousarray(sole_rot[1]) @ held_rot_T[1]) + shift[1]
    return e_r, e_l


@njit(cache=True)
def solve_fitted(J: np.ndarray, r: np.ndarray, w: np.ndarray, J_a: np.ndarray,
                 w_a: np.ndarray, v_fist: np.ndarray, arm: bool, eps2: float, lam2_max: float,
                 v_max: np.ndarray) -> tuple[np.ndarray, np.ndarray, float, bool]:
    """Step 3: q' with the arm part fitted to v_max, q'_1, s, and whether it was scaled.
    Without an arm task q'_1 = q' and nothing is fitted."""
    if not arm:
        _, q1, s = kernels.primary_solve(J, r, w, eps2, lam2_max)
        return q1, q1, s, False
    q1, qd, s = kernels.arm_solve(J, r, w, J_a, w_a, v_fist, eps2, lam2_max)
    qd, scaled = kernels.fit_speed(q1, qd, v_max)
    return qd, q1, s, scaled


@njit(cache=True)
def target_positions(x_all: np.ndarray, J_all: np.ndarray, q_t: np.ndarray, q_kin: np.ndarray,
                     x_t: np.ndarray) -> None:
    """Step 1's positions into ``x_t`` (18,): x_t = x(q_kin) + J_all (q_t - q_kin)."""
    x_t[:] = x_all + J_all @ (q_t - q_kin)


@njit(cache=True)
def ik_tick(J_all: np.ndarray, x_t: np.ndarray, sole_rot: np.ndarray, q_t: np.ndarray,
            S: np.ndarray, held_rel: np.ndarray, held_rot_T: np.ndarray,
            K: float, w_com: np.ndarray, w_arm: np.ndarray, v_com: np.ndarray,
            v_fist: np.ndarray, arm: bool, eps2: float, lam2_max: float, dt: float,
            mid: np.ndarray, half: np.ndarray, v_max: np.ndarray,
            limit_counts: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray,
                                               np.ndarray, float, int, int]:
    """Steps 1 (the Jacobian; the positions ``x_t`` from :func:`target_positions`) to 4
    of the module docstring.

    Adds the locked joints to ``limit_counts`` (21,). Returns q', q'_1, J, r', s of
    the last solve, the joints locked and the solves whose arm part was scaled.
    """
    J = S @ J_all
    soles = x_t[6:18].reshape(2, 6)
    e_r, e_l = orientation_errors(sole_rot, held_rot_T, soles[:, 3:])
    r = kernels.task_velocity(v_com, soles[:, :3], held_rel, e_r, e_l, K)
    J_a = J_all[3:6]
    qd, q1, s, scaled = solve_fitted(J, r, w_com, J_a, w_arm, v_fist, arm, eps2, lam2_max, v_max)
    n_scaled, locked = int(scaled), 0
    out, any_out = kernels.outward(q_t, qd, dt, mid, half)
    for _ in range(LOCK_ROUNDS):
        if not any_out:
            break
        w_com, w_arm = w_com.copy(), w_arm.copy()
        for j in range(len(out)):
            if out[j]:
                w_com[j] = w_arm[j] = 0.0
                limit_counts[j] += 1
                locked += 1
        qd, q1, s, scaled = solve_fitted(J, r, w_com, J_a, w_arm, v_fist, arm, eps2, lam2_max,
                                         v_max)
        n_scaled += int(scaled)
        out, any_out = kernels.outward(q_t, qd, dt, mid, half)
        out &= w_com > 0.0  # a joint already locked cannot be locked again
        any_out = bool(out.any())
    return qd, q1, J, r, s, locked, n_scaled


def warm_up(n: int = 21) -> None:
    """Compile (or load from numba's cache) :func:`ik_tick` for the IK's array types."""
    x = np.zeros(18)
    sole_rot = np.zeros((2, 4, 4))[:, :3, :3]  # as Kinematics holds them: views of H_sole
    sole_rot[:] = np.eye(3)
    z, zi = np.zeros(n), np.zeros(n, dtype=np.int64)
    eye2 = np.tile(np.eye(3), (2, 1, 1))
    target_positions(x, np.zeros((18, n)), z, z, x)
    for arm in (True, False):
        ik_tick(np.zeros((18, n)), x, sole_rot, z, np.zeros((12, 18)), np.zeros(3), eye2,
                1.0, z + 1.0, z + 1.0, np.zeros(3), np.zeros(3), arm, 1e-4, 1e-4, 1e-3,
                z, z + 1.0, z + 1.0, zi)
