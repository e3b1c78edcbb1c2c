"""One configured DART world: the robot, floor and ball, the servos, the sensors, the tick.

:class:`Simulation` is everything ``DartBackend.configure()`` creates, made in
one place: the world (the URDF robot of :func:`~hoapstack.hal.dart.world.build_robot`
on the rigid floor, the ball on its stand, gravity along -z), the servo law,
the sole force sensors and the IMU, and the state each tick leaves behind.

One command tick (1 ms) is ``substeps`` physics steps (five of 0.2 ms by default), each
applying the servo PD law of :mod:`.servo` (and a plant's joint friction, :mod:`.friction`),
the fist's contact with the punch target
(:mod:`.targets`: the ball, or the toy car with its rolling resistance) when the fist is
near it, and any external push. The mean
joint-space constraint force over the tick's steps feeds the sole sensors
(:mod:`.sensors`). The robot starts in a calibration posture with the torso
placed by ``Hoap2Model.standing_base`` so the soles lie flat on z = 0, at
rest; the constructor then lets it settle for ``SETTLE_TICKS`` ticks with the
servos holding and heavily damped (k_d = ``SETTLE_KD``, on 0.2 ms steps for the
explicit servo: the same t = 0 state at every step length), so at t = 0 the robot
rests on its servo compliance, the contacts are established and the sway
excited by the first sag has died out (the ZMP is within 0.3 mm of the CoM
projection).
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass
from typing import Any

import dartpy as dart
import numpy as np

from hoapstack.constants import GRAVITY_VECTOR, REFERENCE_PHYSICS_DT, TICK
from hoapstack.hal.dart.friction import check_stable, joint_friction
from hoapstack.hal.dart.implicit_servo import ImplicitServoLaw
from hoapstack.hal.dart.sensors import WORLD, SoleForceSensors
from hoapstack.hal.dart.servo import scaled_gains
from hoapstack.hal.dart.servo_law import ServoLaw
from hoapstack.hal.dart.state import divergence, settled
from hoapstack.hal.dart.state import pose as torso_pose
from hoapstack.hal.dart.state.tick import Readings, TickState
from hoapstack.hal.dart.targets import Target, add_target
from hoapstack.hal.dart.world import DartConfig, build_robot, make_floor, named_bodies
from hoapstack.hal.exceptions import HalError, SimulationDiverged
from hoapstack.hal.plant_errors import resolve_plant
from hoapstack.hal.sensor_models import Imu, SoleForceSplit, frame_offset
from hoapstack.hal.types import GroundTruth
from hoapstack.model import Hoap2Model

SETTLE_TICKS = 150  # ticks of servo hold before t = 0
SETTLE_KD = 12.0  # servo damping while settling [N m s/rad] (at most 0.8 x 2 I_a / dt)
FIST_NEAR = 0.02  # [m]: closer than this at a tick's start, the fist-ball force is evaluated
# [m] per tick: the fastest the fist and the target close in (10 m/s; the punch's fist peaks at
# 0.42 m/s): a gap g >= FIST_NEAR cannot fall below FIST_NEAR for (g - FIST_NEAR) / this
# ticks, so the gap is not measured again before then (it costs two world transforms)
MAX_CLOSING_PER_TICK = 0.01

_FEET = frozenset({"l_foot", "r_foot"})
_CONTACT_NAMES = _FEET | {"ball", "ball_stand"}  # the bodies whose contacts the truth names
_NO_BALL = np.full(3, np.nan)
_NO_BALL.setflags(write=False)


@dataclass(frozen=True, slots=True)
class ExternalPush:
    """A constant world-frame force [N] on a body's origin (``Simulation.push``)."""

    body: Any
    force: np.ndarray


