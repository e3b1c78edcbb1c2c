"""Simulated sensors: the eight sole force sensors and the torso IMU.

Sole sensors. Per foot, the ground's push on the sole is reduced to its
normal force F and centre of pressure p (foot frame, on the sole plane), and
F is split over the four corner sensors with bilinear weights, u along x
(rear -> front) and v along y (right -> left) of the sole rectangle:

.. math::

    f_{fl} = F u v, \\; f_{fr} = F u (1 - v), \\; f_{rl} = F (1 - u) v, \\; f_{rr} = F (1-u)(1-v)

Bilinear weights reproduce any affine function of the corners, so the ZMP a
controller computes from the eight forces and the corner positions,
sum_k f_k r_k / sum_k f_k, equals the contact centre of pressure exactly
(on the sole plane). The corner offsets in the foot frame come from the
pinocchio model's l_fsr_* / r_fsr_* frames.

F and p come from the ground wrench on each foot. Two ways, which agree to
1 mN (tests/hal/test_dart_sensors.py; DART's contact points sit up to 0.5 mm
inside the sole, where friction adds a tiny moment):

- :meth:`SoleSensors.from_contacts`: DART fills each contact's ``force`` after
  a step (verified: they sum to m g in quiet stance); F = sum_j f_j . n and
  p = sum_j (f_j . n) x_j / F over the foot's contact points. This walks the
  Python contact list, ~10 us per contact point.
- :meth:`SoleSensors.update` (used every tick): the leg's joint-space
  constraint forces tau_c (``Skeleton.getConstraintForces``, the contact
  impulses / dt) are J_leg^T w for the foot wrench w = (n_o, f) at the sole
  centre o, so w = J_leg^{-T} tau_c with the 6 x 6 Jacobian of the leg's six
  joints; then in the foot frame F = f_z and p = o + (-n_y / F, n_x / F).
  ~15 us per tick for both feet. It assumes the only constraints on a leg are
  its sole contacts: while a leg joint sits on its position limit the limit's
  torque would be read as sole load (not the case in stance).

The backend feeds :meth:`SoleSensors.update` the mean of tau_c over the
tick's five physics steps (with the Jacobian at the tick's end): the servo
targets step once per millisecond, so the contact forces ring within a tick
(+-2 N at the substeps while swaying) and a single substep is a noisy sample;
the mean obeys Newton, sum F = m (g + a_CoM,z), tick by tick.

IMU. Gyro: the torso's angular velocity in the IMU frame. Accelerometer: the
specific force of the IMU point, a - g, in the IMU frame, with a the mean
acceleration over the last tick, (v(t) - v(t - dt)) / dt, which includes
contact impulses that DART's per-step accelerations leave out. At rest it
reads +9.81 m/s^2 along the IMU's z.
"""

from __future__ import annotations

import math

import dartpy as dart
import numpy as np

from hoapstack.constants import GRAVITY_VECTOR
from hoapstack.hal.types import SOLE_FORCE_ORDER
from hoapstack.model import FEET, Hoap2Model

# Frame.getTransform(WORLD) returns the same matrix as getWorldTransform() at less than
# half the binding cost (~1.5 us against ~4 us: the no-argument call converts defaults)
WORLD = dart.dynamics.Frame.World()
try:  # the gufunc behind np.linalg.solve (private: fall back to the public call without it)
    from numpy.linalg._umath_linalg import solve as _GUFUNC_SOLVE
except ImportError:  # pragma: no cover
    _GUFUNC_SOLVE = None
LEG_JOINTS = ("hip_yaw", "hip_pitch", "hip_roll", "knee", "ankle_pitch", "ankle_roll")


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a x b for 3-vectors (np.cross costs ~20 us of argument handling; Python floats
    compute the same IEEE products as numpy scalars, at a third of the cost)."""
    a0, a1, a2 = a.tolist()
    b0, b1, b2 = b.tolist()
    return np.array([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0])


def _solve(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """np.linalg.solve for stacked float64 systems, without most of its ~5 us wrapper.

    Calls the LAPACK gufunc that np.linalg.solve itself calls (same result, bit for
    bit); a non-finite result (a singular leg Jacobian) is redone by np.linalg.solve,
    which raises LinAlgError as before.
    """
    if _GUFUNC_SOLVE is not None:
        with np.errstate(invalid="ignore"):  # a singular system: NaN here, raised below
            x = _GUFUNC_SOLVE(a, b, signature="dd->d")
        flat = x.reshape(-1)  # x . x is finite iff all of x is (short of overflow: redone)
        if math.isfinite(flat.dot(flat)):
            return x
    return np.linalg.solve(a, b)


def _as_slice(index: np.ndarray):
    """A run of consecutive indices as a slice (a view instead of a gather), else the array."""
    index = np.asarray(index)
    if len(index) and np.array_equal(index, np.arange(index[0], index[0] + len(index))):
        return slice(int(index[0]), int(index[0]) + len(index))
    return index


def frame_offset(model: Hoap2Model, frame: str, parent: str) -> np.ndarray:
    """Placement (4x4) of a model frame in a parent link's frame (constant: a fixed joint)."""
    q = np.zeros(len(model.joint_names))
    rel = model.frame_placement(parent, q).inverse() * model.frame_placement(frame, q)
    return rel.homogeneous.copy()


