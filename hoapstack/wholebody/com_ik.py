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

Evaluation (one tick, few numpy calls). J is one product of a constant 0/+-1
selection matrix with the kinematics' stacked Jacobian, written next to r' in
one buffer [J | r'], so that a single product gives J^# [J | r'] = [J^# J | q'_1]
(q'_1 = J^# r'), and a second J_a [J^# J | q'_1] gives J_a J^# J (hence
J_a N = J_a - J_a J^# J) and J_a q'_1 together; [J^# J | q'_1] [-k; 1] + k
is the whole solution q'_1 + N k. The 3 x 3 inverse of the fist task is the closed
form (:mod:`.damped`). When no joint is near its speed or position limit (the
usual tick) one test over [q'; q + q' dt] skips the limit handling.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hoapstack.constants import TICK
from hoapstack.model import Hoap2Model
from hoapstack.wholebody.damped import damped_inverse, damped_inverse3
from hoapstack.wholebody.kinematics import Kinematics, log3

RIGHT_ARM = ("r_shoulder_pitch", "r_shoulder_roll", "r_shoulder_yaw", "r_elbow")


@dataclass(frozen=True, slots=True)
class IkWeights:
    """Joint costs (large = moves less) of the two tasks."""

    com_right_arm: float = 100.0
    arm_waist: float = 3.0
    other: float = 1.0


def _selection(n_all: int = 18) -> np.ndarray:
    """T with J = T J_all: rows [J_C - J_rv; J_C - J_lv; J_rw; J_lw] from the stacked
    kinematics Jacobian (rows 0:3 CoM, 3:6 fist, 6:12 left [v; w], 12:18 right [v; w])."""
    T = np.zeros((12, n_all))
    eye = np.eye(3)
    T[0:3, 0:3], T[0:3, 12:15] = eye, -eye
    T[3:6, 0:3], T[3:6, 6:9] = eye, -eye
    T[6:9, 15:18] = eye
    T[9:12, 9:12] = eye
    return T


def _floats3(v) -> tuple[float, float, float]:
    """A 3-vector (array or sequence) as three floats."""
    if isinstance(v, np.ndarray):
        return v.tolist()
    x, y, z = v
    return float(x), float(y), float(z)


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

    def __init__(self, model: Hoap2Model, dt: float = TICK, weights: IkWeights = IkWeights(),
                 feedback: float = 20.0, eps: float = 0.01, lam_max: float = 0.01,
                 limit_margin: float = 0.005):
        self.model, self.dt, self.weights, self.feedback = model, dt, weights, feedback
        self.eps2, self.lam2_max = eps * eps, lam_max * lam_max
        n = self._n = len(model.joint_names)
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
        self._T = _selection(len(self.kin.J_all))
        # [J | r'] in one buffer (see the module docstring), stored transposed so that
        # every product can write into a C-contiguous block (np.dot(..., out=) needs that
        # and costs half of np.matmul's dispatch); J and r are views into it
        self._JrT = np.zeros((n + 1, 12))
        self.J = self._JrT[:n].T
        self.r = self._JrT[n]
        self.limit_counts = np.zeros(n, dtype=int)
        self.speed_scalings = 0
        self.vmax = np.asarray(model.velocity_limit, dtype=float) * 0.98
        self._check = np.zeros((2, n))
        self._check_bound = np.stack([self.vmax, self._half - 1e-12])
        self.min_eig = np.inf  # smallest eigenvalue estimate of J W^-1 J^T in the last solve
        self._q1: np.ndarray | None = None  # the primary part of the last solution (arm task on)
        self._feet_rel = np.zeros(3)     # held p_l - p_r (torso axes)
        self._feet_rel_xyz = (0.0, 0.0, 0.0)
        self._feet_rot = np.zeros((2, 3, 3))
        self._feet_rot_T = np.zeros((2, 3, 3))
        # positions at the target posture (set by prepare): CoM, fist, left and right sole
        self.pos_t = (0.0,) * 12
        self._rot_shift = (0.0,) * 6  # small rotations of the left and right sole
        # work buffers of the solve
        self._dq = np.zeros(n)
        self._lin = np.zeros(len(self.kin.J_all))
        self._JW = np.zeros((12, n))
        self._A = np.zeros((12, 12))
        self._A_diag = self._A.reshape(-1)[::13]  # a view of its diagonal
        self._Jp = np.zeros((n, 12))
        self._Z = np.zeros((n, n + 1))
        self._Y = np.zeros((3, n + 1))
        self._Jhat = np.zeros((3, n))
        self._JhW = np.zeros((3, n))
        self._xk = np.ones(n + 1)

    def hold_feet(self, q: np.ndarray) -> None:
        """Take the feet's relative placement at posture q as the one to hold."""
        k = self.kin
        k.update(q)
        self._feet_rel[:] = k.sole_pos[k.LEFT] - k.sole_pos[k.RIGHT]
        self._feet_rel_xyz = tuple(self._feet_rel.tolist())
        self._feet_rot[:] = k.sole_rot
        self._feet_rot_T[:] = np.transpose(self._feet_rot, (0, 2, 1))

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
        mrad errors). The positions are kept as floats (``pos_t``: CoM, fist, left
        sole, right sole, 12 floats); :attr:`com_t` etc. give them as arrays.
        """
        k = self.kin
        if q_kin is None:
            k.update(q)
        (lx, ly, lz), (rx, ry, rz) = k.sole_pos.tolist()
        cx, cy, cz = k.com.tolist()
        fx, fy, fz = k.fist.tolist()
        if q_kin is None:
            self.pos_t = (cx, cy, cz, fx, fy, fz, lx, ly, lz, rx, ry, rz)
            self._rot_shift = (0.0,) * 6
        else:
            np.subtract(q, q_kin, out=self._dq)
            d = np.dot(k.J_all, self._dq, out=self._lin).tolist()  # CoM, fist, left, right
            self.pos_t = (cx + d[0], cy + d[1], cz + d[2], fx + d[3], fy + d[4], fz + d[5],
                          lx + d[6], ly + d[7], lz + d[8], rx + d[12], ry + d[13], rz + d[14])
            self._rot_shift = (d[9], d[10], d[11], d[15], d[16], d[17])  # left w, right w
        np.dot(k.J_all.T, self._T.T, out=self._JrT[:self._n])  # J^T = J_all^T T^T

    @property
    def com_t(self) -> np.ndarray:
        """CoM [m] at the target posture of the last :meth:`prepare`, (3,), torso frame."""
        return np.array(self.pos_t[0:3])

    @property
    def fist_t(self) -> np.ndarray:
        """Right fist [m] at the target posture, (3,)."""
        return np.array(self.pos_t[3:6])

    @property
    def sole_pos_t(self) -> np.ndarray:
        """Left and right sole positions [m] at the target posture, (2, 3)."""
        return np.array(self.pos_t[6:12]).reshape(2, 3)

    def solve_prepared(self, q: np.ndarray, v_com: np.ndarray, v_fist: np.ndarray | None):
        """:meth:`solve` after :meth:`prepare` (same arguments and result)."""
        self._build_task(v_com)
        qd = self._solve_weighted(self.w_com, self.w_arm, v_fist)
        if self._inside(q, qd):  # the usual tick: no speed or limit handling needed
            return qd, 0
        qd = self._fit_speed(qd)
        out = self._outward(q, qd)
        if out is None:
            return qd, 0
        w_com, w_arm = self.w_com.copy(), self.w_arm.copy()
        locked = 0
        for _ in range(3):
            w_com[out] = 0.0
            w_arm[out] = 0.0
            self.limit_counts += out
            locked += int(out.sum())
            qd = self._fit_speed(self._solve_weighted(w_com, w_arm, v_fist))
            out = self._outward(q, qd)
            if out is not None:
                out &= w_com > 0
                if not out.any():
                    out = None
            if out is None:
                break
        return qd, locked

    def _inside(self, q: np.ndarray, qd: np.ndarray) -> bool:
        """True when no joint is over its speed (|q'| > vmax) or in its limit band
        (|q + q' dt - mid| > half): then :meth:`_fit_speed` and :meth:`_outward` would
        change nothing. Both tests in one pass over the rows [q'; q - mid + q' dt]; the
        band bound is 1e-12 rad tighter, so rounding never hides a joint from them."""
        X = self._check
        np.subtract(q, self._mid, out=X[1])
        X[1] += qd * self.dt
        X[0] = qd
        return np.count_nonzero(np.abs(X) > self._check_bound) == 0

    def _outward(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray | None:
        """Joints whose next target would enter the limit margin while moving outwards.

        In the band iff |q + q' dt - mid| > half; None when no joint is (the usual case).
        """
        off = qd * self.dt
        off += q
        off -= self._mid
        if np.count_nonzero(np.abs(off) > self._half) == 0:
            return None
        out = (np.abs(off) > self._half) & (off * qd > 0)  # in the band: which way is it going?
        return out if out.any() else None

    def _fit_speed(self, qd: np.ndarray) -> np.ndarray:
        """Scale the null-space (arm) part so that |q'_i| <= the velocity limit.

        The last solve's primary part q'_1 is ``self._q1`` (None without an arm task);
        the arm part is q' - q'_1 = N k.
        """
        over = np.abs(qd) > self.vmax
        if self._q1 is None or np.count_nonzero(over) == 0:
            return qd
        base = self._q1
        arm = qd - base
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
        # drift: d/dt (p_l - p_r) = rows_r - rows_l should be -K e (3-vectors in floats)
        lx, ly, lz, rx, ry, rz = self.pos_t[6:12]
        hx, hy, hz = self._feet_rel_xyz
        c = 0.5 * K
        ex, ey, ez = c * ((lx - rx) - hx), c * ((ly - ry) - hy), c * ((lz - rz) - hz)
        vx, vy, vz = _floats3(v_com)
        # orientation error in torso axes, log(R R_held^T), to first order at the target
        M = np.matmul(k.sole_rot, self._feet_rot_T)  # both feet at once, (2, 3, 3)
        sl0, sl1, sl2, sr0, sr1, sr2 = self._rot_shift
        Ml, Mr = M.tolist()
        wr0, wr1, wr2 = log3(Mr)
        wl0, wl1, wl2 = log3(Ml)
        r[:] = (vx - ex, vy - ey, vz - ez, vx + ex, vy + ey, vz + ez,
                -K * (wr0 + sr0), -K * (wr1 + sr1), -K * (wr2 + sr2),
                -K * (wl0 + sl0), -K * (wl1 + sl1), -K * (wl2 + sl2))

    def _solve_weighted(self, w_com, w_arm, v_fist):
        n = self._n
        JW = np.multiply(self.J, w_com, out=self._JW)      # J W^-1, (12, 21)
        Ainv, self.min_eig = damped_inverse(np.dot(JW, self._JrT[:n], out=self._A),
                                            self.eps2, self.lam2_max, self._A_diag)
        Jp = np.dot(JW.T, Ainv, out=self._Jp)              # J#, (21, 12)
        Z = np.dot(Jp, self._JrT.T, out=self._Z)           # [J# J | q'_1], (21, 22)
        self._q1 = None
        if v_fist is None:
            return Z[:, n].copy()
        Ja = self.kin.J_fist
        Y = np.dot(Ja, Z, out=self._Y)                     # [J_a J# J | J_a q'_1], (3, 22)
        Jhat = np.subtract(Ja, Y[:, :n], out=self._Jhat)   # J_a N, (3, 21)
        JhW = np.multiply(Jhat, w_arm, out=self._JhW)
        Binv, _ = damped_inverse3(JhW.dot(Jhat.T).tolist(), self.eps2, self.lam2_max)
        fx, fy, fz = _floats3(v_fist)
        y0, y1, y2 = Y[:, n].tolist()
        e0, e1, e2 = fx - y0, fy - y1, fz - y2             # r_a' - J_a q'_1
        b = Binv
        u = (b[0] * e0 + b[1] * e1 + b[2] * e2, b[3] * e0 + b[4] * e1 + b[5] * e2,
             b[6] * e0 + b[7] * e1 + b[8] * e2)            # B^-1 e
        xk = self._xk                                       # [-k; 1], k = W_a^-1 Jhat^T B^-1 e
        np.dot((-u[0], -u[1], -u[2]), JhW, out=xk[:n])
        self._q1 = Z[:, n]
        qd = Z.dot(xk)                                      # q'_1 - J# J k
        qd -= xk[:n]                                        # + k: q'_1 + N k
        return qd
