"""The fixed-rate whole-body CoM/ZMP controller: ``tick(frame, reference) -> JointCommand``.

One tick (1 ms), all from the sensor frame (no wall clock, no backend, no
ground truth):

1. CoM position and velocity in the world from q, q' with the feet flat
   (:mod:`.estimator`, one kinematics pass shared with the IK); ZMP from the
   eight sole forces (:mod:`.zmp`); w^2 = g / z.
2. CoM velocity reference: the external one (velocity mode) or
   v_ref = x_r' + K_C (x_r - x) (position mode).
3. Objective ZMP from the inverted-pendulum PID (:mod:`.ip_pid`; its D term
   takes the commanded CoM acceleration), kept inside the support polygon
   shrunk by ``zmp_inset``.
4. CoM displacement from ZMP compensation (:mod:`.zmp_compensation`); the CoM
   height is held, v_z = K_z (z_0 - z).
5. Joint velocities from the CoM-Jacobian redundancy resolution with the feet
   held and the right-fist task (punch or hold) in its null space (:mod:`.com_ik`),
   integrated into the position targets: q_t += q' dt.
6. Safety monitor (:mod:`.safety`): once tripped the targets freeze (safe hold).

Time for the references and the punch is the frame stamp minus the first
frame's stamp. The control laws assume the nominal period ``dt``; frames
whose stamp step is off by more than half a period are counted in
``irregular_ticks``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from hoapstack.constants import GRAVITY, TICK
from hoapstack.hal.types import JointCommand, SensorFrame
from hoapstack.model import Hoap2Model
from hoapstack.wholebody.com_ik import ComIk, IkWeights
from hoapstack.wholebody.estimator import FlatFeetEstimator
from hoapstack.wholebody.ip_pid import InvertedPendulumPid, PidGains
from hoapstack.wholebody.punch import PunchParams, PunchTrajectory
from hoapstack.wholebody.references import ComReference
from hoapstack.wholebody.safety import SafetyLimits, SafetyMonitor
from hoapstack.wholebody.zmp import SoleGeometry, zmp_from_forces
from hoapstack.wholebody.zmp_compensation import ZmpCompensator

_MIN_FORCE = 1e-6  # [N] total sole force below which there is no contact (zmp_from_forces)


@dataclass(frozen=True, slots=True)
class ControllerConfig:
    """Gains and options of the whole-body controller ([m], [s])."""

    dt: float = TICK
    zmp_gain: float = 0.05        # k of the ZMP compensation per tick
    pid_pole: float = 8.0         # [1/s] triple pole of the IP PID
    k_com: float = 4.0            # K_C [1/s] of the position mode
    k_height: float = 10.0        # [1/s] CoM height hold
    k_fist: float = 30.0          # [1/s] fist position feedback
    zmp_feedback: float = 0.25    # beta: share of measured-ZMP feedback (zmp_compensation)
    zmp_inset: float = 0.012      # [m] objective ZMP kept this far inside the polygon
    zmp_objective: tuple[float, float] | None = None  # fixed p_o [m] (no PID): ZMP tests
    weights: IkWeights = IkWeights()
    safety: SafetyLimits = SafetyLimits()
    punch: PunchParams | None = None  # None: hold the fist where it starts
    fist_hold: bool = True        # without a punch, hold the fist (else no arm task)


@dataclass
class TickState:
    """What the last tick saw and did (for logs and tests; overwritten each tick)."""

    t: float = 0.0
    com: np.ndarray = field(default_factory=lambda: np.zeros(3))
    com_velocity: np.ndarray = field(default_factory=lambda: np.zeros(3))
    com_ref: np.ndarray = field(default_factory=lambda: np.zeros(2))
    com_error: float = 0.0
    zmp: np.ndarray = field(default_factory=lambda: np.zeros(2))
    zmp_objective: np.ndarray = field(default_factory=lambda: np.zeros(2))
    zmp_margin: float = 0.0
    force_total: float = 0.0
    fist: np.ndarray = field(default_factory=lambda: np.zeros(3))
    fist_target: np.ndarray = field(default_factory=lambda: np.zeros(3))


class Controller:
    """Whole-body CoM/ZMP controller for double support.

    Args:
        model: the nominal robot model (the controller's; the robot may differ).
        config: gains and options.
    """

    def __init__(self, model: Hoap2Model, config: ControllerConfig = ControllerConfig()):
        self.model, self.config = model, config
        self.estimator = FlatFeetEstimator(model)
        self.ik = ComIk(model, config.dt, config.weights)
        self.compensator = ZmpCompensator(config.dt, config.zmp_gain, config.zmp_feedback)
        self.pid: InvertedPendulumPid | None = None
        self.safety = SafetyMonitor(config.safety, model.total_mass * GRAVITY)
        self.state = TickState()
        self.ticks = 0
        self.irregular_ticks = 0
        self.q_target: np.ndarray | None = None
        self.com_origin = np.zeros(3)
        self._t0 = self._t_prev = 0.0
        self._punch: PunchTrajectory | None = None
        self._fist_hold = np.zeros(3)
        self._R_wb0 = np.eye(3)

    # -- public ------------------------------------------------------------------
    @property
    def limit_counts(self) -> np.ndarray:
        """Per joint: ticks on which the IK locked the joint at a limit."""
        return self.ik.limit_counts

    @property
    def polygon(self):
        """The support polygon (world, fixed at the first frame), or None before it."""
        return getattr(self, "_polygon", None)

    @property
    def tripped(self) -> str | None:
        """Why the safety monitor switched to the safe hold, or None."""
        return self.safety.reason

    def time(self, frame: SensorFrame) -> float:
        """Controller time [s] of a frame: its stamp minus the first frame's."""
        return frame.t - self._t0

    def tick(self, frame: SensorFrame, reference: ComReference | None = None) -> JointCommand:
        """One control period: sensor frame in, joint position targets out."""
        if self.q_target is None:
            self._start(frame)
        else:
            step = frame.t - self._t_prev
            if abs(step - self.config.dt) > 0.5 * self.config.dt:
                self.irregular_ticks += 1
        self._t_prev = frame.t
        self.ticks += 1
        s, cfg = self.state, self.config
        t = s.t = frame.t - self._t0
        est = self.estimator
        self.ik.kin.update(frame.q)  # the one kinematics pass of the tick (measured q)
        est.update_from(self.ik.kin, frame.dq)
        s.com[:] = com = est.com_xyz
        s.com_velocity[:] = est.com_velocity_xyz
        cx, cy, cz = com
        # ZMP p = sum f_i s_i / sum f_i over f_i = max(reading, 0), eight sensors in floats
        raw = frame.sole_forces.tolist()
        sx = sy = total = 0.0
        for f, (px, py) in zip(raw, self._zmp_points, strict=True):
            if f <= 0.0:  # a sensor cannot pull (NaN passes through, as with np.maximum)
                continue
            sx += f * px
            sy += f * py
            total += f
        s.force_total = total
        if not math.isfinite(cx + cy + cz + sum(raw)):
            self.safety.trip(t, "non-finite sensor data")
            return self._hold()
        if total >= _MIN_FORCE:  # without contact keep the last ZMP; the monitor counts the ticks
            zx, zy = sx / total, sy / total
            s.zmp[0], s.zmp[1] = zx, zy
        else:
            zx, zy = s.zmp.tolist()
        s.zmp_margin = self._polygon.margin((zx, zy))
        ref = reference if reference is not None else self._hold_ref
        com_error = s.com_error = self._com_error(ref, cx, cy)
        if self.safety.check(t, frame.health, total, s.zmp_margin, com_error):
            return self._hold()
        q_dot = self._control(t, ref, frame.q, com, est.com_velocity_xyz, (zx, zy))
        self.q_target += q_dot * cfg.dt
        return JointCommand(self.q_target.copy(), q_dot)

    # -- internals -----------------------------------------------------------------
    def _start(self, frame: SensorFrame) -> None:
        cfg, model = self.config, self.model
        self._t0 = self._t_prev = frame.t
        q = np.array(frame.q, dtype=float)
        self.q_target = q.copy()
        est = self.estimator
        est.start(q)
        est.update(q, np.zeros_like(q))
        self._R_wb0 = est.R_wb.copy()
        self._R_rows = tuple(tuple(row) for row in self._R_wb0.tolist())
        base = _se3(est.R_wb, est.p_wb)
        self._sensors = SoleGeometry.from_model(model, q, base)
        self._polygon = self._sensors.polygon()
        self._zmp_points = tuple(tuple(p) for p in self._sensors.points.tolist())
        self._inner = self._polygon.shrunk(cfg.zmp_inset)
        self.com_origin = est.com.copy()
        self._hold_ref = ComReference.hold(self.com_origin)
        self._height = float(est.com[2])
        self.ik.hold_feet(q)
        self.ik.kin.update(q)
        self._fist_hold = self.ik.kin.fist.copy()
        self._fist_hold_xyz = tuple(self._fist_hold.tolist())
        if cfg.punch is not None:
            self._punch = PunchTrajectory(self._fist_hold, cfg.punch)
        omega2 = GRAVITY / self._height
        self.pid = InvertedPendulumPid(PidGains.from_poles(cfg.pid_pole, omega2), cfg.dt)
        zmp, _ = zmp_from_forces(frame.sole_forces, self._sensors.points)
        zmp = zmp if zmp is not None else est.com[:2]  # the first frame may precede contact
        self.state.zmp[:] = zmp
        self.pid.reset(zmp)
        self.compensator.reset()

    def _com_error(self, ref: ComReference, cx: float, cy: float) -> float:
        s = self.state
        if ref.mode == "position":
            s.com_ref[:] = ref.position
            rx, ry = ref.position.tolist()
            return math.hypot(rx - cx, ry - cy)
        # velocity mode: the PID's integral is the deviation from the integrated reference
        s.com_ref[:] = s.com[:2] - self.pid.integral
        return math.hypot(self.pid.integral[0], self.pid.integral[1])

    def _control(self, t: float, ref: ComReference, q_measured: np.ndarray, com, com_velocity,
                 zmp) -> np.ndarray:
        """Steps 2-5 of the module docstring; 2- and 3-vectors in plain floats."""
        s, cfg, ik = self.state, self.config, self.ik
        ik.prepare(self.q_target, q_measured)
        cx, cy, cz = com
        vx, vy, _ = com_velocity
        omega2 = GRAVITY / max(cz, 0.05)
        # the PID's x'' is the commanded one: the measured x'' = w^2 (x - p) carries the
        # servo-compliance rocking mode (see zmp_compensation) and destabilises the loop
        ax, ay = self.compensator.acceleration_xy()
        vrx, vry = ref.velocity.tolist()
        if ref.mode == "position":
            rx, ry = ref.position.tolist()
            vrx, vry = vrx + cfg.k_com * (rx - cx), vry + cfg.k_com * (ry - cy)
        if cfg.zmp_objective is None:
            arx, ary = ref.acceleration.tolist()
            pox, poy = self.pid.step_xy(vx, vy, ax, ay, vrx, vry, arx, ary, self._inner)
        else:
            pox, poy = (float(v) for v in cfg.zmp_objective)
        s.zmp_objective[0], s.zmp_objective[1] = pox, poy
        dx, dy = self.compensator.step_xy(zmp[0], zmp[1], pox, poy, omega2, cx, cy)
        # CoM height of the commanded posture over the left sole, world axes
        p = ik.pos_t  # CoM, fist, left sole, right sole at the target posture (torso frame)
        (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = self._R_rows
        z_cmd = r20 * (p[0] - p[6]) + r21 * (p[1] - p[7]) + r22 * (p[2] - p[8])
        wx, wy, wz = dx / cfg.dt, dy / cfg.dt, cfg.k_height * (self._height - z_cmd)
        v_com = (r00 * wx + r10 * wy + r20 * wz,  # R_wb0^T v_world
                 r01 * wx + r11 * wy + r21 * wz,
                 r02 * wx + r12 * wy + r22 * wz)
        v_fist = None
        if self._punch is not None or cfg.fist_hold:
            if self._punch is not None:
                target, vel = self._punch.at_xyz(t)
            else:
                target, vel = self._fist_hold_xyz, (0.0, 0.0, 0.0)
            s.fist_target[:] = target
            s.fist[:] = ik.kin.fist  # measured
            k = cfg.k_fist
            v_fist = (vel[0] + k * (target[0] - p[3]), vel[1] + k * (target[1] - p[4]),
                      vel[2] + k * (target[2] - p[5]))
        q_dot, _ = ik.solve_prepared(self.q_target, v_com, v_fist)
        return q_dot

    def _hold(self) -> JointCommand:
        """Safe hold: the targets stay where they are, no feed-forward velocity."""
        return JointCommand(self.q_target.copy(), np.zeros_like(self.q_target))


def _se3(R: np.ndarray, p: np.ndarray) -> pin.SE3:
    return pin.SE3(np.array(R), np.array(p))
