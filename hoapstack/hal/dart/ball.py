"""The ball of the punching task and the fist-ball spring-damper contact.

The ball is a 0.1 kg point mass (a small sphere, its own DART skeleton) that
rests on a frictionless stand in front of the right fist and falls to the
floor when knocked off. The stand and the floor touch the ball through DART's
rigid contacts; the fist touches it through a spring-damper computed here, as
in the paper. The fist is its tip point (URDF frame ``r_fist``), the ball a
sphere of radius r. With d = p_ball - p_fist, n = d/|d|:

.. math::

    \\delta = r - |d|, \\qquad \\dot\\delta = -(v_{ball} - v_{fist}) \\cdot n, \\qquad
    F = \\max(0,\\; k \\delta + c \\dot\\delta)\\; n \\quad (\\delta > 0)

F acts on the ball and -F on the forearm at the fist tip. The force is only
repulsive (clipped at zero), and the damper only removes energy: over one
contact the spring returns at most what it stored and the clip only removes
restoring force, so the contact never creates energy (in continuous time; at
the 0.2 ms step a spring-only bounce off a rigid fist returns the ball's speed
to within 0.02 %, see tests/hal/dart/test_ball.py).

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


class FistBallContact:
    """The spring-damper between the fist tip and the ball (see the module docstring).

    Args:
        config: stiffness, damping, radius.
        forearm: the DART r_forearm body.
        fist_offset: the fist tip in the forearm frame [m], (3,).
        ball: the DART ball body.
    """

    def __init__(self, config: BallConfig, forearm, fist_offset: np.ndarray, ball):
        self.k, self.c, self.r = config.stiffness, config.damping, config.radius
        self.forearm, self.ball = forearm, ball
        self._ball_skel = ball.getSkeleton()
        self._world = dart.dynamics.Frame.World()  # getTransform(World): the world pose
        self.offset = np.asarray(fist_offset, dtype=float)
        self.force = np.zeros(3)  # last force on the ball [N]
        self.touching = False

    def fist_position(self) -> np.ndarray:
        """World position of the fist tip [m]."""
        T = self.forearm.getTransform(self._world)
        return T.rotation() @ self.offset + T.translation()

    def gap(self) -> float:
        """Distance from the fist tip to the ball's surface [m] (negative: penetrating)."""
        d = self._ball_skel.getPositions()[3:] - self.fist_position()
        return float(np.sqrt(d @ d)) - self.r

    def apply(self) -> bool:
        """Compute the force for this physics step and add it to both bodies; True if touching."""
        p_f = self.fist_position()
        d = self.ball.getTransform(self._world).translation() - p_f
        dist = float(np.linalg.norm(d))
        delta = self.r - dist
        if delta <= 0.0 or dist == 0.0:
            self.force[:] = 0.0
            self.touching = False
            return False
        n = d / dist
        v_rel = np.asarray(self.ball.getLinearVelocity()) - np.asarray(
            self.forearm.getLinearVelocity(self.offset))
        magnitude = max(0.0, self.k * delta - self.c * float(np.dot(v_rel, n)))
        self.force = magnitude * n
        self.ball.addExtForce(self.force)
        self.forearm.addExtForce(-self.force, self.offset, False, True)
        self.touching = True
        return True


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
    contact: FistBallContact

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
    return SimulatedBall(skeleton, body, FistBallContact(config, forearm, fist_offset, body))
