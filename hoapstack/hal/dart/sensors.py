"""The sole force sensors read from DART: each foot's ground wrench, then the FSR split.

The split of a foot wrench onto the eight corner sensors and the IMU are
engine-independent (:mod:`hoapstack.hal.sensor_models`); this module only
finds the ground wrench on each foot in the DART world. Two ways, which agree
to 1 mN (tests/hal/dart/test_sensors.py; DART's contact points sit up to
0.5 mm inside the sole, where friction adds a tiny moment):

- :meth:`SoleForceSensors.update` (used every tick): the leg's joint-space
  constraint forces tau_c (``Skeleton.getConstraintForces``, the contact
  impulses / dt) are the foot wrench w = (n_o, f) at the sole centre o mapped
  through the 6 x 6 Jacobian J_leg of the leg's six joints (rows: angular,
  linear; world axes), so

  .. math::

      \\tau_{c,leg} = J_{leg}^T w \\quad\\Rightarrow\\quad w = J_{leg}^{-T} \\tau_{c,leg}

  It assumes the only constraints on a leg are its sole contacts: while a leg
  joint sits on its position limit the limit's torque would be read as sole
  load (not the case in stance).
- :meth:`SoleForceSensors.from_contacts` (a reference for tests): DART fills
  each contact's ``force`` after a step (they sum to m g in quiet stance);
  F = sum_j f_j . n and p = sum_j (f_j . n) x_j / F over the foot's contact
  points x_j, with n the sole normal.

The backend feeds :meth:`SoleForceSensors.update` the mean of tau_c over the
tick's physics steps (with the Jacobian at the tick's end): the servo targets
step once per millisecond, so the contact forces ring within a tick (+-2 N at
the substeps while swaying) and a single substep is a noisy sample; the mean
obeys Newton, sum F = m (g + a_CoM,z), tick by tick.
"""

from __future__ import annotations

from typing import Any

import dartpy as dart
import numpy as np
from numba import njit

from hoapstack.hal import sensor_models
from hoapstack.hal.sensor_models import SoleForceSplit

# the world frame, for Frame.getTransform(WORLD) (the same matrix as getWorldTransform(),
# through the cheaper binding: the no-argument overload converts its defaults)
WORLD = dart.dynamics.Frame.World()
LEG_JOINTS = ("hip_yaw", "hip_pitch", "hip_roll", "knee", "ankle_pitch", "ankle_roll")


@njit(cache=True)
def leg_wrenches(JT: np.ndarray, tau: np.ndarray) -> np.ndarray:
    """w = J_leg^{-T} tau_c,leg for both legs (the module docstring): (2, 6) wrenches
    (n_o, f) from J_leg^T (2, 6, 6) and the legs' constraint forces tau (12,), left first."""
    w = np.empty((2, 6))
    for k in range(2):
        w[k] = np.linalg.solve(JT[k], tau[6 * k:6 * k + 6])
    return w


@njit(cache=True)
def sole_forces(J_left: np.ndarray, J_right: np.ndarray, R_left: np.ndarray,
                R_right: np.ndarray, tau_c: np.ndarray, leg_dofs: np.ndarray,
                leg_cols: np.ndarray, centres: np.ndarray, box: np.ndarray
                ) -> tuple[np.ndarray, np.ndarray]:
    """The eight sensor forces [N] and each foot's contact from the constraint forces:
    w = J_leg^{-T} tau_c,leg (:func:`leg_wrenches`), then the split of
    :func:`~hoapstack.hal.sensor_models.corner_forces`.

    Args:
        J_left, J_right: each foot's world Jacobian at its sole centre (6, n_k), DART's;
            R_left, R_right: each foot's rotation, foot to world (3, 3); tau_c: the
            joint-space constraint forces (n_dofs,); leg_dofs: both legs' DOFs (12,), left
            first; leg_cols: the legs' columns of each foot's Jacobian (2, 6).
    """
    JT = np.empty((2, 6, 6))
    JT[0] = J_left[:, leg_cols[0]].T
    JT[1] = J_right[:, leg_cols[1]].T
    R = np.empty((2, 3, 3))
    R[0], R[1] = R_left, R_right
    return sensor_models.corner_forces(R, leg_wrenches(JT, tau_c[leg_dofs]), centres, box)


