"""CoM-Jacobian redundancy resolution in double support (Sugihara & Nakamura 2002).

Torso frame as base, both feet on the ground. A foot that stays still in the
world while the torso translates without rotating sees the CoM move by the
world CoM velocity: d/dt (r_C - r_f) = v_C (torso axes). Holding the feet
also in orientation means each foot's angular velocity relative to the torso
is zero, which (both feet fixed in the world) keeps the torso from rotating
and makes the torso axes a fixed rotation of the world's. The primary task
(12 rows) is therefore

.. math::

    J = \\begin{bmatrix} J_C - J_{r,v} \\\\ J_C - J_{l,v} \\\\ J_{r,\\omega} \\\\ J_{l,\\omega}
        \\end{bmatrix},\\quad
    r' = \\begin{bmatrix} v_C + e_r \\\\ v_C + e_l \\\\ \\omega_r \\\\ \\omega_l \\end{bmatrix}

where e_r, e_l, w_r, w_l are small feedback terms that remove the drift of the
integrated posture (the feet's relative position and orientation kept at
their values at :meth:`ComIk.hold_feet`). Solution with the right-arm
(fist position) task in the null space:

.. math::

    q' = J^\\# r' + N k,\\quad J^\\# = W^{-1} J^T (J W^{-1} J^T + \\lambda^2 I)^{-1},
    \\quad N = I - J^\\# J

    k = \\hat J^\\#_a (r_a' - J_a J^\\# r'),\\quad \\hat J_a = J_a N

Weight convention: **w_i is a cost** (a large w_i moves joint i less); the
code stores and applies W^{-1}. CoM task: right-arm joints cost 100 (the
paper's 0.01 used as an inverse weight), others 1. Arm task: waist cost 3,
others 1 (the paper's numbers as costs). Damping: lambda^2 grows as the
smallest eigenvalue s of J W^{-1} J^T (estimated as 1/||(J W^{-1} J^T)^{-1}||_F)
falls below eps^2 (Nakamura): lambda^2 = lambda_max^2 (1 - s / eps^2).

Joint limits: a joint whose next target would pass within ``limit_margin``
of a limit while moving outwards is locked for this tick (its inverse
weight set to 0 in both tasks and the solution recomputed), and counted in
``limit_counts``. Velocity limits: when the arm task would drive a joint past
its velocity limit, the null-space (arm) part is scaled down, q' = q'_1 + s N k
with the largest s <= 1 that fits, counted in ``speed_scalings``; the
balance (primary) part is never scaled. Nothing is clipped afterwards.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from hoapstack.model import Hoap2Model
from hoapstack.wholebody.kinematics import Kinematics

RIGHT_ARM = ("r_shoulder_pitch", "r_shoulder_roll", "r_shoulder_yaw", "r_elbow")


@dataclass(frozen=True, slots=True)
class IkWeights:
    """Joint costs (large = moves less) of the two tasks."""

    com_right_arm: float = 100.0
    arm_waist: float = 3.0
    other: float = 1.0


try:  # numpy's inverse without its Python wrapper (~4 us instead of ~14 us for 12 x 12)
    from numpy.linalg import _umath_linalg

    def _inv(A: np.ndarray) -> np.ndarray:
        A.flat[:: len(A) + 1] += 1e-12  # never exactly singular (no LAPACK warning)
        return _umath_linalg.inv(A, signature="d->d")
except ImportError:  # pragma: no cover - other numpy layouts
    _inv = np.linalg.inv


def _damped_inverse(A: np.ndarray, eps2: float, lam2_max: float):
    """(A + lambda^2 I)^-1 of a symmetric PSD matrix, lambda^2 = lam2_max (1 - s/eps2) for s < eps2.

    s is estimated cheaply as 1 / ||A^-1||_F, a lower bound on the smallest
    eigenvalue within a factor sqrt(n) (no eigen-decomposition in the 1 kHz path).

    Returns the inverse and the estimate s.
    """
    inv = _inv(A)
    flat = inv.ravel()
    norm2 = float(flat @ flat)
    s = 1.0 / np.sqrt(norm2) if np.isfinite(norm2) and norm2 > 0 else 0.0
    if s < eps2:
        lam2 = lam2_max * (1.0 - s / eps2)
        inv = _inv(A + lam2 * np.eye(len(A)))
    return inv, s


class ComIk:
    """One tick of the whole-body redundancy resolution.

    Args:
        model: the nominal model.
        dt: tick [s] (for the joint-limit look-ahead).
        weights: joint costs.
        feedback: gain [1/s] of the feet drift correction.
        eps: damping starts when the smallest eigenvalue of J W^-1 J^T is below eps^2
            (crouched: 6e-4; 1e-4 is reached at knees ~0.25 rad, 0 with straight legs).
        lam_max: maximum damping.
        limit_margin: distance to a joint limit [rad] at which an outward-moving joint locks.
    """

    def __init__(self, model: Hoap2Model, dt: float = 0.001, weights: IkWeights = IkWeights(),
                 feedback: float = 20.0, eps: float = 0.01, lam_max: float = 0.01,
                 limit_margin: float = 0.005):
        self.model, self.dt, self.weights, self.feedback = model, dt, weights, feedback
        self.eps2, self.lam2_max = eps * eps, lam_max * lam_max
        n = len(model.joint_names)
        arm = [model.joint_index(j) for j in RIGHT_ARM]
        waist = model.joint_index("waist")
        self.w_com = np.full(n, 1.0 / weights.other)
        self.w_com[arm] = 1.0 / weights.com_right_arm
        self.w_arm = np.full(n, 1.0 / weights.other)
        self.w_arm[waist] = 1.0 / weights.arm_waist
        self.lo = model.lower + limit_margin
        self.hi = model.upper - limit_margin
        self._mid, self._half = 0.5 * (self.lo + self.hi), 0.5 * (self.hi - self.lo)
        self.kin = Kinematics(model)
        self.J = np.zeros((12, n))
        self.r = np.zeros(12)
        self.limit_counts = np.zeros(n, dtype=int)
        self.speed_scalings = 0
        self.vmax = np.asarray(model.velocity_limit, dtype=float) * 0.98
        self.min_eig = np.inf  # smallest eigenvalue estimate of J W^-1 J^T in the last solve
        self._arm: np.ndarray | None = None  # the null-space (arm) part of the last solution
        self._feet_rel = np.zeros(3)     # held p_l - p_r (torso axes)
        self._feet_rot = np.zeros((2, 3, 3))
        # positions at the target posture (set by prepare)
        self.com_t, self.fist_t = np.zeros(3), np.zeros(3)
        self.sole_pos_t, self._rot_shift = np.zeros((2, 3)), np.zeros((2, 3))

    def hold_feet(self, q: np.ndarray) -> None:
        """Take the feet's relative placement at posture q as the one to hold."""
        k = self.kin
        k.update(q)
        self._feet_rel[:] = k.sole_pos[k.LEFT] - k.sole_pos[k.RIGHT]
        self._feet_rot[:] = k.sole_rot
        self._feet_rot_T = np.ascontiguousarray(np.transpose(self._feet_rot, (0, 2, 1)))

    def solve(self, q: np.ndarray, v_com: np.ndarray, v_fist: np.ndarray | None = None):
        """Joint velocities q' [rad/s], (21,) for CoM velocity v_com [m/s] (torso axes).

        Args:
            q: current target posture [rad], (21,).
            v_com: desired CoM velocity over the feet [m/s], (3,), torso axes.
            v_fist: desired right-fist velocity [m/s], (3,), torso frame; None for no arm task.

        Returns:
            q' (21,) and the number of joints locked at a limit in this tick.
        """
        self.prepare(q)
        return self.solve_prepared(q, v_com, v_fist)

    def prepare(self, q: np.ndarray, q_kin: np.ndarray | None = None) -> None:
        """Task Jacobian and the target posture's positions, from one kinematics pass.

        With ``q_kin`` given, ``self.kin`` already holds the kinematics at q_kin (the
        measured posture, computed once per tick for the estimator too): the Jacobians
        are taken there and the positions at q by first order, p(q) = p(q_kin) + J (q - q_kin),
        and the feet's orientation errors log(R R_held^T) likewise shifted by J_w (q - q_kin);
        the neglected terms are second order in the servo tracking error (~1e-6 m for
        mrad errors).
        """
        k = self.kin
        if q_kin is None:
            k.update(q)
            self.com_t[:] = k.com
            self.fist_t[:] = k.fist
            self.sole_pos_t[:] = k.sole_pos
            self._rot_shift[:] = 0.0
        else:
            lin = k.J_all @ (q - q_kin)  # (18,): CoM, fist, left [v; w], right [v; w]
            np.add(k.com, lin[0:3], out=self.com_t)
            np.add(k.fist, lin[3:6], out=self.fist_t)
            np.add(k.sole_pos[0], lin[6:9], out=self.sole_pos_t[0])
            np.add(k.sole_pos[1], lin[12:15], out=self.sole_pos_t[1])
            self._rot_shift[0] = lin[9:12]   # small rotation of each sole to the target
            self._rot_shift[1] = lin[15:18]  # posture (torso axes)
        J = self.J
        L, R = k.LEFT, k.RIGHT
        np.subtract(k.J_com, k.J_sole[R, :3], out=J[0:3])
        np.subtract(k.J_com, k.J_sole[L, :3], out=J[3:6])
        J[6:9] = k.J_sole[R, 3:]
        J[9:12] = k.J_sole[L, 3:]

    def solve_prepared(self, q: np.ndarray, v_com: np.ndarray, v_fist: np.ndarray | None):
        """:meth:`solve` after :meth:`prepare` (same arguments and result)."""
        self._build_task(v_com)
        qd = self._fit_speed(self._solve_weighted(self.w_com, self.w_arm, v_fist))
        out = self._outward(q, qd)
        if not out.any():
            return qd, 0
        w_com, w_arm = self.w_com.copy(), self.w_arm.copy()
        locked = 0
        for _ in range(3):
            w_com[out] = 0.0
            w_arm[out] = 0.0
            self.limit_counts += out
            locked += int(out.sum())
            qd = self._fit_speed(self._solve_weighted(w_com, w_arm, v_fist))
            out = self._outward(q, qd) & (w_com > 0)
            if not out.any():
                break
        return qd, locked

    def _outward(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """Joints whose next target would enter the limit margin while moving outwards."""
        nxt = q + qd * self.dt
        off = nxt - self._mid
        out = np.abs(off) > self._half  # in a margin band at all (rare): which way is it going?
        if out.any():
            out &= off * qd > 0
        return out

    def _fit_speed(self, qd: np.ndarray) -> np.ndarray:
        """Scale the null-space part (``self._arm``) so that |q'_i| <= the velocity limit."""
        over = np.abs(qd) > self.vmax
        if not over.any() or self._arm is None:
            return qd
        base, arm = qd - self._arm, self._arm
        # largest s in [0, 1] with |base + s arm| <= vmax for every joint
        s = 1.0
        for i in np.flatnonzero(over):
            if arm[i] == 0.0:
                continue
            bound = (np.sign(arm[i]) * self.vmax[i] - base[i]) / arm[i]
            s = min(s, max(0.0, bound))
        self.speed_scalings += 1
        return base + s * arm

    # -- internals -------------------------------------------------------------
    def _build_task(self, v_com: np.ndarray) -> None:
        r, K, k = self.r, self.feedback, self.kin
        pos = self.sole_pos_t
        # drift: d/dt (p_l - p_r) = rows_r - rows_l should be -K e
        e = (pos[0] - pos[1]) - self._feet_rel
        e *= 0.5 * K
        np.subtract(v_com, e, out=r[0:3])
        np.add(v_com, e, out=r[3:6])
        # orientation error in torso axes, log(R R_held^T), to first order at the target
        M = np.matmul(k.sole_rot, self._feet_rot_T)  # both feet at once, (2, 3, 3)
        r[6:9] = pin.log3(M[1])
        r[9:12] = pin.log3(M[0])
        r[6:9] += self._rot_shift[1]
        r[9:12] += self._rot_shift[0]
        r[6:12] *= -K

    def _solve_weighted(self, w_com, w_arm, v_fist):
        J, r = self.J, self.r
        JW = J * w_com                     # J W^-1, (12, 21)
        Ainv, self.min_eig = _damped_inverse(JW @ J.T, self.eps2, self.lam2_max)
        Jp = JW.T @ Ainv                   # J#, (21, 12)
        qd = Jp @ r
        self._arm = None
        if v_fist is None:
            return qd
        Ja = self.kin.J_fist
        Jhat = Ja - (Ja @ Jp) @ J          # J_a N, (3, 21)
        JhW = Jhat * w_arm
        Binv, _ = _damped_inverse(JhW @ Jhat.T, self.eps2, self.lam2_max)
        kvec = JhW.T @ (Binv @ (v_fist - Ja @ qd))
        self._arm = kvec - Jp @ (J @ kvec)  # N k
        return qd + self._arm

