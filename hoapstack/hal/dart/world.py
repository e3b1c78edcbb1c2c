"""The simulated world's parts: the run configuration, the robot skeleton, the floor.

:class:`DartConfig` is everything that defines a run; :func:`build_robot`
turns the URDF into the simulated robot (model error, armature, joint limits,
sole friction, the start posture with the soles flat on z = 0);
:func:`make_floor` is the rigid floor, a box whose top face is z = 0. The
world built from them, with its sensors and per-tick state, is
:class:`~hoapstack.hal.dart.simulation.Simulation`.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, field
from typing import Any

import dartpy as dart
import numpy as np

from hoapstack.constants import PHYSICS_DT, TICK
from hoapstack.hal.config import BackendConfig, option
from hoapstack.hal.dart.loader import load_skeleton
from hoapstack.hal.dart.plant_errors import LinkPerturbation, apply_to_skeleton
from hoapstack.hal.dart.servo import ServoModel, add_armature
from hoapstack.hal.dart.targets import TARGETS, BallConfig, CarConfig
from hoapstack.hal.exceptions import HalError
from hoapstack.hal.plant_errors import PlantErrors, resolve_plant
from hoapstack.model import Hoap2Model

SERVO_MODELS = {"explicit": PHYSICS_DT, "implicit": TICK}
"""Servo model -> its physics step [s] (DartConfig.physics_dt = 0)."""


@dataclass(frozen=True, slots=True)
class DartConfig(BackendConfig):
    """Everything that defines a simulated run (same config + commands = same trajectory).

    Attributes:
        servo_model: the servo law: "explicit" (PD on every physics step, 0.2 ms by
            default: the reference fidelity, :mod:`.servo`) or "implicit" (DART's
            implicit joint spring and damper, one 1 ms step per tick,
            :mod:`.implicit_servo`: fails the fidelity check, see docs/simulation.md).
        physics_dt: physics step [s], a whole fraction of the 1 ms tick; 0 takes the servo
            model's (``SERVO_MODELS``). The properties ``step`` (the step in use) and
            ``substeps`` (= tick / step) resolve it.
        posture: calibration posture to start in.
        initial_q: start angles [rad] (21,) overriding ``posture``.
        servo: servo gains, torque limit and armature.
        target: what the fist punches: "ball" (on its stand) or "car" (the toy car of the
            paper's hardware experiment, rolling on a table where the ball would stand,
            :mod:`.targets.car`).
        ball: the ball and its contact; with ``target="car"`` where the car's bumper stands,
            its radius and contact (``enabled=False``: no target at all).
        car: the toy car's mass and rolling resistance.
        plant_error: how the simulated robot differs from the model (a
            :mod:`hoapstack.hal.plant_errors` preset name, LinkPerturbations or
            PlantErrors); the controller's model is not touched.
        floor_friction: Coulomb friction coefficient of floor and soles.
        realtime: pace ``step()`` to the wall clock.
        max_joint_speed: above this a joint is declared exploded [rad/s].
        max_body_speed: above this the torso or ball is declared exploded [m/s].
        calibration: calibration file (postures), the robot's default when None.
    """

    servo_model: str = option("explicit", help="the simulated servos: explicit (PD on each "
                              "physics step) or implicit (DART joint springs, one 1 ms step "
                              "per tick; fails the fidelity check)", choices=tuple(SERVO_MODELS))
    physics_dt: float = option(0.0, help="the physics step [s], a whole fraction of the 1 ms "
                               "tick (default 0: the servo model's, 0.0002 explicit, 0.001 "
                               "implicit); 0.0005 passes bench fidelity, 2.5x fewer steps",
                               type=float,
                               metavar="S")
    posture: str = "crouched"
    initial_q: tuple[float, ...] | None = None
    servo: ServoModel = field(default_factory=ServoModel)
    target: str = option("ball", help="what the fist punches: ball (on its stand) or car "
                         "(a 50 g toy car rolling on a table where the ball stands)",
                         choices=TARGETS)
    ball: BallConfig = field(default_factory=BallConfig)
    car: CarConfig = field(default_factory=CarConfig)
    plant_error: str | tuple[LinkPerturbation, ...] | PlantErrors = option(
        (), help="make the simulated robot differ from the model (not the controller's "
                 "model): a preset of hoapstack.hal.plant_errors, e.g. body_com_x_plus_1cm, "
                 "servo_gains_minus_20pct, reality_gap", metavar="PRESET")
    floor_friction: float = 1.0
    realtime: bool = option(False, help="pace to the wall clock")
    max_joint_speed: float = 100.0
    max_body_speed: float = 20.0
    calibration: str | None = None

    def __post_init__(self):
        if self.servo_model not in SERVO_MODELS:
            raise HalError(f"servo_model must be one of {', '.join(SERVO_MODELS)}, got "
                           f"{self.servo_model!r}")
        if not (self.physics_dt == 0.0 or 0.0 < self.physics_dt <= TICK):
            raise HalError(f"physics_dt must be in (0, {TICK}] s (or 0: the servo model's), "
                           f"got {self.physics_dt}")
        if abs(self.step * self.substeps - TICK) > 1e-12:
            raise HalError(f"physics_dt must divide the {TICK} s tick into whole steps, got "
                           f"{self.physics_dt}")
        if self.target not in TARGETS:
            raise HalError(f"target must be one of {', '.join(TARGETS)}, got {self.target!r}")
        resolve_plant(self.plant_error)  # fail early on an unknown preset

    @property
    def step(self) -> float:
        """The physics step in use [s]: ``physics_dt``, or the servo model's when it is 0."""
        return self.physics_dt or SERVO_MODELS[self.servo_model]

    @property
    def substeps(self) -> int:
        """Physics steps per 1 ms command tick."""
        return max(1, round(TICK / self.step))


