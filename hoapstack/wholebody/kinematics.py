"""Torso-fixed kinematics for the 1 kHz path: one pinocchio pass per posture.

The torso (the URDF root) is the base: pinocchio's free-flyer is kept at the
identity and its six columns are dropped, so every quantity is in the torso
frame and every Jacobian maps the 21 joint velocities (torso fixed) to
velocities in torso axes. :meth:`Kinematics.update` runs forward kinematics
and the joint Jacobians once; the CoM, the soles, the fist and their
Jacobians are then read from pinocchio's buffers without recomputation.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from hoapstack.model import BASE_NQ, BASE_NV, Hoap2Model

_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


class Kinematics:
    """CoM, soles and right fist with their Jacobians at one posture, torso frame.

    Args:
        model: the nominal robot model.

    Attributes (valid after :meth:`update`):
        com: CoM [m], (3,).
        J_com: CoM Jacobian, (3, 21).
        sole_pos: positions of the left and right sole frames [m], (2, 3).
        sole_rot: their rotations, (2, 3, 3).
        H_sole: their homogeneous placements (2, 4, 4); sole_rot is a view.
        J_sole: their Jacobians [v; w], (2, 6, 21).
        fist: right fist position [m], (3,); J_fist its linear Jacobian (3, 21).
        J_all: all of the Jacobians stacked (18, 21); the others are views into it.
        x_all: the quantities whose velocities J_all gives, stacked alike (18,): CoM, fist,
            [p; 0] of each sole (a rotation is measured from this posture, so it is 0 here);
            com, fist and sole_pos are views into it.
    """

    LEFT, RIGHT = 0, 1

    def __init__(self, model: Hoap2Model):
        self.model = model
        self.pm = model.pin_model
        self.data = self.pm.createData()
        self._q = np.zeros(self.pm.nq)
        self._q[6] = 1.0  # identity quaternion (x, y, z, w)
        self._soles = (model.frame_id("l_sole"), model.frame_id("r_sole"))
        self._fist = model.frame_id("r_fist")
        n = self.pm.nv - BASE_NV
        # one stacked Jacobian, so that a single product gives every velocity:
        # rows 0:3 CoM, 3:6 fist (linear), 6:12 left sole [v; w], 12:18 right sole [v; w]
        self.J_all = np.zeros((18, n))
        self.J_com = self.J_all[0:3]
        self.J_fist = self.J_all[3:6]
        self.J_sole = self.J_all[6:18].reshape(2, 6, n)  # a view
        # the positions in the rows of J_all, so that a first-order shift of all of them is
        # one product: x(q) = x_all + J_all (q - q_kin) (see ComIk.prepare)
        self.x_all = np.zeros(18)
        self.com = self.x_all[0:3]
        self.fist = self.x_all[3:6]
        self.sole_pos = self.x_all[6:18].reshape(2, 6)[:, :3]  # a view
        # the soles' homogeneous placements, one assignment per sole; sole_rot is a view
        self.H_sole = np.zeros((2, 4, 4))
        self.sole_rot = self.H_sole[:, :3, :3]

    def update(self, q: np.ndarray, fist: bool = True) -> None:
        """Forward kinematics and Jacobians at joint angles q [rad], (21,).

        One pinocchio pass: ``jacobianCenterOfMass(model, data, q, False)`` runs the
        forward kinematics and, on the way, fills every joint's Jacobian in the world
        frame (``data.J``, as ``computeJointJacobians`` would, bit for bit), the CoM
        (``data.com[0]``) and its Jacobian. Then per frame only that frame's placement
        (``updateFramePlacement``; the model has 71 frames, three are used) and
        ``getFrameJacobian``, which reads ``data.J`` without recomputing it.
        """
        pm, d = self.pm, self.data
        self._q[BASE_NQ:] = q
        self.J_com[:] = pin.jacobianCenterOfMass(pm, d, self._q, False)[:, BASE_NV:]
        self.com[:] = d.com[0]
        lf, rf = self._soles
        H, J_sole = self.H_sole, self.J_sole
        H[0] = pin.updateFramePlacement(pm, d, lf).homogeneous
        H[1] = pin.updateFramePlacement(pm, d, rf).homogeneous
        self.sole_pos[:] = H[:, :3, 3]
        J_sole[0] = pin.getFrameJacobian(pm, d, lf, _LWA)[:, BASE_NV:]
        J_sole[1] = pin.getFrameJacobian(pm, d, rf, _LWA)[:, BASE_NV:]
        if fist:
            fid = self._fist
            self.fist[:] = pin.updateFramePlacement(pm, d, fid).translation
            self.J_fist[:] = pin.getFrameJacobian(pm, d, fid, _LWA)[:3, BASE_NV:]
