"""The DART-simulated HOAP-2 behind the backend contract.

Example::

    from hoapstack.hal.dart.backend import DartBackend
    with DartBackend() as robot:         # configure: world built, crouched, feet flat
        robot.activate()
        for _ in range(1000):            # 1 s of simulated time, lock-stepped
            frame = robot.read()
            robot.write(robot.hold_command())
            robot.step()

The world (:mod:`.world`): the URDF
(:func:`~hoapstack.hal.dart.loader.load_skeleton`) on a rigid floor (a box
whose top is z = 0; only the soles collide), the ball on
its stand (:mod:`.ball`), gravity -9.81 m/s^2 along z. One command tick
(1 ms) is five physics steps of 0.2 ms, each with the servo PD law of
:mod:`.servo`. The robot starts in a calibration posture ("crouched")
with the torso placed by ``Hoap2Model.standing_base`` so the soles lie flat on
z = 0, at rest; ``configure()`` then lets it settle for 150 ms with the servos
holding and heavily damped (k_d = 12), so at t = 0 the robot rests on its servo
compliance, the contacts are established and the sway excited by the first
sag has died out (the ZMP is within 0.3 mm of the CoM projection).

Stepping: lock-step by default (``step()`` advances one tick at once); with
``realtime=True`` each ``step()`` also waits for the wall clock (ticks that
finish after their deadline set :attr:`Health.LATE`). Deterministic: DART runs
single-threaded with no randomness, so the same configuration and commands
give a bit-identical trajectory (:meth:`DartBackend.state_hash`).

Cost (``hoapstack bench sim``): DART's five ``world.step()`` calls take
~320 us of a ~490 us tick on this machine (a real-time factor of ~3.1 for
DART alone, ~2.0 with the HAL in the loop). The Python side is kept to one
fetch of each DART vector per tick (:meth:`_fetch`: the checks, the frame and
the ground truth share it), the cheaper DART bindings (``getTransform(World)``
and ``getSpatialVelocity(World, World)`` return the same numbers as
``getWorldTransform()`` and the separate velocity getters at half the cost),
and frames that take the backend's fresh read-only arrays without copying
them again. None of this changes a bit of the trajectory or of the frames.

Divergence: after every tick the state is checked (finite, joint speeds below
``max_joint_speed``, torso and ball speeds below ``max_body_speed``); a
violation raises :class:`~hoapstack.hal.exceptions.SimulationDiverged`
naming the joint or body, and the backend enters ERROR and stops integrating.
DART 6.20 itself survives a NaN state (it logs warnings and zeroes the
non-finite accelerations; checked with a NaN joint velocity, see
tests/hal/test_dart.py), and after a divergence the backend stops stepping
DART altogether. A native crash has not been seen; callers that must survive
one anyway (e.g. a CMA-ES sweep over wild parameters) should run episodes in
``multiprocessing`` workers, as hoapstack.learning's parallel rollouts do.
"""

from __future__ import annotations

import hashlib
import math
import time

import dartpy as dart
import numpy as np
import pinocchio as pin

from hoapstack.calibration import load_calibration
from hoapstack.constants import GRAVITY_VECTOR, TICK
from hoapstack.hal.backend import Backend
from hoapstack.hal.capabilities import HasBall, Paced, Pushable, ServoStatistics, StartPosture
from hoapstack.hal.dart.ball import (
    BallConfig,
    FistBallContact,
    ball_state_from,
    make_ball,
    make_stand,
)
from hoapstack.hal.dart.sensors import WORLD, Imu, SoleSensors, frame_offset
from hoapstack.hal.dart.servo import ServoLaw
from hoapstack.hal.dart.world import DartConfig, body_names, build_robot, make_floor
from hoapstack.hal.exceptions import HalError, SimulationDiverged
from hoapstack.hal.types import GroundTruth, Health, JointCommand, SensorFrame
from hoapstack.model import Hoap2Model

