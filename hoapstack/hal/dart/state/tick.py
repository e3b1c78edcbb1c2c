"""What one tick of the simulation leaves behind: the fetched state and the sensor readings.

Both are taken once at the end of a tick and shared: the divergence checks,
the sensor frame and the ground truth read the same :class:`TickState`, so a
frame describes the end of its tick and each DART vector is fetched once.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True, slots=True)
class TickState:
    """The DART state at the end of a tick.

    Attributes:
        positions: the robot's DART coordinates (n_dofs,): 6 root (FreeJoint), then joints.
        velocities: their rates (n_dofs,): root twist (angular, linear; torso frame), joints.
        q: joint angles in model order (21,) [rad], read-only.
        dq: joint velocities in model order (21,) [rad/s], read-only.
        target: the punch target's (ball's or car's) world position [m] and velocity [m/s],
            (3,) each, read-only; None without one.
    """

    positions: np.ndarray
    velocities: np.ndarray
    q: np.ndarray
    dq: np.ndarray
    target: tuple[np.ndarray, np.ndarray] | None


@dataclass(frozen=True, slots=True)
class Readings:
    """The sensors and the torso's motion sampled at the end of a tick (world axes).

    Attributes:
        rotation: the torso's rotation, torso to world (3, 3).
        position: the torso origin (3,) [m].
        angular: the torso's angular velocity (3,) [rad/s].
        linear: the velocity of the torso origin (3,) [m/s].
        sole_forces: the eight sole sensors (8,) [N], read-only.
        gyro: the IMU's angular rate, IMU axes (3,) [rad/s], read-only.
        accel: the IMU's specific force, IMU axes (3,) [m/s^2], read-only.
        colliding: the named bodies in collision after the tick's last physics step.
    """

    rotation: np.ndarray
    position: np.ndarray
    angular: np.ndarray
    linear: np.ndarray
    sole_forces: np.ndarray
    gyro: np.ndarray
    accel: np.ndarray
    colliding: frozenset[str]
