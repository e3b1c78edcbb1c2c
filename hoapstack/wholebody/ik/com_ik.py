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
    r' = \\begin{bmatrix} v_C - e_p \\\\ v_C + e_p \\\\ -K e_r \\\\ -K e_l \\end{bmatrix}

with the feedback terms that remove the drift of the integrated posture (the
feet's relative placement is held at its value at :meth:`ComIk.hold_feet`):

.. math::

    e_p = \\tfrac{K}{2} \\left[(p_l - p_r) - (p_l - p_r)_{held}\\right],\\qquad
    e_f = \\log(R_f R_{f,held}^T)

(rows 0:3 minus rows 3:6 give d/dt (p_l - p_r) = -K [(p_l - p_r) - (p_l - p_r)_held]).
Solution with the right-arm (fist position) task in the null space:

.. math::

    q' = q'_1 + N k,\\quad q'_1 = J^\\# r',\\quad
    J^\\# = W^{-1} J^T (J W^{-1} J^T + \\lambda^2 I)^{-1},\\quad N = I - J^\\# J

    k = W_a^{-1} \\hat J_a^T (\\hat J_a W_a^{-1} \\hat J_a^T + \\lambda^2 I)^{-1}
        (r_a' - J_a q'_1),\\qquad \\hat J_a = J_a N

Weight convention: **w_i is a cost** (a large w_i moves joint i less); the
code stores and applies W^{-1}. CoM task: right-arm joints cost 100 (the
paper's 0.01 used as an inverse weight), others 1. Arm task: waist cost 3,
others 1 (the paper's numbers as costs). Damping (:mod:`.damped`): lambda^2
grows as the smallest eigenvalue s of J W^{-1} J^T (estimated as
1/||(J W^{-1} J^T)^{-1}||_F) falls below eps^2 (Nakamura):
lambda^2 = lambda_max^2 (1 - s / eps^2).

Joint limits: a joint whose next target would pass within ``limit_margin``
of a limit while moving outwards is locked for this tick (its inverse
weight set to 0 in both tasks and the solution recomputed), and counted in
``limit_counts``. Velocity limits: when the arm task would drive a joint past
its velocity limit, the null-space (arm) part is scaled down, q' = q'_1 + s N k
with the largest s <= 1 that fits, counted in ``speed_scalings``; the
balance (primary) part is never scaled. Nothing is clipped afterwards.

Evaluation: J = S J_all, one product of a constant 0/+-1 selection matrix S
(:func:`task_selection`) with the kinematics' stacked Jacobian; the target
posture's positions are one product too (:meth:`ComIk.prepare`). The solve
above (pseudo-inverse, damping, null space) runs as the compiled kernels of
:mod:`.kernels`, which are these formulas line for line (tested against numpy).
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from hoapstack.constants import TICK
from hoapstack.model import Hoap2Model
from hoapstack.wholebody.ik import kernels, tick_kernel
from hoapstack.wholebody.ik.ik_state import (
    RIGHT_ARM,
    HeldFeet,
    IkCounters,
    IkWeights,
    InverseWeights,
    JointBounds,
    TargetPositions,
)
from hoapstack.wholebody.kinematics import Kinematics

__all__ = ["LEFT", "RIGHT", "RIGHT_ARM", "ComIk", "HeldFeet", "IkCounters", "IkWeights",
           "InverseWeights", "JointBounds", "TargetPositions", "task_jacobian", "task_selection"]


LEFT, RIGHT = Kinematics.LEFT, Kinematics.RIGHT
_DEFAULT_WEIGHTS = IkWeights()


def task_selection() -> np.ndarray:
    """S with J = S J_all (module docstring), (12, 18): rows of 0 and +-1 that pick
    J_C - J_{r,v}, J_C - J_{l,v}, J_{r,w}, J_{l,w} out of the kinematics' stacked
    Jacobian (rows 0:3 CoM, 3:6 fist, 6:12 left sole [v; w], 12:18 right sole [v; w]).
    Exact: each element of S J_all is one difference or one copy."""
    I = np.eye(3)  # noqa: E741 - the identity, as in the equations
    S = np.zeros((12, 18))
    S[0:3, 0:3], S[0:3, 12:15] = I, -I  # J_C - J_{r,v}
    S[3:6, 0:3], S[3:6, 6:9] = I, -I    # J_C - J_{l,v}
    S[6:9, 15:18] = I                   # J_{r,w}
    S[9:12, 9:12] = I                   # J_{l,w}
    S.setflags(write=False)
    return S


TASK_SELECTION = task_selection()


def task_jacobian(k: Kinematics) -> np.ndarray:
    """J of the primary task (module docstring), (12, 21): J = S J_all."""
    return TASK_SELECTION @ k.J_all


class ComIk:
    """One tick of the whole-body redundancy resolution.

    Args:
        model: the nominal model.
        dt: tick [s] (for the joint-limit look-ahead).
        weights: joint costs.
        feedback: gain K [1/s] of the feet drift correction.
        eps: damping starts when the smallest eigenvalue of J W^-1 J^T is below eps^2
            (crouched: 6e-4; 1e-4 is reached at knees ~0.25 rad, 0 with straight legs).
        lam_max: maximum damping.
        limit_margin: distance to a joint limit [rad] at which an outward-moving joint locks.

    Attributes:
        J, r: the primary task's Jacobian (12, 21) and velocity r' (12,) of the last tick.
        min_eig: the estimate s of the smallest eigenvalue of J W^-1 J^T in the last solve.
    """

    def __init__(self, model: Hoap2Model, dt: float = TICK, weights: IkWeights = _DEFAULT_WEIGHTS,
                 feedback: float = 20.0, eps: float = 0.01, lam_max: float = 0.01,
                 limit_margin: float = 0.005):
        self.model, self.dt, self.weights, self.feedback = model, dt, weights, feedback
        self.eps2, self.lam2_max = eps * eps, lam_max * lam_max
        self.W = InverseWeights.from_costs(model, weights)
        self.bounds = JointBounds.from_limits(model.lower + limit_margin,
                                              model.upper - limit_margin,
                                              np.asarray(model.velocity_limit) * 0.98)
        self.kin = Kinematics(model)
        self.held = HeldFeet()
        self.target = TargetPositions.from_stacked(np.zeros(18))
        self.counters = IkCounters(np.zeros(len(model.joint_names), dtype=int))
        self.J = np.zeros((12, len(model.joint_names)))
        self.r = np.zeros(12)
        self.min_eig = np.inf
        self._q1: np.ndarray | None = None  # the primary part of the last solve (arm task on)
        # compile (or load) the solve's kernels now, not on the first tick
        kernels.warm_up(self.J, self.r, self.W.com, self.kin.J_fist, self.W.arm)
        tick_kernel.warm_up(len(model.joint_names))

    # -- public ------------------------------------------------------------------
    @property
    def limit_counts(self) -> np.ndarray:
        """Per joint: ticks on which the joint was locked at a limit, (21,)."""
        return self.counters.limit_counts

    @property
    def speed_scalings(self) -> int:
        """Ticks on which the arm part was scaled down to the velocity limits."""
        return self.counters.speed_scalings

    @property
    def primary_velocity(self) -> np.ndarray | None:
        """q'_1 [rad/s], (21,), of the last solve with the arm task (None without one):
        ``q' - primary_velocity`` is the arm's null-space part (s N k)."""
        return self._q1

    @property
    def com_t(self) -> np.ndarray:
        """CoM [m] at the target posture of the last :meth:`prepare`, (3,), torso frame."""
        return self.target.com

    @property
    def fist_t(self) -> np.ndarray:
        """Right fist [m] at the target posture, (3,)."""
        return self.target.fist

    @property
    def sole_pos_t(self) -> np.ndarray:
        """Left and right sole positions [m] at the target posture, (2, 3)."""
        return self.target.sole_pos

    def hold_feet(self, q: np.ndarray) -> None:
        """Take the feet's relative placement at posture q [rad] as the one to hold."""
        k = self.kin
        k.update(q)
        self.held = HeldFeet.at(k.sole_pos[LEFT] - k.sole_pos[RIGHT], k.sole_rot)

    def solve(self, q: np.ndarray, v_com: np.ndarray,
              v_fist: np.ndarray | None = None) -> tuple[np.ndarray, int]:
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
        are taken there and the positions at q by first order,

        .. math::

            p(q) = p(q_{kin}) + J_p\\,(q - q_{kin}),

        and the feet's orientation errors log(R R_held^T) likewise shifted by
        J_w (q - q_kin); the neglected terms are second order in the servo tracking
        error (~1e-6 m for mrad errors). The positions are in :attr:`target`.
        """
        k = self.kin
        if q_kin is None:
            k.update(q)
            q_kin = q
        # every position (and each sole's rotation from q_kin) at once, in J_all's rows,
        # into the target's stacked buffer (its fields are views of it)
        np.add(k.x_all, k.J_all @ (q - q_kin), out=self.target.x)
        self.J = task_jacobian(k)

    def record_solve(self, J: np.ndarray, r: np.ndarray, min_eig: float,
                     q1: np.ndarray | None, scaled: int) -> None:
        """Keep what a compiled solve gives, as the readable solve keeps it: J, r', s,
        q'_1 (None without an arm task) and the solves whose arm part was scaled (the
        locked joints are already in ``limit_counts``)."""
        self.J, self.r, self.min_eig, self._q1 = J, r, min_eig, q1
        self.counters.speed_scalings += scaled

    def solve_prepared(self, q: np.ndarray, v_com: np.ndarray,
                       v_fist: np.ndarray | None) -> tuple[np.ndarray, int]:
        """:meth:`solve` after :meth:`prepare` (same arguments and result)."""
        self._build_task(v_com)
        W = self.W
        qd = self._fit_speed(self._solve_weighted(W, v_fist))
        out = self._outward(q, qd)
        locked = 0
        for _ in range(tick_kernel.LOCK_ROUNDS):
            if out is None:
                break
            W = W.locking(out)
            self.counters.limit_counts += out
            locked += int(out.sum())
            qd = self._fit_speed(self._solve_weighted(W, v_fist))
            out = self._outward(q, qd)
            if out is not None:
                out &= W.com > 0  # a joint already locked cannot be locked again
                if not out.any():
                    out = None
        return qd, locked

    # -- internals ---------------------------------------------------------------
    def _build_task(self, v_com: np.ndarray) -> None:
        """r' of the module docstring, (12,), from the target positions and the held feet."""
        K, t, held = self.feedback, self.target, self.held
        v_com = np.asarray(v_com, dtype=float)
        # orientation errors e_f = log(R_f R_f,held^T) in torso axes at the kinematics'
        # posture (both feet in one product), shifted to the target
        R_err = self.kin.sole_rot @ held.rot_T  # (2, 3, 3)
        e_r = pin.log3(R_err[RIGHT]) + t.sole_rot_shift[RIGHT]
        e_l = pin.log3(R_err[LEFT]) + t.sole_rot_shift[LEFT]
        self.r = kernels.task_velocity(v_com, t.sole_pos, held.rel, e_r, e_l, K)

    def _solve_weighted(self, W: InverseWeights, v_fist: np.ndarray | None) -> np.ndarray:
        """q' = q'_1 + N k of the module docstring with the inverse weights W.

        The two halves are the compiled kernels of :mod:`.kernels` (the same formulas).
        """
        if v_fist is None:
            _, q1, self.min_eig = kernels.primary_solve(self.J, self.r, W.com, self.eps2,
                                                        self.lam2_max)
            self._q1 = None
            return q1
        self._q1, qd, self.min_eig = kernels.arm_solve(self.J, self.r, W.com, self.kin.J_fist,
                                                       W.arm, np.asarray(v_fist, dtype=float),
                                                       self.eps2, self.lam2_max)
        return qd

    def _outward(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray | None:
        """Joints whose next target q + q' dt enters the limit band while moving outwards.

        In the band iff |q + q' dt - mid| > half; None when no joint is (the usual case).
        """
        out, any_out = kernels.outward(q, qd, self.dt, self.bounds.mid, self.bounds.half)
        return out if any_out else None

    def _fit_speed(self, qd: np.ndarray) -> np.ndarray:
        """Scale the null-space (arm) part so that |q'_i| <= the velocity limit.

        With the last solve's primary part q'_1 (``self._q1``; None without an arm task)
        and the arm part N k = q' - q'_1: q'_1 + s N k with the largest s in [0, 1] such
        that |q'_1,i + s (N k)_i| <= v_max,i for every joint i over its limit.
        """
        if self._q1 is None:
            return qd
        qd, scaled = kernels.fit_speed(self._q1, qd, self.bounds.v_max)
        self.counters.speed_scalings += scaled
        return qd
