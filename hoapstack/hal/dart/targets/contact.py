"""The fist's spring-damper contact with a punch target (the ball, or the toy car's bumper).

The fist is its tip point (URDF frame ``r_fist``); the target's surface there is a sphere of
radius r around the target body's origin (the ball itself; the rounded rear bumper of the
car). With d = p_target - p_fist, n = d/|d|:

.. math::

    \\delta = r - |d|, \\qquad \\dot\\delta = -(v_{target} - v_{fist}) \\cdot n, \\qquad
    F = \\max(0,\\; k \\delta + c \\dot\\delta)\\; n \\quad (\\delta > 0)

F acts on the target at its origin and -F on the forearm at the fist tip. The force is only
repulsive (clipped at zero), and the damper only removes energy: over one contact the
spring returns at most what it stored and the clip only removes restoring force, so the
contact never creates energy (in continuous time; at the 0.2 ms step a spring-only bounce
off a rigid fist returns the ball's speed to within 0.02 %, see tests/hal/dart/test_ball.py).

What a joint of the target does with F is the target's: the ball (a FreeJoint) takes all
of it; the car (a prismatic joint along its rolling axis) only the component along the axis,
its wheels and the table the rest.
"""

from __future__ import annotations

from typing import Any

import dartpy as dart
import numpy as np


class FistContact:
    """The spring-damper between the fist tip and a target body (see the module docstring).

    Args:
        stiffness: k [N/m].
        damping: c [N s/m].
        radius: r [m], the target's surface around its body origin.
        forearm: the DART r_forearm body.
        fist_offset: the fist tip in the forearm frame [m], (3,).
        target: the DART body the fist strikes (its origin is the sphere's centre).
    """

    def __init__(self, stiffness: float, damping: float, radius: float, forearm: Any,
                 fist_offset: np.ndarray, target: Any):
        self.k, self.c, self.r = float(stiffness), float(damping), float(radius)
        self.forearm, self.target = forearm, target
        self._world = dart.dynamics.Frame.World()  # getTransform(World): the world pose
        self.offset = np.asarray(fist_offset, dtype=float)
        self.force = np.zeros(3)  # last force on the target [N]
        self.touching = False

    def fist_position(self) -> np.ndarray:
        """World position of the fist tip [m]."""
        T = self.forearm.getTransform(self._world)
        return T.rotation() @ self.offset + T.translation()

    def gap(self) -> float:
        """Distance from the fist tip to the target's surface [m] (negative: penetrating)."""
        d = self.target.getTransform(self._world).translation() - self.fist_position()
        return float(np.sqrt(d @ d)) - self.r

    def apply(self) -> bool:
        """Compute the force for this physics step and add it to both bodies; True if touching."""
        p_f = self.fist_position()
        d = self.target.getTransform(self._world).translation() - p_f
        dist = float(np.linalg.norm(d))
        delta = self.r - dist
        if delta <= 0.0 or dist == 0.0:
            self.force[:] = 0.0
            self.touching = False
            return False
        n = d / dist
        v_rel = np.asarray(self.target.getLinearVelocity()) - np.asarray(
            self.forearm.getLinearVelocity(self.offset))
        magnitude = max(0.0, self.k * delta - self.c * float(np.dot(v_rel, n)))
        self.force = magnitude * n
        self.target.addExtForce(self.force)
        self.forearm.addExtForce(-self.force, self.offset, False, True)
        self.touching = True
        return True
