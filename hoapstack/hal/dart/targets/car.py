"""The toy car of the paper's hardware experiment (sec. 7): a wheeled mass on a table top.

The car stands where the ball stands: the fist meets its rounded rear bumper, a sphere of
the ball's radius around the ball's centre, through the same spring-damper
(:mod:`.contact`, the ball's k and c). It rolls on a flat table top at fist height along
the world x axis, the robot's forward direction in its stance: a car set down in front of
the robot facing away from it. (The fist strikes along the torso's x, within a few degrees
of the world's; the wheels and the table take the other components of the blow, so only
F . e_x moves the car.) The car is a DART skeleton with one prismatic joint along x whose
origin is the bumper's centre at rest; the table is that joint's support.

Rolling resistance on a flat table (normal force m g), smoothed near rest so that the force
is continuous and a car at rest stays at rest:

.. math::

    F_{rr} = -c_{rr}\\, m g \\tanh(v / v_s)

Above a few v_s this is the Coulomb law -c_rr m g sign(v): a rolling car decelerates at
c_rr g and stops after v0^2 / (2 c_rr g), t = v0 / (c_rr g). Below v_s the force fades
linearly: the car creeps (pi^2/12) v_s^2 / (c_rr g) = 3 um further than the Coulomb law
says, over a few v_s / (c_rr g) = 3 ms. The fist's vertical push
adds to the table's load for the 10 ms of contact; it is left out of N.

The figures (:class:`CarConfig`), each a reader can check on a toy car:

- m = 0.05 kg: a small plastic toy car about 10 cm long (die-cast 1:64 cars weigh
  30-60 g, a 10 cm plastic pull-back car 40-80 g); half the ball's 0.1 kg.
- c_rr = 0.03: plastic wheels on plastic axles on a hard table roll with 0.01-0.05; with
  0.03 a car pushed to 0.5 m/s rolls 0.42 m and stops after 1.7 s (push one and see).
- v_s = 1 mm/s: well below any speed measured. The explicit force's slope c_rr m g / v_s
  = 0.015 N s/m is stable at any step (dt slope / m = 6e-5 at 0.2 ms).

With the ball's k = 5000 N/m the car's contact frequency is sqrt(k/m) = 316 rad/s (a 10 ms
contact, 50 physics steps of 0.2 ms), damping ratio c / (2 sqrt(k m)) = 0.063.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import dartpy as dart
import numpy as np

from hoapstack.constants import GRAVITY
from hoapstack.hal.dart.targets.ball import BallConfig
from hoapstack.hal.dart.targets.contact import FistContact
from hoapstack.hal.exceptions import HalError

ROLL_AXIS = np.array([1.0, 0.0, 0.0])
"""The direction the car rolls in [world]: the robot's forward direction."""
ROLL_AXIS.setflags(write=False)


@dataclass(frozen=True, slots=True)
class CarConfig:
    """The toy car's mass and rolling (module docstring); where it stands and its bumper's
    radius and contact are the ball's (:class:`~.ball.BallConfig`).

    Attributes:
        mass: m [kg].
        rolling_resistance: c_rr [-].
        creep_speed: v_s [m/s], the smoothing of the rolling resistance near rest.
    """

    mass: float = 0.05
    rolling_resistance: float = 0.03
    creep_speed: float = 1e-3

    def __post_init__(self):
        for name in ("mass", "creep_speed"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"car {name} must be > 0, got {value}")
        c = self.rolling_resistance
        if not (math.isfinite(c) and 0 <= c < 1):
            raise ValueError(f"car rolling_resistance must be in [0, 1), got {c}")

    def deceleration(self) -> float:
        """c_rr g [m/s^2]: how fast a rolling car slows down."""
        return self.rolling_resistance * GRAVITY

    def stopping_distance(self, speed: float) -> float:
        """v0^2 / (2 c_rr g) [m]: how far a car rolling at ``speed`` [m/s] goes (inf: c_rr 0)."""
        a = self.deceleration()
        return speed * speed / (2.0 * a) if a > 0 else math.inf


