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

Start-up (the first frame): by default the controller takes over from the
*measured* posture, q_t = q (what the behaviour reference and the learned
policies were made with). On a position-servoed robot that replaces the targets
in force by the sagged posture, and the servos let go of the load for a tick
(DART: the total sole force dips from 70 N to 43 N). :meth:`Controller.take_over`
starts instead from the targets in force: q_t, the held feet, the fist and the
CoM height come from them, the world frame, the support polygon and the CoM
reference (the estimate at that moment) from the measurement, so the first
output is those targets plus one integration step.

Time for the references and the punch is the frame stamp minus the first
frame's stamp. The control laws assume the nominal period ``dt``; frames
whose stamp step is off by more than half a period are counted in
``irregular_ticks``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from hoapstack.constants import GRAVITY, TICK
from hoapstack.exceptions import HoapError
from hoapstack.hal.types import JointCommand, SensorFrame
from hoapstack.model import Hoap2Model
from hoapstack.wholebody import com_bias, estimator, ip_pid, punch, safety, zmp, zmp_compensation
from hoapstack.wholebody.com_bias import ComBiasEstimate
from hoapstack.wholebody.estimator import FlatFeetEstimator
from hoapstack.wholebody.ik.com_ik import LEFT, ComIk, IkWeights
from hoapstack.wholebody.ip_pid import InvertedPendulumPid, PidGains
from hoapstack.wholebody.punch import PunchParams, PunchTrajectory
from hoapstack.wholebody.references import ComReference
from hoapstack.wholebody.safety import ChatterMeter, SafetyLimits, SafetyMonitor
from hoapstack.wholebody.tick import kernels as tick_kernels
from hoapstack.wholebody.tick.compiled import CompiledBalance
from hoapstack.wholebody.tick.compiled import sense as compiled_sense
from hoapstack.wholebody.tick.kernels import all_finite, com_error
from hoapstack.wholebody.tick.state import StartPose, TickState
from hoapstack.wholebody.zmp import SoleGeometry, SupportPolygon, zmp_from_forces
from hoapstack.wholebody.zmp_compensation import ZmpCompensator, com_velocity_command


def warm_up() -> None:
    """Compile (or load from numba's cache) the controller's kernels before its loop."""
    for module in (estimator, ip_pid, zmp, zmp_compensation, safety, com_bias, punch, tick_kernels):
        module.warm_up()


_warmed = False  # whether this process has compiled (or loaded) the compiled step


def _warm_compiled_step(model: Hoap2Model) -> None:
    """Compile (or load) the compiled step's kernel for the very types a tick passes it
    (its arguments are built from the controller's objects): two ticks of a throwaway
    controller on a synthetic standing frame, once per process."""
    global _warmed
    if _warmed:
        return
    _warmed = True
    c = Controller(model, ControllerConfig(punch=PunchParams()))
    n = len(model.joint_names)
    forces = np.full(8, model.total_mass * GRAVITY / 8)
    for k in range(2):
        c.tick(SensorFrame(k * c.config.dt, np.zeros(n), np.zeros(n), forces, np.zeros(3),
                           np.array([0.0, 0.0, GRAVITY])))


class StartError(HoapError):
    """The controller cannot take over: bad targets in force, or it has started already."""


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


