"""Torso-fixed kinematics for the 1 kHz path: one pinocchio pass per posture.

The torso (the URDF root) is the base: pinocchio's free-flyer is kept at the
identity and its six columns are dropped, so every quantity is in the torso
frame and every Jacobian maps the 21 joint velocities (torso fixed) to
velocities in torso axes. :meth:`Kinematics.update` runs forward kinematics
and the joint Jacobians once; the CoM, the soles, the fist and their
Jacobians are then read from pinocchio's buffers without recomputation.

:meth:`Kinematics.update` reads the three frames' Jacobians out of the joint
Jacobians in one compiled call (:func:`stack_frames`); :meth:`Kinematics.update_pin`
asks pinocchio for each (``getFrameJacobian``), the reference it is tested against.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
from numba import njit

from hoapstack.model import BASE_NQ, BASE_NV, Hoap2Model

_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


@njit(cache=True)
def frame_jacobian(J_world: np.ndarray, p: np.ndarray, support: np.ndarray,
                   out: np.ndarray) -> None:
    """A frame's Jacobian [v; w] in world-aligned axes at its origin p, into ``out`` (6, n).

    From the joint Jacobians J_world (6, n) (spatial velocities at the world origin,
    ``data.J``): the velocity at p of a body turning at w is v_O + w x p, so per column
    j of the frame's supporting joints (``support``, (n,) bool)

    .. math::

        J_{v,j}(p) = J_{v,j} + J_{\\omega,j} \\times p,\\qquad J_{\\omega,j}(p) = J_{\\omega,j}

    and 0 in the other columns (pinocchio's ``getFrameJacobian``, LOCAL_WORLD_ALIGNED).
    """
    for j in range(out.shape[1]):
        if not support[j]:
            out[:, j] = 0.0
            continue
        v, w = J_world[0:3, j], J_world[3:6, j]
        out[0:3, j] = v + np.cross(w, p)
        out[3:6, j] = w


@njit(cache=True)
def stack_frames(J_world: np.ndarray, J_com: np.ndarray, com: np.ndarray, H_l: np.ndarray,
                 H_r: np.ndarray, H_f: np.ndarray, supports: np.ndarray, J_all: np.ndarray,
                 x_all: np.ndarray, H_sole: np.ndarray) -> None:
    """J_all, x_all and H_sole of :class:`Kinematics` from pinocchio's buffers (torso base,
    the free-flyer's columns dropped): rows 0:3 the CoM, 3:6 the fist (linear), 6:12 the
    left sole and 12:18 the right sole [v; w]; ``supports`` (3, n): the left sole's, the
    right sole's and the fist's supporting joints."""
    n = J_all.shape[1]
    base = J_world.shape[1] - n
    J_all[0:3] = J_com[:, base:]
    x_all[0:3] = com
    J_joints = J_world[:, base:]
    frame_jacobian(J_joints, H_l[:3, 3], supports[0], J_all[6:12])
    frame_jacobian(J_joints, H_r[:3, 3], supports[1], J_all[12:18])
    fist = np.empty((6, n))
    frame_jacobian(J_joints, H_f[:3, 3], supports[2], fist)
    J_all[3:6] = fist[0:3]
    x_all[3:6] = H_f[:3, 3]
    H_sole[0] = H_l
    H_sole[1] = H_r
    x_all[6:9] = H_l[:3, 3]
    x_all[12:15] = H_r[:3, 3]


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
        # pinocchio's buffers, filled in place by jacobianCenterOfMass (views, read each tick)
        self._J_world, self._J_com = self.data.J, self.data.Jcom
        self._supports = np.array([self._support(f) for f in (*self._soles, self._fist)])
        stack_frames(self._J_world, self._J_com, np.zeros(3), np.eye(4), np.eye(4), np.eye(4),
                     self._supports, self.J_all, self.x_all, self.H_sole)  # compile or load

    def _support(self, frame: int) -> np.ndarray:
        """Which of the 21 joints move the frame (its parent joint's support), (21,) bool."""
        joint = self.pm.frames[frame].parentJoint
        support = np.zeros(self.pm.nv - BASE_NV, dtype=bool)
        for j in self.pm.supports[joint]:
            col = self.pm.joints[j].idx_v - BASE_NV  # < 0: the universe and the free-flyer
            if col >= 0:
                support[col] = True
        return support

    def update(self, q: np.ndarray) -> None:
        """Forward kinematics and Jacobians at joint angles q [rad], (21,).

        One pinocchio pass (``jacobianCenterOfMass``, as in :meth:`update_pin`), the three
        frames' placements (the fist's too), then their Jacobians from the joint Jacobians
        in one compiled call (:func:`stack_frames`).
        """
        J_world, J_com, com, H_l, H_r, H_f, supports = self.pin_pass(q)
        stack_frames(J_world, J_com, com, H_l, H_r, H_f, supports, self.J_all, self.x_all,
                     self.H_sole)

    def pin_pass(self, q: np.ndarray) -> tuple:
        """pinocchio's part of :meth:`update` at q [rad], (21,): the pass, and what
        :func:`stack_frames` takes before its outputs (the joint and CoM Jacobians, the CoM,
        the left sole's, the right sole's and the fist's placements, the supports)."""
        pm, d = self.pm, self.data
        self._q[BASE_NQ:] = q
        pin.jacobianCenterOfMass(pm, d, self._q, False)
        lf, rf = self._soles
        return (self._J_world, self._J_com, d.com[0],
                pin.updateFramePlacement(pm, d, lf).homogeneous,
                pin.updateFramePlacement(pm, d, rf).homogeneous,
                pin.updateFramePlacement(pm, d, self._fist).homogeneous, self._supports)

    def update_pin(self, q: np.ndarray, fist: bool = True) -> None:
        """:meth:`update` asking pinocchio for each frame's Jacobian (the reference).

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