class Simulation:
    """The DART world of one configure, built, settled and sampled at t = 0 (module docstring).

    Args:
        model: the nominal model (joint order, sensor frames).
        config: the simulation.
        q0: the start posture (21,) [rad].
    """

    def __init__(self, model: Hoap2Model, config: DartConfig, q0: np.ndarray):
        self.model, self.config = model, config
        robot, self.dof_index = build_robot(model, config, q0)  # dof_index: (21,)
        world = dart.simulation.World()
        world.setTimeStep(config.step)
        world.setGravity(GRAVITY_VECTOR)
        world.addSkeleton(robot)
        world.addSkeleton(make_floor(config.floor_friction))
        self.world, self.robot = world, robot
        self.torso = robot.getBodyNode("torso")
        plant = resolve_plant(config.plant_error)
        gains = scaled_gains(config.servo, plant)
        implicit = config.servo_model == "implicit"
        self.servo = (ImplicitServoLaw(gains, self.dof_index, robot, config.step) if implicit
                      else ServoLaw(gains, self.dof_index, robot.getNumDofs()))
        check_stable(plant, gains, config.step, implicit)
        self.friction = joint_friction(plant, self.dof_index, robot.getNumDofs())
        self.soles = SoleForceSensors(SoleForceSplit.from_model(model), robot,
                                      (robot.getBodyNode("l_foot"), robot.getBodyNode("r_foot")))
        self.imu = Imu.from_model(model, TICK)
        self.target: Target | None = None  # what the fist punches: the ball or the car
        if config.ball.enabled:
            fist = frame_offset(model, "r_fist", "r_forearm")[:3, 3]
            self.target = add_target(world, config.target, config.ball, config.car,
                                     robot.getBodyNode("r_forearm"), fist)
        self.contact_bodies = named_bodies(world, _CONTACT_NAMES)
        divergence.warm_up()  # compile (or load) the per-tick check before the first tick
        torso_pose.warm_up()
        self.tau_c = np.zeros(robot.getNumDofs())  # constraint forces, mean over a tick [N, N m]
        self.q_start = q0.copy()
        self.q_start.setflags(write=False)
        self.q_cmd = q0.copy()  # the servo target [rad], (21,)
        self.push_ticks = 0
        self.pushing: ExternalPush | None = None
        self.target_touched = False  # the fist touched the target during the last tick
        self.gap_skip = 0  # ticks before the fist-target gap is measured again
        self.diverged = False
        self.servo.set_target(self.q_cmd, None)
        colliding = self._settle_or_restore(q0)
        if self.target is not None:  # it waited on its stand (or table, or in the air)
            self.target.place(config.ball.position)
        self.gap_skip = 0  # measure the gap on the first tick (the settle measured its own)
        self.state = self._fetch()
        self.readings = self._sense(colliding)

    def _settle_or_restore(self, q0: np.ndarray) -> frozenset[str] | None:
        """Settle, or restore this process's settled state of the same world
        (:mod:`.state.settled`).

        Returns:
            The bodies in collision after the settle (a restored world has no collision
            result yet); None for the implicit servo, which always settles.
        """
        if self.config.servo_model != "explicit":  # the implicit servo keeps spring state
            self._settle()
            return None
        k = settled.key(self.model.urdf_path, self.model.error, self.config, q0)
        state = settled.lookup(k)
        if state is None:
            self._settle()
            state = settled.SettledState.take(self.world, self.tau_c, self._colliding())
            settled.keep(k, state)
        state.restore(self.world, self.tau_c)  # in the world that settled too (.state.settled)
        return state.colliding

    def _settle(self) -> None:
        """Settle on the servo compliance with heavy damping, so t = 0 starts at rest with
        contacts established (the first frame reads real forces and no sway is left)."""
        kd = self.servo.kd
        self.servo.set_gains(kd=np.maximum(kd, SETTLE_KD))
        # the explicit PD settles on the reference's 0.2 ms steps, where SETTLE_KD is stable
        # (k_d < 2 I_a / dt = 20; 8 at 0.5 ms): every explicit step then starts from the
        # reference's t = 0 state
        dt = self.config.step if self.config.servo_model == "implicit" \
            else min(self.config.step, REFERENCE_PHYSICS_DT)
        self.world.setTimeStep(dt)
        for _ in range(SETTLE_TICKS):
            self.physics_tick(round(TICK / dt))
        self.world.setTimeStep(self.config.step)
        self.servo.set_gains(kd=kd)
        self.servo.saturated[:] = 0  # count from t = 0

    # -- one tick ----------------------------------------------------------------
    def advance(self, t_end: float) -> None:
        """One command tick ending at ``t_end`` [s]: physics, then the state is fetched and
        checked, then the sensors sampled. A diverged world no longer integrates."""
        if self.diverged:
            return
        self.physics_tick()
        self.fetch()
        self.check(t_end)
        self.sense()

    def physics_tick(self, substeps: int | None = None) -> None:
        """``substeps`` physics steps (the config's when None) with the servo law, the fist
        contact and any push."""
        steps = self.config.substeps if substeps is None else substeps
        robot, servo, world, target = self.robot, self.servo, self.world, self.target
        friction = self.friction
        contact = self._near_contact()
        touched = False
        push = self.pushing if self.push_ticks > 0 else None
        tau_c = self.tau_c
        tau_c[:] = 0.0
        for _ in range(steps):
            v = robot.getVelocities()
            tau = servo.torques(robot.getPositions(), v)
            if friction is not None:  # the gears' (plant errors), beside the clipped motor's
                tau += friction.torques(v)
            robot.setForces(tau)
            if contact is not None:
                touched |= contact.apply()
            if target is not None:
                target.apply_forces()
            if push is not None:  # world.step() clears external forces: add them each step
                push.body.addExtForce(push.force)
            world.step()
            tau_c += robot.getConstraintForces()
        tau_c /= steps
        self.push_ticks = max(0, self.push_ticks - 1)
        self.target_touched = touched

    def _near_contact(self):
        """The fist-target contact if the fist may touch within this tick, else None: not
        while the gap measured some ticks ago cannot have closed to FIST_NEAR yet."""
        if self.target is None:
            return None
        if self.gap_skip > 0:
            self.gap_skip -= 1
            return None
        gap = self.target.contact.gap()
        if gap < FIST_NEAR:
            return self.target.contact
        self.gap_skip = int((gap - FIST_NEAR) / MAX_CLOSING_PER_TICK)
        return None

    def fetch(self) -> None:
        """Take the end-of-tick state once, for the checks, the frame and the ground truth."""
        self.state = self._fetch()

    def _fetch(self) -> TickState:
        p, v = self.robot.getPositions(), self.robot.getVelocities()
        q, dq = p[self.dof_index], v[self.dof_index]  # new arrays: own their data
        q.setflags(write=False)
        dq.setflags(write=False)
        target = None
        if self.target is not None:
            skel = self.target.skeleton
            target = self.target.state_from(skel.getPositions(), skel.getVelocities())
            for a in target:
                a.setflags(write=False)
        return TickState(p, v, q, dq, target)

    def check(self, t: float) -> None:
        """Raise SimulationDiverged (and stop integrating) if the fetched state diverged."""
        try:
            divergence.check(self.state, t, max_joint_speed=self.config.max_joint_speed,
                             max_body_speed=self.config.max_body_speed,
                             joint_names=self.model.joint_names, dof_name=self._dof_name,
                             target_name=self.target.name if self.target is not None else "")
        except SimulationDiverged:
            self.diverged = True
            raise

    def sense(self) -> None:
        """Sample the IMU, the sole sensors and the contacts at the end of the tick."""
        self.readings = self._sense()

    def _sense(self, colliding: frozenset[str] | None = None) -> Readings:
        T = self.torso.getTransform(WORLD)
        R, p = T.rotation(), T.translation()
        twist = self.torso.getSpatialVelocity(WORLD, WORLD)  # (w, v) of the origin, world
        w, v = twist[:3], twist[3:]
        self.imu.update(R, w, v)
        soles = self.soles.update(self.tau_c)
        if colliding is None:
            colliding = self._colliding()
        return Readings(R, p, w, v, soles, self.imu.gyro, self.imu.accel, colliding)

    def _colliding(self) -> frozenset[str]:
        """The named bodies in collision after the last physics step."""
        result = self.world.getLastCollisionResult()
        return frozenset(name for name, body in self.contact_bodies if result.inCollision(body))

    def _dof_name(self, dof: int) -> str:
        """The joint owning a DART DOF; the six root DOFs are the torso's."""
        return "torso" if dof < 6 else self.robot.getDof(int(dof)).getName()

    # -- commands and changes from outside ---------------------------------------
    def set_target(self, q_cmd: np.ndarray, dq_ff: np.ndarray | None) -> None:
        """The servo targets [rad], [rad/s] (model order, (21,)) until the next call."""
        self.q_cmd = np.array(q_cmd, dtype=float)
        self.servo.set_target(self.q_cmd, None if dq_ff is None
                              else np.array(dq_ff, dtype=float))

    def hold(self) -> None:
        """Keep the last target, without feed-forward velocity."""
        self.servo.set_target(self.q_cmd, None)

    def set_ball_state(self, position, velocity=(0.0, 0.0, 0.0)) -> None:
        """Place the target (ball or car) [m], [m/s]; the next frame shows its new state."""
        if self.target is None:
            raise HalError("this simulation has no ball (BallConfig.enabled = False)")
        self.target.place(position, velocity)
        self.gap_skip = 0  # the target moved: measure the gap on the next tick
        self.fetch()

    def push(self, force, duration: float, body: str = "torso") -> None:
        """Apply ``force`` [N] (world) at a body's origin for ``duration`` [s] from the next
        tick on (impulse = force * duration)."""
        f = np.asarray(force, dtype=float)
        if f.shape != (3,) or not np.all(np.isfinite(f)) or not duration > 0:
            raise HalError(f"push needs a finite 3-vector force and duration > 0, got {force}, "
                           f"{duration}")
        node = self.robot.getBodyNode(body)
        if node is None:
            raise HalError(f"no body {body!r} to push")
        self.pushing = ExternalPush(node, f)
        self.push_ticks = int(round(duration / TICK))

    # -- what it shows -------------------------------------------------------------
    def truth(self) -> GroundTruth:
        """The ground truth at the end of the last tick (see ``DartBackend.truth``)."""
        r = self.readings
        pose = torso_pose.base_pose(r.position, r.rotation)  # xyz, xyzw
        twist = np.concatenate([r.linear, r.angular])
        if self.state.target is not None:
            ball_p, ball_v = self.state.target  # new read-only arrays each tick: shared
        else:
            ball_p = ball_v = _NO_BALL
        names = set(r.colliding & _FEET)
        if "ball" in r.colliding:  # the stand touches only the ball; else it is the floor
            names.add("ball_stand" if "ball_stand" in r.colliding else "ball_floor")
        if self.target_touched:  # "ball" for either target: what the task looks for
            names.add("ball")
        com = self.robot.getCOM()
        for a in (pose, twist, com, ball_p, ball_v):  # new arrays: GroundTruth takes them as-is
            a.setflags(write=False)
        return GroundTruth(pose, twist, com, ball_p, ball_v, frozenset(names))

    def state_hash(self, ticks: int) -> str:
        """SHA-256 (hex) over the tick count, every skeleton's state and the servo targets."""
        digest = hashlib.sha256()
        digest.update(np.int64(ticks).tobytes())
        for k in range(self.world.getNumSkeletons()):
            skel = self.world.getSkeleton(k)
            digest.update(np.ascontiguousarray(skel.getPositions()).tobytes())
            digest.update(np.ascontiguousarray(skel.getVelocities()).tobytes())
        digest.update(self.q_cmd.tobytes())
        return digest.hexdigest()
