"""Engine-independent sensor models: the eight sole force sensors and the torso IMU.

Any plant that knows a foot's ground wrench or the torso's motion (the DART
world, a kinematic plant, a mock) turns it into what the HOAP-2's sensors read
with these models; nothing here imports a physics engine.

Sole force sensors. Per foot, the ground's push on the sole, a wrench
w = (n_o, f) about the sole centre o (world axes), is reduced to its normal
force F and centre of pressure p on the sole plane, in the foot frame with
rotation R (foot to world):

.. math::

    n = R^T n_o, \\quad F = (R^T f)_z, \\quad p = o + (-n_y / F, \\; n_x / F)

and F is split over the four corner sensors with bilinear weights, u along x
(rear -> front) and v along y (right -> left) of the sole rectangle, clipped
to [0, 1]:

.. math::

    f_{fl} = F u v, \\; f_{fr} = F u (1 - v), \\; f_{rl} = F (1 - u) v, \\; f_{rr} = F (1-u)(1-v)

Bilinear weights reproduce any affine function of the corners, so the ZMP a
controller computes from the eight forces and the corner positions,
sum_k f_k r_k / sum_k f_k, equals the contact centre of pressure exactly
(on the sole plane). The corner offsets in the foot frame come from the
pinocchio model's l_fsr_* / r_fsr_* frames.

IMU. Gyro: the torso's angular velocity w in the IMU frame. Accelerometer:
the specific force of the IMU point in the IMU frame, with a the mean
acceleration over the last tick (which includes contact impulses that
per-step accelerations leave out):

.. math::

    v_{imu} = v + w \\times (R_{torso} r_{imu}), \\quad
    a = \\frac{v_{imu}(t) - v_{imu}(t - \\Delta t)}{\\Delta t}, \\quad
    \\mathrm{accel} = R^T (a - g), \\quad \\mathrm{gyro} = R^T w

with R = R_torso R_ti the IMU's axes in the world. At rest it reads
+9.81 m/s^2 along the IMU's z.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numba import njit

from hoapstack.constants import GRAVITY_VECTOR
from hoapstack.hal.types import SOLE_FORCE_ORDER
from hoapstack.model import FEET, Hoap2Model

GRAVITY = GRAVITY_VECTOR.copy()  # a module global the kernels read as a constant
MIN_NORMAL_FORCE = 1e-9  # [N]: at or below this a foot is out of contact (all corners read 0)


def frame_offset(model: Hoap2Model, frame: str, parent: str) -> np.ndarray:
    """Placement (4, 4) of a model frame in a parent link's frame (constant: a fixed joint)."""
    q = np.zeros(len(model.joint_names))
    rel = model.frame_placement(parent, q).inverse() * model.frame_placement(frame, q)
    return rel.homogeneous.copy()


@njit(cache=True)
def bilinear_split(F: float, px: float, py: float, box: np.ndarray) -> np.ndarray:
    """Corner forces (fl, fr, rl, rr) [N] of a normal force F at the CoP (px, py) [m], foot
    frame, over the sole rectangle box = (x_rear, x_front, y_right, y_left): the module
    docstring's bilinear weights u, v, clipped to [0, 1]."""
    x_rear, x_front, y_right, y_left = box
    u = min(max((px - x_rear) / (x_front - x_rear), 0.0), 1.0)
    v = min(max((py - y_right) / (y_left - y_right), 0.0), 1.0)
    return np.array([F * (u * v), F * (u * (1 - v)), F * ((1 - u) * v), F * ((1 - u) * (1 - v))])


