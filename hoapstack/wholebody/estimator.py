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
        self.R_wb = np.eye(3)
        self.p_wb = np.zeros(3)
        self.com = np.zeros(3)
        self.com_velocity = np.zeros(3)

    def start(self, q: np.ndarray) -> None:
        """Fix the world frame from the first posture (feet flat, soles' midpoint at x = y = 0)."""
        self.kin.update(q, fist=False)
        R_wb, p_wb = flat_feet_base(self.kin)
        self.left_sole_world[:] = R_wb @ self.kin.sole_pos[self.kin.LEFT] + p_wb

    def update(self, q: np.ndarray, dq: np.ndarray) -> None:
        """Estimate torso placement, CoM [m] and CoM velocity [m/s] in the world."""
        self.kin.update(q, fist=False)
        self.update_from(self.kin, dq)

    def update_from(self, k: Kinematics, dq: np.ndarray) -> None:
        """As :meth:`update`, from kinematics already computed at the measured q."""
        L = k.LEFT
        R_wb = self.R_wb
        R_wb[:] = k.sole_rot[L].T
        pl = k.sole_pos[L]
        rel = k.com - pl
        self.p_wb[:] = self.left_sole_world - R_wb @ pl
        self.com[:] = R_wb @ rel + self.left_sole_world
        vel = k.J_all @ dq  # CoM, fist, left sole [v; w], right sole [v; w] (torso axes)
        w = vel[9:12]
        v_b = vel[0:3] - vel[6:9]
        v_b[0] += rel[1] * w[2] - rel[2] * w[1]  # + rel x w (np.cross costs ~15 us)
        v_b[1] += rel[2] * w[0] - rel[0] * w[2]
        v_b[2] += rel[0] * w[1] - rel[1] * w[0]
        self.com_velocity[:] = R_wb @ v_b
