"""Simulated sensors: the eight sole force sensors and the torso IMU.

Sole sensors. DART fills each contact's ``force`` after a step (verified: the
normal forces of the last step sum to m g in quiet stance, see
tests/hal/test_dart.py). Per foot, the contact forces are reduced to the
normal force F and the centre of pressure p (in the foot frame):

.. math::

    F = \\sum_j f_j \\cdot n, \\qquad p = \\sum_j (f_j \\cdot n)\\, x_j / F

and F is split over the four corner sensors with bilinear weights, u along x
(rear -> front) and v along y (right -> left) of the sole rectangle:

.. math::

    f_{fl} = F u v, \\; f_{fr} = F u (1 - v), \\; f_{rl} = F (1 - u) v, \\; f_{rr} = F (1-u)(1-v)

Bilinear weights reproduce any affine function of the corners, so the ZMP a
controller computes from the eight forces and the corner positions,
sum_k f_k r_k / sum_k f_k, equals the contact centre of pressure exactly
(on the sole plane). The corner offsets in the foot frame come from the
pinocchio model's l_fsr_* / r_fsr_* frames.

IMU. Gyro: the torso's angular velocity in the IMU frame. Accelerometer: the
specific force of the IMU point, a - g, in the IMU frame, with a the mean
acceleration over the last tick, (v(t) - v(t - dt)) / dt, which includes
contact impulses that DART's per-step accelerations leave out. At rest it
reads +9.81 m/s^2 along the IMU's z.
"""

from __future__ import annotations

import numpy as np

from hoapstack.hal.types import SOLE_FORCE_ORDER
from hoapstack.model import FEET, Hoap2Model

GRAVITY = np.array([0.0, 0.0, -9.81])  # [m/s^2]


def frame_offset(model: Hoap2Model, frame: str, parent: str) -> np.ndarray:
    """Placement (4x4) of a model frame in a parent link's frame (constant: a fixed joint)."""
    q = np.zeros(len(model.joint_names))
    rel = model.frame_placement(parent, q).inverse() * model.frame_placement(frame, q)
    return rel.homogeneous.copy()


class SoleSensors:
    """Eight corner force sensors emulated from DART's contact forces.

    Args:
        model: the nominal model (corner offsets in the foot frames).
        feet: the DART foot bodies, left then right.
    """

    def __init__(self, model: Hoap2Model, feet):
        self.feet = tuple(feet)
        self.foot_names = tuple(f.getName() for f in self.feet)
        corners = []
        for foot, name in zip(FEET, self.foot_names, strict=True):
            tags = [s for s in SOLE_FORCE_ORDER if s.startswith(foot + "_")]
            corners.append(np.array([frame_offset(model, t, name)[:3, 3] for t in tags]))
        self.corners = np.array(corners)  # (2, 4, 3) in each foot frame: fl, fr, rl, rr
        c = self.corners[0]
        self.x_rear, self.x_front = c[2, 0], c[0, 0]
        self.y_right, self.y_left = c[1, 1], c[0, 1]
        self.forces = np.zeros(8)
        self.in_contact = [False, False]
        self.pairs: set[tuple[str, str]] = set()
        self._foot_index = {name: k for k, name in enumerate(self.foot_names)}

    def update(self, contacts, shape_body: dict[int, str]) -> np.ndarray:
        """Sensor forces [N] (8,) from the contacts of the last physics step.

        Args:
            contacts: DART contacts of the last step.
            shape_body: id(shape node) -> body name (see ``DartBackend._shape_names``).

        Also sets :attr:`pairs`, the set of touching (body, body) name pairs.
        """
        pairs = set()
        foot_of = self._foot_index
        which, signs, forces, points = [], [], [], []
        for c in contacts:
            name1 = shape_body.get(id(c.collisionObject1.getShapeFrame()), "")
            name2 = shape_body.get(id(c.collisionObject2.getShapeFrame()), "")
            pairs.add((name1, name2))
            # DART's contact force acts on object 1; the foot gets its negative when it is object 2
            k = foot_of.get(name1)
            sign = 1.0
            if k is None:
                k, sign = foot_of.get(name2), -1.0
                if k is None:
                    continue
            which.append(k)
            signs.append(sign)
            forces.append(c.force)
            points.append(c.point)
        self.pairs = pairs
        F = np.zeros(2)
        cop = np.zeros((2, 3))
        if which:
            which_a = np.array(which)
            normals = np.array([np.asarray(f.getWorldTransform().rotation())[:, 2]
                                for f in self.feet])
            fn = np.array(signs) * np.einsum("ij,ij->i", np.array(forces), normals[which_a])
            fn = np.maximum(fn, 0.0)
            np.add.at(F, which_a, fn)
            np.add.at(cop, which_a, fn[:, None] * np.array(points))
        out = self.forces
        for k in range(2):
            self.in_contact[k] = F[k] > 0.0
            if F[k] <= 0.0:
                out[4 * k:4 * k + 4] = 0.0
                continue
            T = self.feet[k].getWorldTransform()
            p = np.asarray(T.rotation()).T @ (cop[k] / F[k] - np.asarray(T.translation()))
            u = min(max((p[0] - self.x_rear) / (self.x_front - self.x_rear), 0.0), 1.0)
            v = min(max((p[1] - self.y_right) / (self.y_left - self.y_right), 0.0), 1.0)
            out[4 * k:4 * k + 4] = F[k] * np.array([u * v, u * (1 - v), (1 - u) * v,
                                                    (1 - u) * (1 - v)])
        return out.copy()

    def corner_positions(self) -> np.ndarray:
        """World positions (8, 3) of the sensor corners, :data:`SOLE_FORCE_ORDER`."""
        out = []
        for foot, corners in zip(self.feet, self.corners, strict=True):
            T = foot.getWorldTransform()
            out.append(corners @ np.asarray(T.rotation()).T + np.asarray(T.translation()))
        return np.concatenate(out)


class Imu:
    """Torso IMU at the model's ``imu`` frame.

    Args:
        model: the nominal model (IMU placement in the torso frame).
        torso: the DART torso body.
        dt: the tick over which the accelerometer averages [s].
    """

    def __init__(self, model: Hoap2Model, torso, dt: float):
        self.torso = torso
        T = frame_offset(model, "imu", torso.getName())
        self.offset = T[:3, 3].copy()
        self.R_ti = T[:3, :3].copy()  # IMU axes in the torso frame
        self.dt = dt
        self.v_prev: np.ndarray | None = None
        self.accel = -GRAVITY.copy()
        self.gyro = np.zeros(3)

    def update(self) -> None:
        """Sample at the end of a tick."""
        R = np.asarray(self.torso.getWorldTransform().rotation()) @ self.R_ti
        w = np.asarray(self.torso.getAngularVelocity())
        v = np.asarray(self.torso.getLinearVelocity(self.offset))
        a = np.zeros(3) if self.v_prev is None else (v - self.v_prev) / self.dt
        self.v_prev = v
        self.gyro = R.T @ w
        self.accel = R.T @ (a - GRAVITY)