def make_car(config: CarConfig, origin: np.ndarray):
    """The car skeleton: one prismatic joint along :data:`ROLL_AXIS` from ``origin`` [m]."""
    skel = dart.dynamics.Skeleton("car")
    joint, body = skel.createPrismaticJointAndBodyNodePair()
    joint.setName("car_rolling")
    joint.setAxis(ROLL_AXIS)
    body.setName("car")
    inertia = dart.dynamics.Inertia()
    inertia.setMass(config.mass)
    inertia.setMoment(1e-5 * np.eye(3))  # the joint only translates: the moment never acts
    body.setInertia(inertia)
    T = dart.math.Isometry3.Identity()
    T.set_translation(np.asarray(origin, dtype=float))
    joint.setTransformFromParentBodyNode(T)
    return skel, body


@dataclass(frozen=True, slots=True)
class SimulatedCar:
    """The car in a world: its skeleton, body, the fist contact and its rolling resistance.

    Attributes:
        skeleton: the car's DART skeleton (one coordinate: x along the axis from ``origin``).
        body: its DART body (origin at the bumper's centre).
        contact: the fist-bumper spring-damper.
        mass: m [kg].
        origin: the bumper's centre at x = 0 [m], world.
        config: mass and rolling.
    """

    skeleton: Any
    body: Any
    contact: FistContact
    mass: float
    origin: np.ndarray
    config: CarConfig
    name = "car"

    def rolling_force(self, v: float) -> float:
        """F_rr [N] at speed ``v`` [m/s] along the axis (module docstring)."""
        c = self.config
        return -c.rolling_resistance * c.mass * GRAVITY * math.tanh(v / c.creep_speed)

    def apply_forces(self) -> None:
        """Rolling resistance for this physics step (DART clears joint forces each step)."""
        v = float(self.skeleton.getVelocities()[0])
        self.skeleton.setForces(np.array([self.rolling_force(v)]))

    def state_from(self, q: np.ndarray, dq: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """World position [m] (the bumper's centre) and velocity [m/s] from the fetched
        joint coordinate and rate, (1,) each."""
        return self.origin + q[0] * ROLL_AXIS, dq[0] * ROLL_AXIS

    def place(self, position, velocity=(0.0, 0.0, 0.0)) -> None:
        """Put the car's bumper at ``position`` [m] rolling at ``velocity`` [m/s]; both must
        lie along its table (a car is not lifted off it, nor pushed sideways)."""
        p = np.asarray(position, dtype=float) - self.origin
        v = np.asarray(velocity, dtype=float)
        off = np.concatenate([p - p @ ROLL_AXIS * ROLL_AXIS, v - v @ ROLL_AXIS * ROLL_AXIS])
        if p.shape != (3,) or v.shape != (3,) or np.abs(off).max() > 1e-9:
            raise HalError(f"the car rolls along x on its table at y, z = {self.origin[1]:.4f}, "
                           f"{self.origin[2]:.4f} m: cannot place it at {position} moving at "
                           f"{velocity}")
        self.skeleton.setPositions(np.array([p @ ROLL_AXIS]))
        self.skeleton.setVelocities(np.array([v @ ROLL_AXIS]))


def add_car(world: Any, config: CarConfig, ball: BallConfig, forearm: Any,
            fist_offset: np.ndarray) -> SimulatedCar:
    """Add the car to ``world`` where ``ball`` would stand, touching the fist at
    ``fist_offset`` [m] in the ``forearm`` body's frame with the ball's contact."""
    origin = np.array(ball.position, dtype=float)
    origin.setflags(write=False)
    skeleton, body = make_car(config, origin)
    world.addSkeleton(skeleton)
    contact = FistContact(ball.stiffness, ball.damping, ball.radius, forearm, fist_offset, body)
    return SimulatedCar(skeleton, body, contact, float(config.mass), origin, config)