class SoleSensors:
    """Eight corner force sensors emulated from the simulated ground reaction.

    Args:
        model: the nominal model (corner and sole-centre offsets in the foot frames).
        robot: the DART skeleton.
        feet: the DART foot bodies, left then right.
    """

    def __init__(self, model: Hoap2Model, robot, feet):
        self.robot = robot
        self.feet = tuple(feet)
        self.foot_names = tuple(f.getName() for f in self.feet)
        corners, centres, dofs, cols = [], [], [], []
        for foot, name, body in zip(FEET, self.foot_names, self.feet, strict=True):
            tags = [s for s in SOLE_FORCE_ORDER if s.startswith(foot + "_")]
            corners.append(np.array([frame_offset(model, t, name)[:3, 3] for t in tags]))
            centres.append(frame_offset(model, f"{foot}_sole", name)[:3, 3])
            leg = [robot.getDof(f"{foot}_{j}").getIndexInSkeleton() for j in LEG_JOINTS]
            dependent = [body.getDependentGenCoordIndex(i)
                         for i in range(body.getNumDependentGenCoords())]
            dofs.append(np.array(leg))
            cols.append(np.array([dependent.index(d) for d in leg]))
        self.corners = np.array(corners)  # (2, 4, 3) in each foot frame: fl, fr, rl, rr
        self.centres = np.array(centres)  # (2, 3) sole centres in the foot frames
        self.leg_dofs, self.leg_cols = dofs, cols
        self._leg_dofs = _as_slice(np.concatenate(dofs))  # both legs' DOFs, left then right
        self._leg_cols = [_as_slice(c) for c in cols]  # Jacobian columns (slices: no copy)
        self._JT = np.zeros((2, 6, 6))
        self.centres_list = self.centres.tolist()
        c = self.corners[0].tolist()
        self.x_rear, self.x_front = c[2][0], c[0][0]
        self.y_right, self.y_left = c[1][1], c[0][1]
        self.forces = np.zeros(8)
        self.in_contact = [False, False]

    def update(self, tau_c: np.ndarray | None = None) -> np.ndarray:
        """Sensor forces [N] (8,) from the legs' constraint forces (a new read-only array).

        Args:
            tau_c: joint-space constraint forces (n_dofs,), e.g. the mean over a tick's
                physics steps; those of the last physics step when None.
        """
        if tau_c is None:
            tau_c = self.robot.getConstraintForces()
        JT = self._JT  # (2, 6, 6), rows of [w; v]; filled in place, solve copies it
        for k, foot in enumerate(self.feet):
            JT[k] = foot.getWorldJacobian(self.centres[k])[:, self._leg_cols[k]].T
        tau = tau_c[self._leg_dofs].reshape(2, 6, 1)
        wrenches = _solve(JT, tau)[:, :, 0]  # (n_o, f) per foot, world, at o
        out = np.zeros(8)
        for k, foot in enumerate(self.feet):
            R = foot.getTransform(WORLD).rotation()
            # two matrix-vector products, not one matrix product: BLAS sums the latter in
            # another order (last-bit differences in the sensor values)
            wrench = wrenches[k]
            n0, n1, _ = (R.T @ wrench[:3]).tolist()
            F = (R.T @ wrench[3:]).tolist()[2]
            if F <= 1e-9:
                self.in_contact[k] = False
                continue
            self.in_contact[k] = True
            x, y, _ = self.centres_list[k]
            out[4 * k:4 * k + 4] = self._split_xy(F, x + -n1 / F, y + n0 / F)
        out.setflags(write=False)
        self.forces = out
        return out

    def from_contacts(self, contacts, shape_body: dict[int, str]) -> np.ndarray:
        """Sensor forces [N] (8,) from the contact list of the last physics step (reference).

        Args:
            contacts: DART contacts of the last step.
            shape_body: id(shape node) -> body name (keep the wrappers alive, see
                ``dart_world.body_names``).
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
                out[4 * k:4 * k + 4] = self._split(F, p)
        return out

    def _split(self, F: float, p: np.ndarray) -> np.ndarray:
        """Bilinear corner weights of the CoP p (foot frame), clipped to the sole."""
        return np.array(self._split_xy(F, p[0], p[1]))

    def _split_xy(self, F: float, px: float, py: float) -> tuple[float, float, float, float]:
        """:meth:`_split` on the CoP's two sole-plane coordinates (floats: no array calls)."""
        u = min(max((px - self.x_rear) / (self.x_front - self.x_rear), 0.0), 1.0)
        v = min(max((py - self.y_right) / (self.y_left - self.y_right), 0.0), 1.0)
        return F * (u * v), F * (u * (1 - v)), F * ((1 - u) * v), F * ((1 - u) * (1 - v))

    def corner_positions(self) -> np.ndarray:
        """World positions (8, 3) of the sensor corners, :data:`SOLE_FORCE_ORDER`."""
        out = []
        for foot, corners in zip(self.feet, self.corners, strict=True):
            T = foot.getTransform(WORLD)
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
        self.accel = -GRAVITY_VECTOR.copy()
        self.gyro = np.zeros(3)
        self.accel.setflags(write=False)
        self.gyro.setflags(write=False)

    def update(self, R_torso: np.ndarray, w: np.ndarray, v_torso: np.ndarray) -> None:
        """Sample at the end of a tick from the torso's rotation, angular velocity and origin
        velocity (world): v_imu = v + w x (R r_imu)."""
        R = R_torso @ self.R_ti
        r = R_torso @ self.offset
        v = v_torso + _cross(w, r)
        a = np.zeros(3) if self.v_prev is None else (v - self.v_prev) / self.dt
        self.v_prev = v
        self.gyro = R.T @ w
        self.accel = R.T @ (a - GRAVITY_VECTOR)
        # new arrays every tick, read-only: a SensorFrame takes them without a copy
        self.gyro.setflags(write=False)
        self.accel.setflags(write=False)
