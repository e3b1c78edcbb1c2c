"""The CoM in the world from joint angles alone, feet assumed flat on the ground.

There is no ground truth on hardware. With both soles flat at z = 0 and not
slipping, the left sole's placement in the world is a constant T_wl (fixed
when the estimator starts: yaw 0, the soles' midpoint at x = y = 0). The
torso's placement follows from kinematics, T_wb = T_wl T_bl(q)^{-1}, and the
CoM in the world is c = T_wb c_b(q). Its velocity, with the foot still, is

.. math::

    \\dot c = R_{wb}\\,[(J_C - J_{l,v})\\,\\dot q + (c_b - p_l^b) \\times (J_{l,\\omega} \\dot q)]

(the torso turns at -w_l relative to a fixed foot, where w_l = J_{l,w} q' is the
foot's angular velocity relative to the torso, torso axes).
"""

from __future__ import annotations

import numpy as np

from hoapstack.model import Hoap2Model
from hoapstack.wholebody.kinematics import Kinematics


def flat_feet_base(kin: Kinematics) -> tuple[np.ndarray, np.ndarray]:
    """Torso rotation R_wb and position p_wb with the left sole flat at z = 0, soles' mid at 0.

    Uses the posture last passed to ``kin.update``.
    """
    L, R = kin.LEFT, kin.RIGHT
    R_wb = kin.sole_rot[L].T                       # R_wl = I
    mid = 0.5 * (kin.sole_pos[L] + kin.sole_pos[R])
    p_wb = -R_wb @ kin.sole_pos[L]                 # left sole at the world origin ...
    shift = R_wb @ mid + p_wb                      # ... then the soles' midpoint to x = y = 0
    p_wb = p_wb - np.array([shift[0], shift[1], 0.0])
    return R_wb, p_wb


class FlatFeetEstimator:
    """Torso placement and CoM state in the world from measured q, q'.

    Args:
        model: the nominal model.
    """

    def __init__(self, model: Hoap2Model):
        self.kin = Kinematics(model)
        self.left_sole_world = np.zeros(3)
        # the estimate as float tuples (the controller's 1 kHz arithmetic); R_wb, p_wb,
        # com and com_velocity give them as arrays
        self.R_wb_rows = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))
        self.p_wb_xyz = self.com_xyz = self.com_velocity_xyz = (0.0, 0.0, 0.0)
        self._left_sole_world = (0.0, 0.0, 0.0)

    @property
    def R_wb(self) -> np.ndarray:
        """Torso rotation in the world, (3, 3) (a new array)."""
        return np.array(self.R_wb_rows)

    @property
    def p_wb(self) -> np.ndarray:
        """Torso position in the world [m], (3,) (a new array)."""
        return np.array(self.p_wb_xyz)

    @property
    def com(self) -> np.ndarray:
        """CoM in the world [m], (3,) (a new array)."""
        return np.array(self.com_xyz)

    @property
    def com_velocity(self) -> np.ndarray:
        """CoM velocity in the world [m/s], (3,) (a new array)."""
        return np.array(self.com_velocity_xyz)

    def start(self, q: np.ndarray) -> None:
        """Fix the world frame from the first posture (feet flat, soles' midpoint at x = y = 0)."""
        self.kin.update(q, fist=False)
        R_wb, p_wb = flat_feet_base(self.kin)
        self.left_sole_world[:] = R_wb @ self.kin.sole_pos[self.kin.LEFT] + p_wb
        self._left_sole_world = tuple(self.left_sole_world.tolist())

    def update(self, q: np.ndarray, dq: np.ndarray) -> None:
        """Estimate torso placement, CoM [m] and CoM velocity [m/s] in the world."""
        self.kin.update(q, fist=False)
        self.update_from(self.kin, dq)

    def update_from(self, k: Kinematics, dq: np.ndarray) -> None:
        """As :meth:`update`, from kinematics already computed at the measured q.

        With R = R_bl (left sole in torso axes, so R_wb = R^T), p_l the sole and c_b
        the CoM in torso coordinates, and v = [J_C; J_l] q' from one product:
        p_wb = p_wl - R^T p_l, c = R^T (c_b - p_l) + p_wl,
        c' = R^T [(v_C - v_l) + (c_b - p_l) x w_l]. The 3-vector algebra runs in
        Python floats (cheaper than one numpy call per 3-vector operation).
        """
        (r00, r01, r02, plx), (r10, r11, r12, ply), (r20, r21, r22, plz), _ = \
            k.H_sole[k.LEFT].tolist()
        self.R_wb_rows = ((r00, r10, r20), (r01, r11, r21), (r02, r12, r22))  # R^T
        cx, cy, cz = k.com.tolist()
        wx, wy, wz = self._left_sole_world
        vel = k.J_all.dot(dq).tolist()  # CoM, fist, left sole [v; w], right sole (torso axes)
        ox, oy, oz = vel[9:12]
        ax, ay, az = cx - plx, cy - ply, cz - plz  # c_b - p_l
        # R^T x = (sum_j R[j][i] x_j)_i
        self.p_wb_xyz = (wx - (r00 * plx + r10 * ply + r20 * plz),
                         wy - (r01 * plx + r11 * ply + r21 * plz),
                         wz - (r02 * plx + r12 * ply + r22 * plz))
        self.com_xyz = (r00 * ax + r10 * ay + r20 * az + wx,
                        r01 * ax + r11 * ay + r21 * az + wy,
                        r02 * ax + r12 * ay + r22 * az + wz)
        bx = vel[0] - vel[6] + (ay * oz - az * oy)
        by = vel[1] - vel[7] + (az * ox - ax * oz)
        bz = vel[2] - vel[8] + (ax * oy - ay * ox)
        self.com_velocity_xyz = (r00 * bx + r10 * by + r20 * bz,
                                 r01 * bx + r11 * by + r21 * bz,
                                 r02 * bx + r12 * by + r22 * bz)
