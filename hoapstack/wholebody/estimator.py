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
from numba import njit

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


@njit(cache=True)
def flat_feet_com(R_bl: np.ndarray, p_l: np.ndarray, c_b: np.ndarray, J_all: np.ndarray,
                  dq: np.ndarray, p_wl: np.ndarray
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """R_wb, p_wb, the CoM c and its velocity c' in the world
    (:meth:`FlatFeetEstimator.update_from`).

    Compiled (numba): the 3-vector algebra of one tick in one call instead of one
    interpreter dispatch per product; ``tests/wholebody`` checks it against numpy.
    """
    R_wb = np.ascontiguousarray(R_bl.T)
    v = J_all[0:12] @ dq                    # CoM, fist, left sole [v; w] (rows of J_all)
    v_C, v_l, w_l = v[0:3], v[6:9], v[9:12]
    c_rel = c_b - p_l                       # c_b - p_l
    com = R_wb @ c_rel + p_wl
    com_velocity = R_wb @ ((v_C - v_l) + np.cross(c_rel, w_l))
    return R_wb, p_wl - R_wb @ p_l, com, com_velocity


def warm_up() -> None:
    """Compile (or load from numba's cache) :func:`flat_feet_com` before a controller's loop."""
    H, x, dq = np.zeros((2, 4, 4)), np.zeros(18), np.zeros(21)
    for writeable in (True, False):  # start-up passes q' = 0; a sensor frame's q' is read-only
        dq.setflags(write=writeable)
        flat_feet_com(H[0, :3, :3], x[6:9], x[0:3], np.zeros((18, 21)), dq, np.zeros(3))


class FlatFeetEstimator:
    """Torso placement and CoM state in the world from measured q, q'.

    Args:
        model: the nominal model.

    Attributes (after :meth:`update`):
        R_wb: torso rotation in the world, (3, 3).
        p_wb: torso position in the world [m], (3,).
        com: CoM in the world [m], (3,).
        com_velocity: CoM velocity in the world [m/s], (3,).
        left_sole_world: the left sole's (fixed) position in the world [m], (3,).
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
        self.kin.update(q)
        R_wb, p_wb = flat_feet_base(self.kin)
        self.left_sole_world = R_wb @ self.kin.sole_pos[self.kin.LEFT] + p_wb

    def update(self, q: np.ndarray, dq: np.ndarray) -> None:
        """Estimate torso placement, CoM [m] and CoM velocity [m/s] in the world."""
        self.kin.update(q)
        self.update_from(self.kin, dq)

    def update_from(self, k: Kinematics, dq: np.ndarray) -> None:
        """As :meth:`update`, from kinematics already computed at the measured q.

        With R_bl, p_l the left sole's placement and c_b the CoM in the torso frame,
        p_wl the left sole's fixed world position and w_l = J_{l,w} q':

        .. math::

            R_{wb} = R_{bl}^T,\\quad p_{wb} = p_{wl} - R_{wb} p_l,\\quad
            c = R_{wb} (c_b - p_l) + p_{wl},

            \\dot c = R_{wb} [(J_C - J_{l,v}) \\dot q + (c_b - p_l) \\times w_l]
        """
        L = k.LEFT
        self.R_wb, self.p_wb, self.com, self.com_velocity = flat_feet_com(
            k.sole_rot[L], k.sole_pos[L], k.com, k.J_all, dq, self.left_sole_world)