@njit(cache=True)
def corner_forces(rotations: np.ndarray, wrenches: np.ndarray, centres: np.ndarray,
                  box: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Both feet's ground wrenches to the eight sensor forces (the module docstring):
    n = R^T n_o, F = (R^T f)_z, p = o + (-n_y / F, n_x / F), then :func:`bilinear_split`.

    Args:
        rotations: each foot's R, foot to world, (2, 3, 3); wrenches: (n_o, f) per foot
            about its sole centre, world axes, (2, 6); centres: the sole centres o in the
            foot frames, (2, 3); box: the sole rectangle of :func:`bilinear_split`.

    Returns:
        The forces (8,) [N] in SOLE_FORCE_ORDER and, per foot, F > MIN_NORMAL_FORCE (2,).
    """
    out = np.zeros(8)
    contact = np.zeros(2, dtype=np.bool_)
    for k in range(2):
        R = rotations[k]
        n = wrenches[k, :3] @ R  # n^T = n_o^T R, i.e. n = R^T n_o
        F = (wrenches[k, 3:] @ R)[2]  # F = (R^T f)_z
        if F <= MIN_NORMAL_FORCE:
            continue
        contact[k] = True
        out[4 * k:4 * k + 4] = bilinear_split(F, centres[k, 0] - n[1] / F,
                                              centres[k, 1] + n[0] / F, box)
    return out, contact


def warm_up() -> None:
    """Compile (or load from numba's cache) the sole-force kernels."""
    corner_forces(np.tile(np.eye(3), (2, 1, 1)), np.zeros((2, 6)), np.zeros((2, 3)),
                  np.array([-1.0, 1.0, -1.0, 1.0]))


class SoleForceSplit:
    """The split of each foot's ground wrench onto its four corner sensors (module docstring).

    Args:
        corners: sensor offsets in each foot frame (2, 4, 3), left foot first, each foot
            in :data:`SOLE_FORCE_ORDER` (fl, fr, rl, rr) [m].
        centres: sole centres o in the foot frames (2, 3) [m].
    """

    def __init__(self, corners: np.ndarray, centres: np.ndarray):
        self.corners = np.array(corners, dtype=float)  # (2, 4, 3)
        self.centres = np.array(centres, dtype=float)  # (2, 3)
        if self.corners.shape != (2, 4, 3) or self.centres.shape != (2, 3):
            raise ValueError(f"sole corners must be (2, 4, 3) and centres (2, 3), got "
                             f"{self.corners.shape} and {self.centres.shape}")
        fl, fr, rl, _ = self.corners[0].tolist()
        self.x_rear, self.x_front = rl[0], fl[0]
        self.y_right, self.y_left = fr[1], fl[1]
        self.box = np.array([self.x_rear, self.x_front, self.y_right, self.y_left])

    @classmethod
    def from_model(cls, model: Hoap2Model) -> SoleForceSplit:
        """The HOAP-2's sensor corners and sole centres, from the model's frames in the
        ``l_foot`` / ``r_foot`` links."""
        corners, centres = [], []
        for foot in FEET:
            link = f"{foot}_foot"
            tags = [s for s in SOLE_FORCE_ORDER if s.startswith(foot + "_")]
            corners.append([frame_offset(model, t, link)[:3, 3] for t in tags])
            centres.append(frame_offset(model, f"{foot}_sole", link)[:3, 3])
        return cls(np.array(corners), np.array(centres))

    def split(self, F: float, px: float, py: float) -> tuple[float, float, float, float]:
        """Corner forces (fl, fr, rl, rr) [N] of a normal force F [N] at the CoP (px, py)
        [m] in the foot frame: the bilinear weights, clipped to the sole."""
        fl, fr, rl, rr = bilinear_split(F, px, py, self.box).tolist()
        return fl, fr, rl, rr

    def from_wrenches(self, rotations: Sequence[np.ndarray] | np.ndarray, wrenches: np.ndarray
                      ) -> tuple[np.ndarray, tuple[bool, bool]]:
        """The eight sensor forces from each foot's ground wrench (:func:`corner_forces`).

        Args:
            rotations: each foot's rotation R, foot to world (3, 3), left then right.
            wrenches: each foot's ground wrench (n_o, f) about its sole centre, world
                axes (2, 6) [N m, N].

        Returns:
            The forces (8,) [N] in :data:`SOLE_FORCE_ORDER` (a new read-only array) and,
            per foot, whether it is in contact (F above :data:`MIN_NORMAL_FORCE`).
        """
        out, contact = corner_forces(np.asarray(rotations, dtype=float),
                                     np.asarray(wrenches, dtype=float), self.centres, self.box)
        out.setflags(write=False)
        return out, (bool(contact[0]), bool(contact[1]))

    def corner_positions(self, rotations: Sequence[np.ndarray],
                         translations: Sequence[np.ndarray]) -> np.ndarray:
        """World positions (8, 3) [m] of the sensor corners, :data:`SOLE_FORCE_ORDER`, for
        each foot's pose (rotation (3, 3) and origin (3,), left then right)."""
        return np.concatenate([corners @ np.asarray(R).T + np.asarray(p) for corners, R, p
                               in zip(self.corners, rotations, translations, strict=True)])


@njit(cache=True)
def imu_sample(R_torso: np.ndarray, w: np.ndarray, v_torso: np.ndarray, R_ti: np.ndarray,
               offset: np.ndarray, v_prev: np.ndarray, first: bool, dt: float
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """gyro = R^T w, accel = R^T (a - g) with R = R_torso R_ti, v_imu = v + w x (R_torso r)
    and a = (v_imu - v_imu,prev) / dt (0 at the first sample): the module docstring.

    Returns:
        gyro [rad/s] and accel [m/s^2], IMU axes, and v_imu [m/s], world (3,) each.
    """
    R = R_torso @ R_ti
    v = v_torso + np.cross(w, R_torso @ offset)
    a = np.zeros(3) if first else (v - v_prev) / dt
    return w @ R, (a - GRAVITY) @ R, v  # x^T R = (R^T x)^T


def warm_up_imu() -> None:
    """Compile (or load from numba's cache) the IMU kernel, for a rotation in C order and
    in Fortran order (Eigen's, as dartpy returns it)."""
    for R in (np.eye(3), np.asfortranarray(np.eye(3))):
        imu_sample(R, np.zeros(3), np.zeros(3), np.eye(3), np.zeros(3), np.zeros(3), True, 1e-3)


class Imu:
    """The torso IMU: gyro and accelerometer from the torso's motion (module docstring).

    Args:
        placement: the IMU frame in the torso frame (4, 4).
        dt: the tick over which the accelerometer averages [s].
    """

    def __init__(self, placement: np.ndarray, dt: float):
        placement = np.asarray(placement, dtype=float)
        self.offset = placement[:3, 3].copy()  # r_imu in the torso frame [m]
        self.R_ti = placement[:3, :3].copy()  # IMU axes in the torso frame
        self.dt = dt
        self.v_prev: np.ndarray | None = None  # v_imu at the last sample (world) [m/s]
        self._zero = np.zeros(3)  # v_prev before the first sample (unused: a = 0 then)
        self.accel = -GRAVITY_VECTOR.copy()  # [m/s^2], IMU axes
        self.gyro = np.zeros(3)  # [rad/s], IMU axes
        self.accel.setflags(write=False)
        self.gyro.setflags(write=False)
        warm_up_imu()

    @classmethod
    def from_model(cls, model: Hoap2Model, dt: float, link: str = "torso") -> Imu:
        """The IMU at the model's ``imu`` frame, mounted on ``link``."""
        return cls(frame_offset(model, "imu", link), dt)

    def update(self, R_torso: np.ndarray, w: np.ndarray, v_torso: np.ndarray) -> None:
        """Sample at the end of a tick (:func:`imu_sample`).

        Args:
            R_torso: the torso's rotation, torso to world (3, 3).
            w: its angular velocity, world axes (3,) [rad/s].
            v_torso: the velocity of its origin, world axes (3,) [m/s].
        """
        first = self.v_prev is None
        v_prev = self.v_prev if self.v_prev is not None else self._zero
        self.gyro, self.accel, self.v_prev = imu_sample(
            np.asarray(R_torso, dtype=float), np.asarray(w, dtype=float),
            np.asarray(v_torso, dtype=float), self.R_ti, self.offset, v_prev, first, self.dt)
        # new arrays every tick, read-only: a SensorFrame takes them without a copy
        self.gyro.setflags(write=False)
        self.accel.setflags(write=False)
