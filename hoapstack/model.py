"""The HOAP-2 model: the URDF through pinocchio.

One :class:`Hoap2Model` answers every kinematic question the rest of hoapstack
asks: joint names in the canonical order (the URDF's, as pinocchio orders it),
limits, mass, CoM and CoM Jacobian, sole and fist frames and their Jacobians,
and the double-support polygon.

Configurations are 21 joint angles ``q`` [rad] in canonical order plus an
optional base placement (the torso in the world, a ``pin.SE3``). With no base
the torso is the world: the paper's fixed-base view on the waist, used by the
whole-body controller. Internally the model has a free-flyer root so that the
torso's own mass counts (a fixed-base pinocchio model would drop it).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pinocchio as pin

from hoapstack.exceptions import ModelError, UnknownName
from hoapstack.geometry import convex_hull
from hoapstack.model_errors import describe, perturbed_urdf, resolve
from hoapstack.paths import default_urdf

N_JOINTS = 21
BASE_NQ, BASE_NV = 7, 6  # free-flyer: xyz + quaternion, twist
SOLE_SENSORS = ("fl", "fr", "rl", "rr")
FEET = ("l", "r")
_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


class Hoap2Model:
    """Kinematics and mass properties of the HOAP-2 from its URDF.

    Args:
        urdf: path to the URDF; the robot's default when None.
        error: a model error (:mod:`hoapstack.model_errors`: a preset name or link
            perturbations): this model's masses differ from the URDF's by it, as a
            controller's model of a robot would (``urdf_path`` still names the file).

    Raises:
        ModelError: the file is missing, does not parse, or lacks the driven
            joints and frames hoapstack needs; a perturbation of a link it lacks.
    """

    def __init__(self, urdf: str | Path | None = None, error=None):
        self.urdf_path = Path(urdf) if urdf is not None else default_urdf()
        if not self.urdf_path.is_file():
            raise ModelError(f"URDF not found: {self.urdf_path}")
        self.error = resolve(error)
        self.error_name = describe(error)
        self.pin_model = self._build()
        self.data = self.pin_model.createData()
        names = tuple(self.pin_model.names[2:])  # [0] universe, [1] the free-flyer root
        if len(names) != N_JOINTS or self.pin_model.nq != BASE_NQ + N_JOINTS:
            raise ModelError(f"expected {N_JOINTS} revolute joints, URDF has {len(names)}")
        self.joint_names: tuple[str, ...] = names
        self._joint_index = {n: i for i, n in enumerate(names)}
        m = self.pin_model
        self.lower = _frozen(m.lowerPositionLimit[BASE_NQ:])
        self.upper = _frozen(m.upperPositionLimit[BASE_NQ:])
        self.velocity_limit = _frozen(m.velocityLimit[BASE_NV:])
        self.effort_limit = _frozen(m.effortLimit[BASE_NV:])
        self.total_mass = float(pin.computeTotalMass(m))
        self.frame_names = tuple(f.name for f in m.frames)
        for frame in self.sensor_frames() + ("l_sole", "r_sole", "r_fist", "imu"):
            self.frame_id(frame)  # raises if the URDF lacks it

    def _build(self) -> pin.Model:
        """The pinocchio model, free-flyer root, of the (perturbed) URDF."""
        root = pin.JointModelFreeFlyer()
        try:
            if not self.error:
                return pin.buildModelFromUrdf(str(self.urdf_path.resolve()), root)
            return pin.buildModelFromXML(perturbed_urdf(self.urdf_path, self.error), root)
        except (RuntimeError, ValueError) as err:
            raise ModelError(f"URDF does not parse: {self.urdf_path}: {err}") from err

    # -- names ---------------------------------------------------------------
    def joint_index(self, name: str) -> int:
        """Canonical index of a joint."""
        try:
            return self._joint_index[name]
        except KeyError as err:
            raise UnknownName("joint", name, self.joint_names) from err

    def frame_id(self, name: str) -> int:
        """Pinocchio frame id of a named frame (link or sensor)."""
        if not self.pin_model.existFrame(name):
            raise UnknownName("frame", name, self.frame_names)
        return self.pin_model.getFrameId(name)

    @staticmethod
    def sensor_frames() -> tuple[str, ...]:
        """The eight sole force sensors, left foot first: l_fsr_fl ... r_fsr_rr."""
        return tuple(f"{foot}_fsr_{tag}" for foot in FEET for tag in SOLE_SENSORS)

    # -- configurations ------------------------------------------------------
    def full_configuration(self, q: np.ndarray, base: pin.SE3 | None = None) -> np.ndarray:
        """Pinocchio configuration (28,) from joint angles (21,) and a base placement."""
        q = np.asarray(q, dtype=float)
        if q.shape != (N_JOINTS,):
            raise ValueError(f"q must have shape ({N_JOINTS},), got {q.shape}")
        base = pin.SE3.Identity() if base is None else base
        return np.concatenate([pin.SE3ToXYZQUAT(base), q])

    def _forward(self, q: np.ndarray, base: pin.SE3 | None) -> None:
        pin.framesForwardKinematics(self.pin_model, self.data, self.full_configuration(q, base))

    # -- mass ----------------------------------------------------------------
    def com(self, q: np.ndarray, base: pin.SE3 | None = None) -> np.ndarray:
        """Whole-body centre of mass [m], in the world (or the torso frame with no base)."""
        return pin.centerOfMass(self.pin_model, self.data, self.full_configuration(q, base)).copy()

    def com_jacobian(self, q: np.ndarray) -> np.ndarray:
        """CoM Jacobian J_C, shape (3, 21), torso fixed: r_C' = J_C q'."""
        J = pin.jacobianCenterOfMass(self.pin_model, self.data, self.full_configuration(q))
        return J[:, BASE_NV:].copy()

    # -- frames --------------------------------------------------------------
    def frame_placement(self, name: str, q: np.ndarray, base: pin.SE3 | None = None) -> pin.SE3:
        """Placement of a frame in the world (or the torso frame with no base)."""
        fid = self.frame_id(name)
        self._forward(q, base)
        return pin.SE3(self.data.oMf[fid])

    def frame_position(self, name: str, q: np.ndarray, base: pin.SE3 | None = None) -> np.ndarray:
        """Position [m] of a frame's origin."""
        return self.frame_placement(name, q, base).translation.copy()

    def frame_jacobian(self, name: str, q: np.ndarray) -> np.ndarray:
        """Jacobian (6, 21) of a frame, torso fixed: [v; w] = J q', axes of the torso frame."""
        fid = self.frame_id(name)
        qf = self.full_configuration(q)
        pin.computeJointJacobians(self.pin_model, self.data, qf)
        pin.updateFramePlacements(self.pin_model, self.data)
        J = pin.getFrameJacobian(self.pin_model, self.data, fid, _LWA)
        return J[:, BASE_NV:].copy()

    # -- support -------------------------------------------------------------
    def sole_corners(self, q: np.ndarray, base: pin.SE3 | None = None) -> np.ndarray:
        """The eight sole sensor points (= sole corners) [m], shape (8, 3)."""
        self._forward(q, base)
        return np.array([self.data.oMf[self.frame_id(f)].translation for f in self.sensor_frames()])

    def support_polygon(self, q: np.ndarray, base: pin.SE3 | None = None) -> np.ndarray:
        """Double-support polygon: convex hull (CCW) of the sole corners in x-y [m], (k, 2)."""
        return convex_hull(self.sole_corners(q, base)[:, :2])

    def standing_base(self, q: np.ndarray) -> pin.SE3:
        """Torso placement: left sole flat on z = 0, the soles' midpoint at x = y = 0.

        For a left-right symmetric posture both soles are then flat on the ground.
        """
        self._forward(q, None)
        T_bl = self.data.oMf[self.frame_id("l_sole")]  # left sole in the torso frame
        T_wb = T_bl.inverse()  # world = the left sole's frame, flat at the origin
        mid = 0.5 * (self.frame_position("l_sole", q, T_wb)
                     + self.frame_position("r_sole", q, T_wb))
        T_wb.translation = T_wb.translation - np.array([mid[0], mid[1], 0.0])
        return T_wb

    def within_limits(self, q: np.ndarray) -> np.ndarray:
        """Mask of joints inside their position limits."""
        return (q >= self.lower) & (q <= self.upper)


def _frozen(a: np.ndarray) -> np.ndarray:
    out = np.array(a, dtype=float)
    out.setflags(write=False)
    return out