def build_robot(model: Hoap2Model, cfg: DartConfig, q0: np.ndarray) -> tuple[Any, np.ndarray]:
    """The simulated HOAP-2 at rest in posture q0, soles flat on z = 0.

    Returns:
        The DART skeleton and the DART DOF index of each model joint, (21,).
    """
    robot = load_skeleton(model.urdf_path)
    apply_to_skeleton(robot, resolve_plant(cfg.plant_error).links)
    add_armature(robot, model.joint_names, cfg.servo.armature)
    dof_index = np.array([robot.getDof(n).getIndexInSkeleton() for n in model.joint_names])
    for name in model.joint_names:
        robot.getJoint(name).setLimitEnforcement(True)
    for i in range(robot.getNumBodyNodes()):
        for node in robot.getBodyNode(i).getShapeNodes():
            if node.hasDynamicsAspect():
                node.getDynamicsAspect().setFrictionCoeff(cfg.floor_friction)
    base = model.standing_base(q0)
    T = dart.math.Isometry3.Identity()
    T.set_rotation(base.rotation)
    T.set_translation(base.translation)
    positions = np.zeros(robot.getNumDofs())
    positions[:6] = dart.dynamics.FreeJoint.convertToPositions(T)
    positions[dof_index] = q0
    robot.setPositions(positions)
    robot.setVelocities(np.zeros(robot.getNumDofs()))
    return robot, dof_index


def make_floor(friction: float) -> Any:
    """The rigid floor: a static 4 m x 4 m box whose top face is z = 0."""
    floor = dart.dynamics.Skeleton("floor")
    joint, body = floor.createWeldJointAndBodyNodePair()
    body.setName("floor")
    node = body.createShapeNode(dart.dynamics.BoxShape([4.0, 4.0, 0.1]))
    node.createCollisionAspect()
    node.createDynamicsAspect().setFrictionCoeff(friction)
    T = dart.math.Isometry3.Identity()
    T.set_translation([0.0, 0.0, -0.05])  # top face at z = 0
    joint.setTransformFromParentBodyNode(T)
    return floor


def named_bodies(world: Any, names: Iterable[str]) -> tuple[tuple[str, Any], ...]:
    """(name, body node) of every body in ``world`` whose name is in ``names``, in world
    order: the names are read once here, so per-tick code classifies bodies by the
    wrappers it holds (pybind11 keeps one wrapper per C++ object while it lives)."""
    wanted = frozenset(names)
    out = []
    for k in range(world.getNumSkeletons()):
        skel = world.getSkeleton(k)
        for i in range(skel.getNumBodyNodes()):
            body = skel.getBodyNode(i)
            if (name := body.getName()) in wanted:
                out.append((name, body))
    return tuple(out)