SETTLE_TICKS = 150  # ticks of servo hold inside configure(), before t = 0
SETTLE_KD = 12.0  # servo damping while settling [N m s/rad] (stable: < 2 I_a / dt = 20)
REALTIME_SLACK = 0.02  # [s] behind schedule before real-time pacing restarts from now
FIST_NEAR = 0.02  # [m]: closer than this at a tick's start, the fist-ball force is evaluated

_FEET = frozenset({"l_foot", "r_foot"})
_CONTACT_NAMES = _FEET | {"ball", "ball_stand"}
_NO_BALL = np.full(3, np.nan)
_NO_BALL.setflags(write=False)

__all__ = ["DartBackend", "DartConfig"]


class DartBackend(Backend, StartPosture, Pushable, HasBall, ServoStatistics, Paced):
    """The simulated HOAP-2 (see the module docstring).

    Args:
        model: the nominal model (joint order, sensor frames, limits); loaded when None.
        config: the simulation; ``DartConfig()`` when None.
        **fields: DartConfig fields overriding ``config`` (e.g. ``realtime=True``).
    """

    name = "dart"
    config_class = DartConfig
    config: DartConfig

    def __init__(self, model: Hoap2Model | None = None, config: DartConfig | None = None,
                 **fields):
        super().__init__(model, config, **fields)
        self.world = None
        self.servo = None
        self._p = None  # DART positions at the end of the last tick (see _fetch)

    # -- building the world ------------------------------------------------------
    def _on_configure(self) -> None:
        cfg, model = self.config, self.model
        q0 = self._start_posture()
        robot, self.dof_index = build_robot(model, cfg, q0)
        world = dart.simulation.World()
        world.setTimeStep(cfg.physics_dt)
        world.setGravity(GRAVITY_VECTOR)
        world.addSkeleton(robot)
        world.addSkeleton(make_floor(cfg.floor_friction))
        self.world, self.robot = world, robot
        self.torso = robot.getBodyNode("torso")
        self.servo = ServoLaw(cfg.servo, self.dof_index, robot.getNumDofs())
        self.soles = SoleSensors(model, robot, (robot.getBodyNode("l_foot"),
                                                robot.getBodyNode("r_foot")))
        self.imu = Imu(model, self.torso, TICK)
        self.ball_skel = self.contact = None
        if cfg.ball.enabled:
            self.ball_skel, self.ball, _ = make_ball(cfg.ball)
            world.addSkeleton(self.ball_skel)
            if cfg.ball.stand:
                world.addSkeleton(make_stand(cfg.ball))
            forearm = robot.getBodyNode("r_forearm")
            fist = frame_offset(model, "r_fist", "r_forearm")[:3, 3]
            self.contact = FistBallContact(cfg.ball, forearm, fist, self.ball)
        self._body_name, self._bodies = body_names(world)
        # the bodies whose contacts the ground truth names (a membership test each is
        # ~0.1 us; the whole colliding set costs ~2 us to convert)
        self._contact_bodies = tuple((name, body) for body in self._bodies
                                     if (name := self._body_name[id(body)]) in _CONTACT_NAMES)
        self._tau_c = np.zeros(robot.getNumDofs())  # constraint forces, mean over a tick [N, N m]
        self.q_start = q0.copy()
        self.q_start.setflags(write=False)
        self._q_cmd = q0.copy()
        self._dq_ff: np.ndarray | None = None
        self.servo.set_target(self._q_cmd, None)
        self._diverged = False
        self._ball_touched = False
        self._late = False
        self._wall_start: float | None = None
        self._push_ticks, self._push_body, self._push_force = 0, None, np.zeros(3)
        self.late_ticks = 0
        # settle on the servo compliance with heavy damping, so t = 0 starts at rest with
        # contacts established (the first frame reads real forces and no sway is left)
        kd = self.servo.kd
        self.servo.set_gains(kd=np.maximum(kd, SETTLE_KD))
        for _ in range(SETTLE_TICKS):
            self._physics_tick()
        self.servo.set_gains(kd=kd)
        self.servo.saturated[:] = 0  # count from t = 0
        if self.contact is not None:  # the ball waited on its stand (or in the air) meanwhile
            self.set_ball_state(cfg.ball.position)
        self._fetch()
        self._sense()

    def _start_posture(self) -> np.ndarray:
        if self.config.initial_q is not None:
            q = np.asarray(self.config.initial_q, dtype=float)
            if q.shape != (len(self.model.joint_names),):
                raise HalError(f"initial_q must have {len(self.model.joint_names)} values, "
                               f"got {q.shape}")
            return q
        calibration = load_calibration(self.model.joint_names, self.config.calibration)
        return calibration.posture(self.config.posture)

    # -- the contract ------------------------------------------------------------
    def _write(self, command: JointCommand) -> None:
        self._q_cmd = np.array(command.q_target, dtype=float)
        self._dq_ff = None if command.dq_ff is None else np.array(command.dq_ff, dtype=float)
        self.servo.set_target(self._q_cmd, self._dq_ff)

    def _on_activate(self) -> None:
        self._wall_start = None

    def _on_close(self) -> None:
        """Drop the world (DART frees it with the last reference)."""
        self.world = self.robot = self.ball_skel = self.contact = None
        self._bodies, self._contact_bodies = [], ()

    def _on_error(self, reason: str) -> None:
        """Hold: the servos keep the last target (a diverged world stops integrating)."""
        self._dq_ff = None
        if getattr(self, "servo", None) is not None:  # a fault while configuring has no servos
            self.servo.set_target(self._q_cmd, None)

    def _step(self) -> None:
        if self._diverged:
            return
        self._physics_tick()
        self._fetch()
        self._check(self.ticks + 1)
        self._sense()
        if self.config.realtime:
            self._pace()

    def _physics_tick(self) -> None:
        """One command tick: ``substeps`` physics steps with the servo law and the fist contact."""
        robot, world, servo = self.robot, self.world, self.servo
        contact = self.contact
        near = contact is not None and contact.gap() < FIST_NEAR
        touched = False
        tau_c = self._tau_c
        tau_c[:] = 0.0
        push = self._push_body if self._push_ticks > 0 else None
        get_q, get_dq, set_tau = robot.getPositions, robot.getVelocities, robot.setForces
        get_tau_c, torques, step = robot.getConstraintForces, servo.torques, world.step
        for _ in range(self.config.substeps):
            set_tau(torques(get_q(), get_dq()))
            if near:
                touched |= contact.apply()
            if push is not None:  # world.step() clears external forces: add them each step
                push.addExtForce(self._push_force)
            step()
            tau_c += get_tau_c()
        tau_c /= self.config.substeps
        self._push_ticks = max(0, self._push_ticks - 1)
        self._ball_touched = touched

    def _pace(self) -> None:
        """Wait for the tick's absolute deadline; a tick that ends after it is LATE.

        Deadlines are absolute, so a sleep that overshoots is absorbed by the next
        tick; only when the loop falls more than REALTIME_SLACK behind does the
        schedule restart from now (never run fast to catch up on lost time).
        """
        now = time.perf_counter()
        if self._wall_start is None:
            self._wall_start = now - TICK
        deadline = self._wall_start + (self.ticks + 1) * TICK
        self._late = now > deadline
        if self._late:
            self.late_ticks += 1
            if now - deadline > REALTIME_SLACK:
                self._wall_start = now - (self.ticks + 1) * TICK
        else:
            time.sleep(deadline - now)

    def _fetch(self) -> None:
        """Fetch the state vectors once per tick, for the checks and the frame.

        The frame describes the end of the last tick: ``read()`` takes q and dq from
        here, not from DART (state changed through the backend, e.g.
        :meth:`set_ball_state`, fetches again).
        """
        robot = self.robot
        self._p, self._v = robot.getPositions(), robot.getVelocities()
        q, dq = self._p[self.dof_index], self._v[self.dof_index]  # new arrays: own their data
        q.setflags(write=False)
        dq.setflags(write=False)
        self._q, self._dq = q, dq
        if self.contact is not None:
            self._ball_q, self._ball_dq = self.ball_skel.getPositions(), \
                self.ball_skel.getVelocities()

    def _sense(self) -> None:
        """Sample every sensor and the ground truth once per tick (DART getters cost ~1-5 us
        each from Python, so each is called once and shared)."""
        T = self.torso.getTransform(WORLD)  # = getWorldTransform(), half the binding cost
        R, p = T.rotation(), T.translation()
        twist = self.torso.getSpatialVelocity(WORLD, WORLD)  # (w, v) of the origin, world
        w, v = twist[:3], twist[3:]
        self.imu.update(R, w, v)
        self._torso = (R, p, w, v)
        self._sole = self.soles.update(self._tau_c)
        result = self.world.getLastCollisionResult()
        self._colliding = frozenset(name for name, body in self._contact_bodies
                                    if result.inCollision(body))

    def _read(self) -> SensorFrame:
        health = Health.FAULT if self._diverged or self.error_reason else Health.OK
        if self._late:
            health |= Health.LATE
        return SensorFrame(self.ticks * TICK, self._q, self._dq, self._sole,
                           self.imu.gyro, self.imu.accel, health, self.truth())

    def truth(self) -> GroundTruth:
        """Simulator ground truth (base pose and twist, CoM, ball, contacts).

        ``contacts`` names: "l_foot" / "r_foot" (the sole touches the floor),
        "ball" (the fist touched the ball during the last tick), "ball_stand" /
        "ball_floor" (the ball rests on its stand / the floor). Without a ball
        its position and velocity are NaN.
        """
        R, p, w, v = self._torso
        pose = np.concatenate([p, pin.Quaternion(R).coeffs()])  # xyz, quaternion x, y, z, w
        twist = np.concatenate([v, w])
        if self.contact is not None:
            ball_p, ball_v = ball_state_from(self._ball_q, self._ball_dq)
        else:
            ball_p = ball_v = _NO_BALL
        colliding = self._colliding
        names = set(colliding & _FEET)
        if "ball" in colliding:  # the stand touches only the ball; else it is the floor
            names.add("ball_stand" if "ball_stand" in colliding else "ball_floor")
        if self._ball_touched:
            names.add("ball")
        com = self.robot.getCOM()
        for a in (pose, twist, com, ball_p, ball_v):  # new arrays: GroundTruth takes them as-is
            a.setflags(write=False)
        return GroundTruth(pose, twist, com, ball_p, ball_v, frozenset(names))

    # -- simulation extras ---------------------------------------------------------
    @property
    def sim_time(self) -> float:
        """Simulated time since configure [s]."""
        return self.ticks * TICK

    def set_ball_state(self, position, velocity=(0.0, 0.0, 0.0)) -> None:
        """Place the ball (tests and task resets) [m], [m/s]."""
        if self.contact is None:
            raise HalError("this simulation has no ball (BallConfig.enabled = False)")
        T = dart.math.Isometry3.Identity()
        T.set_translation(np.asarray(position, dtype=float))
        self.ball_skel.setPositions(dart.dynamics.FreeJoint.convertToPositions(T))
        self.ball_skel.setVelocities(np.concatenate([np.zeros(3), np.asarray(velocity, float)]))
        if getattr(self, "_p", None) is not None:  # the next frame shows the ball's new state
            self._fetch()

    def push(self, force, duration: float, body: str = "torso") -> None:
        """Apply a constant world-frame force [N] at a body's origin for ``duration`` [s]
        from the next tick on (impulse = force * duration; tests and ``sim --push``)."""
        f = np.asarray(force, dtype=float)
        if f.shape != (3,) or not np.all(np.isfinite(f)) or not duration > 0:
            raise HalError(f"push needs a finite 3-vector force and duration > 0, got {force}, "
                           f"{duration}")
        node = self.robot.getBodyNode(body)
        if node is None:
            raise HalError(f"no body {body!r} to push")
        self._push_body, self._push_force = node, f
        self._push_ticks = int(round(duration / TICK))

    # -- capabilities (hoapstack.hal.capabilities) ------------------------------------
    def start_posture(self) -> np.ndarray:
        return self.q_start

    @classmethod
    def ball_fields(cls, position, radius: float) -> dict:
        x, y, z = (float(v) for v in position)
        return {"ball": BallConfig(position=(x, y, z), radius=radius)}

    def ball_mass(self) -> float:
        return float(self.config.ball.mass)

    def torque_saturations(self) -> int:
        return int(self.servo.saturated.sum()) if self.servo is not None else 0

    def late_tick_count(self) -> int:
        return int(self.late_ticks)

    def sole_corner_positions(self) -> np.ndarray:
        """World positions (8, 3) of the eight sole sensors (ground truth)."""
        return self.soles.corner_positions()

    def state_hash(self) -> str:
        """SHA-256 over the full simulated state and the servo targets (hex)."""
        digest = hashlib.sha256()
        digest.update(np.int64(self.ticks).tobytes())
        for k in range(self.world.getNumSkeletons()):
            skel = self.world.getSkeleton(k)
            digest.update(np.ascontiguousarray(skel.getPositions()).tobytes())
            digest.update(np.ascontiguousarray(skel.getVelocities()).tobytes())
        digest.update(self._q_cmd.tobytes())
        return digest.hexdigest()

    def _check(self, tick: int) -> None:
        """Raise SimulationDiverged naming the first non-finite or exploding joint or body
        (on the state :meth:`_fetch` took at the end of the tick)."""
        t = tick * TICK
        p, v = self._p, self._v
        # x . x is finite iff every element is, short of |x| > 1e154 (then the exact test)
        if not (math.isfinite(p.dot(p)) and math.isfinite(v.dot(v))):
            bad = np.flatnonzero(~(np.isfinite(p) & np.isfinite(v)))
            if bad.size:
                bad = bad[0]
                self._diverge(self._dof_owner(bad), "state",
                              float(p[bad] if not np.isfinite(p[bad]) else v[bad]), t)
        dq, limit = self._dq, self.config.max_joint_speed
        # every |dq_i| <= limit when dq . dq < limit^2 (a sum of squares bounds each one)
        if dq.dot(dq) >= limit * limit and (dq.max() > limit or dq.min() < -limit):
            worst = int(np.argmax(np.abs(dq)))
            self._diverge(self.model.joint_names[worst], "velocity", float(dq[worst]), t)
        linear = v[3:6]
        speed = math.sqrt(linear.dot(linear))  # = np.linalg.norm, without its dispatch
        if speed > self.config.max_body_speed:
            self._diverge("torso", "speed", speed, t)
        if self.contact is not None:
            bp, bv = self._ball_q, self._ball_dq
            linear = bv[3:]
            ball_speed = math.sqrt(linear.dot(linear))
            if not (math.isfinite(ball_speed) and (math.isfinite(bp.dot(bp))
                                                   or np.isfinite(bp).all())):
                self._diverge("ball", "state", float("nan"), t)
            if ball_speed > self.config.max_body_speed:
                self._diverge("ball", "speed", ball_speed, t)

    def _dof_owner(self, dof: int) -> str:
        if dof < 6:
            return "torso"
        return self.robot.getDof(int(dof)).getName()

    def _diverge(self, what: str, quantity: str, value: float, t: float) -> None:
        self._diverged = True
        raise SimulationDiverged(what, quantity, value, t)