def warm_up() -> None:
    """Compile (or load from numba's cache) the sensors' kernels, for Jacobians and
    rotations in Fortran order (Eigen's, as dartpy returns them)."""
    J, R = np.asfortranarray(np.eye(6)), np.asfortranarray(np.eye(3))
    sole_forces(J, J, R, R, np.zeros(12), np.arange(12), np.arange(12).reshape(2, 6) % 6,
                np.zeros((2, 3)), np.array([-1.0, 1.0, -1.0, 1.0]))
    sensor_models.warm_up()


class SoleForceSensors:
    """The eight corner force sensors of the simulated robot (see the module docstring).

    Args:
        split: the sensor layout and the wrench-to-corners split.
        robot: the DART skeleton.
        feet: the DART foot bodies, left then right.
    """

    def __init__(self, split: SoleForceSplit, robot: Any, feet: tuple[Any, Any]):
        self.split = split
        self.robot = robot
        self.feet = tuple(feet)
        self.foot_names = tuple(f.getName() for f in self.feet)
        dofs, cols = [], []
        for side, body in zip(("l", "r"), self.feet, strict=True):
            leg = [robot.getDof(f"{side}_{j}").getIndexInSkeleton() for j in LEG_JOINTS]
            dependent = [body.getDependentGenCoordIndex(i)
                         for i in range(body.getNumDependentGenCoords())]
            dofs.append(np.array(leg))
            cols.append(np.array([dependent.index(d) for d in leg]))
        self._leg_dofs = np.concatenate(dofs).astype(np.int64)  # both legs' DOFs, left first
        self._leg_cols = np.array(cols, dtype=np.int64)  # the legs' columns of each foot's J
        self.in_contact = (False, False)
        warm_up()

    def update(self, tau_c: np.ndarray | None = None) -> np.ndarray:
        """Sensor forces [N] (8,) from the legs' constraint forces (a new read-only array).

        Args:
            tau_c: joint-space constraint forces (n_dofs,), e.g. the mean over a tick's
                physics steps; those of the last physics step when None.
        """
        if tau_c is None:
            tau_c = self.robot.getConstraintForces()
        (left, right), centres = self.feet, self.split.centres
        forces, contact = sole_forces(
            left.getWorldJacobian(centres[0]), right.getWorldJacobian(centres[1]),
            left.getTransform(WORLD).rotation(), right.getTransform(WORLD).rotation(),
            tau_c, self._leg_dofs, self._leg_cols, centres, self.split.box)
        forces.setflags(write=False)
        self.in_contact = (bool(contact[0]), bool(contact[1]))
        return forces

    def from_contacts(self, contacts: Any, shape_body: dict[int, str]) -> np.ndarray:
        """Sensor forces [N] (8,) from the contact list of the last physics step (reference).

        Args:
            contacts: DART contacts of the last step.
            shape_body: id(shape node) -> body name (the caller keeps the shape node
                wrappers alive, so their ids stay valid).
        """
        out = np.zeros(8)
        for k, foot in enumerate(self.feet):
            T = foot.getTransform(WORLD)
            R = np.asarray(T.rotation())
            F, moment = 0.0, np.zeros(3)
            for c in contacts:
                name1 = shape_body.get(id(c.collisionObject1.getShapeFrame()), "")
                name2 = shape_body.get(id(c.collisionObject2.getShapeFrame()), "")
                # DART's contact force acts on object 1; the foot gets its negative as object 2
                sign = 1.0 if name1 == self.foot_names[k] else (
                    -1.0 if name2 == self.foot_names[k] else 0.0)
                fn = sign * float(np.dot(c.force, R[:, 2]))
                if fn > 0.0:
                    F += fn
                    moment += fn * np.asarray(c.point)
            if F > 0.0:
                p = R.T @ (moment / F - np.asarray(T.translation()))
                out[4 * k:4 * k + 4] = self.split.split(F, p[0], p[1])
        return out

    def corner_positions(self) -> np.ndarray:
        """World positions (8, 3) [m] of the sensor corners, :data:`SOLE_FORCE_ORDER`."""
        poses = [foot.getTransform(WORLD) for foot in self.feet]
        return self.split.corner_positions([T.rotation() for T in poses],
                                           [T.translation() for T in poses])
