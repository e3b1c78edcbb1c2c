"""Run a controller's step 1 as the compiled :func:`.kernels.sense` (:func:`sense`) and its
steps 2-5 as :func:`.kernels.balance` (:class:`CompiledBalance`).

:class:`CompiledBalance` is made at the controller's first frame, when the PID's
gains, the polygons, the held feet, the height and the fist's start are fixed: it
builds the constant parts of the kernel's arguments once, and each tick passes the
state arrays of the PID and the compensation (which the kernel updates in place, as
their own ``step`` methods do) and keeps what the kernel returns where the readable
path keeps it (the IK's J, r', s, q'_1 and counters, the compensation's saturations).
"""

from __future__ import annotations

import numpy as np

from hoapstack.hal.types import SensorFrame
from hoapstack.wholebody.com_bias import ComBiasEstimate
from hoapstack.wholebody.estimator import FlatFeetEstimator
from hoapstack.wholebody.ik.com_ik import TASK_SELECTION, ComIk
from hoapstack.wholebody.ip_pid import InvertedPendulumPid
from hoapstack.wholebody.kinematics import Kinematics
from hoapstack.wholebody.punch import PunchTrajectory
from hoapstack.wholebody.references import ComReference
from hoapstack.wholebody.safety import ChatterMeter
from hoapstack.wholebody.tick import kernels
from hoapstack.wholebody.tick.state import StartPose, TickState
from hoapstack.wholebody.zmp_compensation import ZmpCompensator

NO_ARM, HOLD, PUNCH = 0, 1, 2  # the arm task's modes in the kernel's ``fist`` argument


def sense(frame: SensorFrame, start: StartPose, ref: ComReference, state: TickState,
          estimator: FlatFeetEstimator, kin: Kinematics, bias: ComBiasEstimate,
          pid: InvertedPendulumPid, chatter: ChatterMeter) -> bool:
    """Everything of the tick before the safety monitor (:func:`.kernels.sense_tick`): the
    kinematics at the frame's q, step 1, the CoM error and the chatter, into the
    estimator, the tick state, the bias estimate and the meter; returns whether the data
    were finite (if not, the margin, the CoM error and the chatter are left as they were)."""
    s, est, polygon = state, estimator, start.polygon
    (est.R_wb, est.p_wb, est.com, est.com_velocity, s.force_total, finite, sampled, margin,
     error, worst) = kernels.sense_tick(
        kin.pin_pass(frame.q), (kin.J_all, kin.x_all, kin.H_sole),
        (frame.dq, frame.sole_forces),
        (est.left_sole_world, start.soles.points, polygon.normals, polygon.offsets, s.zmp),
        (bias.sums, bias.max_speed),
        (ref.mode == "position", ref.position, pid.integral, s.com_ref),
        (*chatter.buffers, chatter.step_rate))
    s.com[:] = est.com
    s.com_velocity[:] = est.com_velocity
    bias.samples += sampled
    if finite:
        s.zmp_margin, s.com_error = margin, error
        chatter.record(worst)
    return finite


class CompiledBalance:
    """Steps 2-5 of one controller on :func:`.kernels.balance`.

    Args:
        ik, pid, compensator: the controller's IK, PID and ZMP compensation.
        start: what the first frame fixed.
        punch: the fist's trajectory, or None.
        fist_hold: without a punch, hold the fist where it starts (else no arm task).
        dt: the tick [s]; k_com, k_height, k_fist: the controller's gains.
        zmp_objective: a fixed objective ZMP [m] instead of the PID, or None.
    """

    def __init__(self, ik: ComIk, pid: InvertedPendulumPid, compensator: ZmpCompensator,
                 start: StartPose, punch: PunchTrajectory | None, fist_hold: bool, dt: float,
                 k_com: float, k_height: float, k_fist: float,
                 zmp_objective: tuple[float, float] | None):
        self.ik, self.pid, self.compensator = ik, pid, compensator
        W, b, held, g = ik.W, ik.bounds, ik.held, pid.gains
        self.k_com = k_com
        self.ik_law = (TASK_SELECTION, held.rel, held.rot_T, ik.feedback, W.com, W.arm,
                       ik.eps2, ik.lam2_max, b.mid, b.half, b.v_max)
        fixed = np.zeros(2) if zmp_objective is None else np.array(zmp_objective, dtype=float)
        self.pid_law = (g.kp, g.ki, g.kd, start.inner.normals, start.inner.offsets,
                        zmp_objective is None, fixed)
        c = compensator
        self.compensation_law = (c.gain, c.beta, c.max_speed * c.dt)
        self.height = (start.R_wb, k_height, start.height, dt)
        self.fist = fist_task(start.fist, punch, fist_hold, k_fist)

    def step(self, t: float, ref: ComReference, q_t: np.ndarray, q_kin: np.ndarray,
             com: np.ndarray, com_velocity: np.ndarray, zmp: np.ndarray,
             state: TickState) -> np.ndarray:
        """q' [rad/s] (21,) of this tick; q_t advanced by q' dt in place, the tick state's
        objective ZMP, fist and arm part written, the IK's and the compensation's records
        updated as their own methods would."""
        ik, pid, c, kin = self.ik, self.pid, self.compensator, self.ik.kin
        qd, q1, J, r, s, _, scaled, saturated = kernels.balance(
            t, com, com_velocity, zmp,
            (ref.mode == "position", ref.position, ref.velocity, ref.acceleration, self.k_com),
            (pid.zmp_objective, pid.integral, pid.terms, *self.pid_law),
            (c.delta, c.delta_prev, *self.compensation_law), self.height, self.fist,
            (kin.J_all, kin.x_all, kin.sole_rot, q_kin), self.ik_law, q_t, ik.target.x,
            ik.counters.limit_counts,
            (state.zmp_objective, state.fist_target, state.fist, state.arm_velocity))
        ik.record_solve(J, r, s, q1 if self.fist[0] != NO_ARM else None, scaled)
        c.saturations += saturated
        return qd


def fist_task(start: np.ndarray, punch: PunchTrajectory | None, hold: bool,
              k_fist: float) -> tuple:
    """The kernel's ``fist`` argument (:func:`.kernels.fist_reference`): the mode, the fist's
    start [m], the pre-punch point [m], the punch's times [s], stroke [m] and frequency [Hz],
    and the fist gain K_f [1/s]."""
    if punch is None:
        mode = HOLD if hold else NO_ARM
        return (mode, np.array(start, dtype=float), np.zeros(3), 0.0, 1.0, 0.0, 0.0, 1.0, 1.0,
                k_fist)
    P = punch.params
    return (PUNCH, punch.start, punch.pre, P.t_raise, P.raise_duration, P.t_a, P.p,
            P.frequency, P.return_duration, k_fist)
