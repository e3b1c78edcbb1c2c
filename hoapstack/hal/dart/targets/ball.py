"""The ball of the punching task: a point mass on a stand in front of the right fist.

The ball is a 0.1 kg point mass (a small sphere, its own DART skeleton) that rests on a
frictionless stand in front of the right fist and falls to the floor when knocked off. The
stand and the floor touch the ball through DART's rigid contacts; the fist touches it
through the spring-damper of :mod:`.contact`, as in the paper.

Defaults: k = 5000 N/m, c = 2 N s/m. Then the ball's contact frequency is
sqrt(k/m) = 224 rad/s (a 14 ms contact, 70 physics steps of 0.2 ms), the
damping ratio c / (2 sqrt(k m)) = 0.045 (restitution ~0.87), and a 1 m/s
impact compresses 4.5 mm, well inside the 20 mm radius.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import dartpy as dart
import numpy as np
import pinocchio as pin

from hoapstack.hal.dart.targets.contact import FistContact


@dataclass(frozen=True, slots=True)
class BallConfig:
    """Where the ball sits and how it touches the fist.

    Attributes:
        position: ball centre at rest in the world [m]; the stand's top is r below it.
        radius: ball radius [m].
        mass: ball mass [kg].
        stiffness: fist-ball spring k [N/m].
        damping: fist-ball damper c [N s/m].
        stand: put the ball on a stand (False: it starts in free fall).
        enabled: simulate the ball at all.
    """

    # where the whole-body punch (hoapstack.wholebody.punch.PunchParams) meets it: fist at
    # x = q + 0.75 p = 0.164 m in the torso frame of the crouched stance, plus the radius
    position: tuple[float, float, float] = (0.2175, -0.10, 0.336)
    radius: float = 0.02
    mass: float = 0.1
    stiffness: float = 5000.0
    damping: float = 2.0
    stand: bool = True
    enabled: bool = True

    def __post_init__(self):
        p = np.asarray(self.position, dtype=float)
        if p.shape != (3,) or not np.all(np.isfinite(p)):
            raise ValueError(f"ball position must be 3 finite numbers, got {self.position}")
        for name in ("radius", "mass", "stiffness"):
            if not getattr(self, name) > 0:
                raise ValueError(f"ball {name} must be > 0, got {getattr(self, name)}")
        if not self.damping >= 0:
            raise ValueError(f"ball damping must be >= 0, got {self.damping}")
        if self.stand and p[2] - self.radius <= 0:
            raise ValueError(f"ball on a stand must sit above the floor, got z = {p[2]}")


def make_ball(config: BallConfig):
    """The ball skeleton (a FreeJoint and a collidable sphere) at its rest position."""
    skel = dart.dynamics.Skeleton("ball")
    joint, body = skel.createFreeJointAndBodyNodePair()
    body.setName("ball")
    shape = dart.dynamics.SphereShape(config.radius)
    node = body.createShapeNode(shape)
    node.createCollisionAspect()
    # frictionless: DART takes the smaller coefficient of a pair, so the stand (and the
    # floor) only push along the normal and the fist alone sets the horizontal momentum
    node.createDynamicsAspect().setFrictionCoeff(0.0)
    inertia = dart.dynamics.Inertia()
    inertia.setMass(config.mass)
    inertia.setMoment(0.4 * config.mass * config.radius ** 2 * np.eye(3))
    body.setInertia(inertia)
    T = dart.math.Isometry3.Identity()
    T.set_translation(np.asarray(config.position, dtype=float))
    skel.setPositions(dart.dynamics.FreeJoint.convertToPositions(T))
    return skel, body, node


def ball_state(skeleton) -> tuple[np.ndarray, np.ndarray]:
    """World position [m] and velocity [m/s] of the ball from its FreeJoint coordinates.

    FreeJoint coordinates are (rotation vector, translation) and the body-frame
    twist (angular, linear); the linear part is rotated to the world. (The ball
    never spins: every force on it, frictionless contacts and the fist's, acts
    through its centre.) Read from the skeleton's coordinates, which the backend
    fetches once per tick anyway, rather than through the body's frame getters.
    """
    return ball_state_from(skeleton.getPositions(), skeleton.getVelocities())


def ball_state_from(q: np.ndarray, dq: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """:func:`ball_state` from already fetched FreeJoint positions q (6,) and velocities dq
    (6,); returns new arrays."""
    rotvec = q[:3]
    if not rotvec.any():
        return q[3:].copy(), dq[3:].copy()
    return q[3:].copy(), pin.exp3(rotvec) @ dq[3:]


def make_stand(config: BallConfig):
    """A static, frictionless post whose top touches the ball's bottom."""
    x, y, z = config.position
    height = z - config.radius
    skel = dart.dynamics.Skeleton("ball_stand")
    joint, body = skel.createWeldJointAndBodyNodePair()
    body.setName("ball_stand")
    node = body.createShapeNode(dart.dynamics.BoxShape([0.02, 0.02, height]))
    node.createCollisionAspect()
    node.createDynamicsAspect().setFrictionCoeff(0.0)  # the ball slides off freely
    T = dart.math.Isometry3.Identity()
    T.set_translation([x, y, 0.5 * height])
    joint.setTransformFromParentBodyNode(T)
    return skel


@dataclass(frozen=True, slots=True)
class SimulatedBall:
    """The ball in a world: its skeleton, its body and its contact with the fist.

    Attributes:
        skeleton: the ball's DART skeleton (a FreeJoint: rotation vector, translation).
        body: its DART body.
        contact: the fist-ball spring-damper.
    """

    skeleton: Any
    body: Any
    contact: FistContact
    mass: float
    name = "ball"

    def state_from(self, q: np.ndarray, dq: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """World position [m] and velocity [m/s] from the skeleton's fetched coordinates."""
        return ball_state_from(q, dq)

    def apply_forces(self) -> None:
        """Forces of its own on each physics step: none (the stand and floor are DART's)."""

    def place(self, position, velocity=(0.0, 0.0, 0.0)) -> None:
        """Put the ball at ``position`` [m] with linear ``velocity`` [m/s], not spinning."""
        T = dart.math.Isometry3.Identity()
        T.set_translation(np.asarray(position, dtype=float))
        self.skeleton.setPositions(dart.dynamics.FreeJoint.convertToPositions(T))
        self.skeleton.setVelocities(np.concatenate([np.zeros(3),
                                                    np.asarray(velocity, float)]))


def add_ball(world: Any, config: BallConfig, forearm: Any,
             fist_offset: np.ndarray) -> SimulatedBall:
    """Add the ball (and its stand, if any) to ``world``, touching the fist at ``fist_offset``
    [m] in the ``forearm`` body's frame."""
    skeleton, body, _ = make_ball(config)
    world.addSkeleton(skeleton)
    if config.stand:
        world.addSkeleton(make_stand(config))
    contact = FistContact(config.stiffness, config.damping, config.radius, forearm,
                          fist_offset, body)
    return SimulatedBall(skeleton, body, contact, float(config.mass))