class Controller:
    """Whole-body CoM/ZMP controller for double support.

    Args:
        model: the nominal robot model (the controller's; the robot may differ).
        config: gains and options.
        compiled: run the tick's maths as the compiled kernels (the default); False runs
            the readable reference, one Python call per step, which gives the same
            commands to 1e-9 (``tests/wholebody/test_compiled_tick.py``).
    """

    def __init__(self, model: Hoap2Model, config: ControllerConfig = ControllerConfig(),
                 compiled: bool = True):
        self.model, self.config, self.compiled = model, config, compiled
        self.estimator = FlatFeetEstimator(model)
        self.ik = ComIk(model, config.dt, config.weights)
        self.compensator = ZmpCompensator(config.dt, config.zmp_gain, config.zmp_feedback)
        self.pid: InvertedPendulumPid | None = None
        self.safety = SafetyMonitor(config.safety, model.total_mass * GRAVITY)
        self.chatter = ChatterMeter(len(model.joint_names), config.dt, config.safety.chatter_tau)
        self.com_bias = ComBiasEstimate()  # watched, not acted on (.com_bias)
        self.state = TickState(arm_velocity=np.zeros(len(model.joint_names)))
        self.ticks = 0
        self.irregular_ticks = 0
        self.q_target: np.ndarray | None = None
        self.start: StartPose | None = None
        self._t_prev = 0.0
        self._punch: PunchTrajectory | None = None
        self._q_from: np.ndarray | None = None  # set by take_over for the first tick
        self._balance: CompiledBalance | None = None  # made at the first frame (compiled)
        warm_up()  # compile (or load) the kernels now, not on the first tick (ComIk: its own)
        if compiled:
            _warm_compiled_step(model)

    # -- public ------------------------------------------------------------------
    @property
    def limit_counts(self) -> np.ndarray:
        """Per joint: ticks on which the IK locked the joint at a limit."""
        return self.ik.limit_counts

    @property
    def polygon(self) -> SupportPolygon | None:
        """The support polygon (world, fixed at the first frame), or None before it."""
        return self.start.polygon if self.start is not None else None

    @property
    def com_origin(self) -> np.ndarray:
        """The CoM at the first frame [m], (3,), world (zeros before it)."""
        return self.start.com if self.start is not None else np.zeros(3)

    @property
    def tripped(self) -> str | None:
        """Why the safety monitor switched to the safe hold, or None."""
        return self.safety.reason

    def time(self, frame: SensorFrame) -> float:
        """Controller time [s] of a frame: its stamp minus the first frame's."""
        return frame.t - (self.start.t0 if self.start is not None else 0.0)

    def take_over(self, frame: SensorFrame, q_in_force: np.ndarray,
                  reference: ComReference | None = None) -> JointCommand:
        """The first tick, bumpless: start from the servo targets in force, not the measured q.

        Args:
            frame: the first sensor frame.
            q_in_force: the targets the servos hold now [rad], (21,): the last applied
                command (``backend.write``'s result) or the backend's ``hold_command()``.
            reference: this tick's CoM reference; None holds the CoM estimated now.

        Returns:
            The first command: ``q_in_force`` plus one integration step.

        Raises:
            StartError: the controller has started already, or ``q_in_force`` is not
                21 finite angles.
        """
        if self.start is not None:
            raise StartError("the controller has started already: take_over is its first tick")
        q_from = np.array(q_in_force, dtype=float)
        n = len(self.model.joint_names)
        if q_from.shape != (n,) or not np.isfinite(q_from).all():
            raise StartError(f"targets in force must be {n} finite angles [rad], got shape "
                             f"{q_from.shape}")
        self._q_from = q_from
        return self.tick(frame, reference)

    def tick(self, frame: SensorFrame, reference: ComReference | None = None) -> JointCommand:
        """One control period: sensor frame in, joint position targets out.

        The first tick starts from the measured posture (module docstring); use
        :meth:`take_over` for the first tick to start from the targets in force.
        """
        if self.start is None:
            self.start = self._start(frame, self._q_from)
        else:
            step = frame.t - self._t_prev
            if abs(step - self.config.dt) > 0.5 * self.config.dt:
                self.irregular_ticks += 1
        start, _, q_target = self._running()
        s, cfg, est = self.state, self.config, self.estimator
        self._t_prev = frame.t
        self.ticks += 1
        t = s.t = frame.t - start.t0
        ref = reference if reference is not None else start.hold
        sense = self._sense if self.compiled else self._sense_reference
        if not sense(frame, start, ref):  # the kinematics, step 1, the CoM error, the chatter
            self.safety.trip(t, "non-finite sensor data")
            return self._hold()
        if self.safety.check(t, frame.health, s.force_total, s.zmp_margin, s.com_error,
                             self.chatter.value):
            return self._hold()
        if self.compiled:
            q_dot = self._control_compiled(t, ref, frame.q, est.com, est.com_velocity, s.zmp)
        else:
            q_dot = self._control(t, ref, frame.q, est.com, est.com_velocity, s.zmp)
            q_target += q_dot * cfg.dt
        return JointCommand(q_target.copy(), q_dot)

    # -- internals -----------------------------------------------------------------
    def _sense(self, frame: SensorFrame, start: StartPose, ref: ComReference) -> bool:
        """Up to the safety monitor as one compiled call (:func:`.tick.compiled.sense`)."""
        return compiled_sense(frame, start, ref, self.state, self.estimator, self.ik.kin,
                              self.com_bias, self._running()[1], self.chatter)

    def _sense_reference(self, frame: SensorFrame, start: StartPose,
                         ref: ComReference) -> bool:
        """:meth:`_sense` one Python call per step (the readable reference)."""
        s, est = self.state, self.estimator
        self.ik.kin.update_pin(frame.q)  # the one kinematics pass of the tick (measured q)
        est.update_from(self.ik.kin, frame.dq)
        s.com[:] = est.com
        s.com_velocity[:] = est.com_velocity
        zmp, s.force_total = zmp_from_forces(frame.sole_forces, start.soles.points)
        if not all_finite(est.com, frame.sole_forces):
            return False
        if zmp is not None:  # without contact keep the last ZMP; the monitor counts the ticks
            s.zmp[:] = zmp
            self.com_bias.see(zmp, est.com, est.com_velocity)
        s.zmp_margin = start.polygon.margin(s.zmp)
        s.com_error = self._com_error(ref)
        self.chatter.update(frame.dq)
        return True

    def _running(self) -> tuple[StartPose, InvertedPendulumPid, np.ndarray]:
        """What the first frame created: the start pose, the IP PID and the targets q_t."""
        if self.start is None or self.pid is None or self.q_target is None:
            raise RuntimeError("the controller has not seen its first frame")
        return self.start, self.pid, self.q_target

    def _start(self, frame: SensorFrame, q_from: np.ndarray | None = None) -> StartPose:
        """Fix the world frame, the polygon and the held fist at the first frame.

        Args:
            frame: the first frame.
            q_from: the targets in force [rad], (21,), to start the targets, the held
                feet, fist and CoM height from; None: the measured posture (the default).
        """
        cfg, model, est, ik = self.config, self.model, self.estimator, self.ik
        self._t_prev = frame.t
        q = np.array(frame.q, dtype=float)
        # the world, the polygon and the CoM reference are where the robot is (measured);
        # what the targets hold (feet, fist, height) is taken from the targets themselves,
        # or their feedback would pull the targets to the sagged posture over a few ticks
        q_t = q if q_from is None else q_from
        self.q_target = q_t.copy()
        est.start(q)
        est.update(q, np.zeros_like(q))
        soles = SoleGeometry.from_model(model, q, pin.SE3(est.R_wb.copy(), est.p_wb.copy()))
        polygon = soles.polygon()
        ik.hold_feet(q_t)
        ik.kin.update(q_t)
        if q_from is None:
            height = float(est.com[2])
        else:  # the targets' CoM over the left sole, world axes: what _control holds
            height = float(est.R_wb[2] @ (ik.kin.com - ik.kin.sole_pos[LEFT]))
        start = StartPose(t0=frame.t, R_wb=est.R_wb.copy(), soles=soles, polygon=polygon,
                          inner=polygon.shrunk(cfg.zmp_inset), com=est.com.copy(),
                          height=height, fist=ik.kin.fist.copy(),
                          hold=ComReference.hold(est.com),
                          q_from=None if q_from is None else q_from.copy())
        if cfg.punch is not None:
            self._punch = PunchTrajectory(start.fist, cfg.punch)
        omega2 = GRAVITY / start.height
        self.pid = InvertedPendulumPid(PidGains.from_poles(cfg.pid_pole, omega2), cfg.dt)
        zmp, _ = zmp_from_forces(frame.sole_forces, soles.points)
        zmp = zmp if zmp is not None else est.com[:2]  # the first frame may precede contact
        self.state.zmp[:] = zmp
        self.pid.reset(zmp)
        self.compensator.reset()
        if self.compiled:
            self._balance = CompiledBalance(self.ik, self.pid, self.compensator, start,
                                            self._punch, cfg.fist_hold, cfg.dt, cfg.k_com,
                                            cfg.k_height, cfg.k_fist, cfg.zmp_objective)
        return start

    def _com_error(self, ref: ComReference) -> float:
        """|x_r - x| [m] (position mode) or the deviation from the integrated v_ref
        (:func:`.tick.kernels.com_error`, which the compiled tick calls too)."""
        s, (_, pid, _) = self.state, self._running()
        return com_error(ref.mode == "position", ref.position, s.com, pid.integral, s.com_ref)

    def _control(self, t: float, ref: ComReference, q_measured: np.ndarray, com: np.ndarray,
                 com_velocity: np.ndarray, zmp: np.ndarray) -> np.ndarray:
        """Steps 2-5 of the module docstring: q' [rad/s], (21,).

        Args:
            t: controller time [s].
            ref: the CoM reference of this tick.
            q_measured: measured joint angles [rad], (21,) (``ik.kin`` holds them already).
            com, com_velocity: measured CoM [m] and its velocity [m/s], (3,) each, world.
            zmp: measured ZMP [m], (2,), world.
        """
        s, cfg, ik = self.state, self.config, self.ik
        start, pid, q_target = self._running()
        ik.prepare(q_target, q_measured)
        omega2 = GRAVITY / max(com[2], 0.05)
        # the PID's x'' is the commanded one: the measured x'' = w^2 (x - p) carries the
        # servo-compliance rocking mode (see zmp_compensation) and destabilises the loop
        a_cmd = self.compensator.acceleration
        v_ref = ref.velocity
        if ref.mode == "position":
            v_ref = v_ref + cfg.k_com * (ref.position - com[:2])  # x_r' + K_C (x_r - x)
        if cfg.zmp_objective is None:
            p_o = pid.step(com_velocity[:2], a_cmd, v_ref, ref.acceleration, start.inner)
        else:
            p_o = np.array(cfg.zmp_objective, dtype=float)
        s.zmp_objective[:] = p_o
        delta = self.compensator.step(zmp, p_o, omega2, com)  # Delta r_{i+1} [m], world x-y
        # CoM velocity in the world: x-y from the compensation, z holds the height z_0 of
        # the commanded posture's CoM over the left sole (world axes); then torso axes
        v_com = com_velocity_command(start.R_wb, delta, cfg.dt, cfg.k_height, start.height,
                                     ik.com_t, ik.sole_pos_t[LEFT])
        v_fist = None
        fist = self._fist_reference(t)
        if fist is not None:
            fist_ref, fist_vel = fist
            v_fist = fist_vel + cfg.k_fist * (fist_ref - ik.fist_t)
        q_dot, _ = ik.solve_prepared(q_target, v_com, v_fist)
        self._record_arm(q_dot)
        return q_dot

    def _control_compiled(self, t: float, ref: ComReference, q_measured: np.ndarray,
                          com: np.ndarray, com_velocity: np.ndarray,
                          zmp: np.ndarray) -> np.ndarray:
        """:meth:`_control` as one compiled call (:class:`.tick.compiled.CompiledBalance`),
        which also advances the targets q_t by q' dt."""
        _, _, q_target = self._running()
        if self._balance is None:
            raise RuntimeError("the compiled controller has not seen its first frame")
        return self._balance.step(t, ref, q_target, q_measured, com, com_velocity, zmp,
                                  self.state)

    def _fist_reference(self, t: float) -> tuple[np.ndarray, np.ndarray] | None:
        """The fist's target [m] and its velocity [m/s], (3,) each, torso frame (the punch,
        or holding the start), kept in the tick state with the measured fist; None without
        an arm task."""
        s, start = self.state, self.start
        if self._punch is not None:
            fist_ref, fist_vel = self._punch.at(t)
        elif self.config.fist_hold and start is not None:
            fist_ref, fist_vel = start.fist, np.zeros(3)
        else:
            return None
        s.fist_target[:] = fist_ref
        s.fist[:] = self.ik.kin.fist  # measured
        return fist_ref, fist_vel

    def _record_arm(self, q_dot: np.ndarray) -> None:
        """The arm task's part of q', q' - q'_1, into the tick state (0 without one)."""
        q1 = self.ik.primary_velocity
        if q1 is None:
            self.state.arm_velocity[:] = 0.0
        else:
            np.subtract(q_dot, q1, out=self.state.arm_velocity)

    def _hold(self) -> JointCommand:
        """Safe hold: the targets stay where they are, no feed-forward velocity."""
        _, _, q_target = self._running()
        self.state.arm_velocity[:] = 0.0
        return JointCommand(q_target.copy(), np.zeros_like(q_target))
