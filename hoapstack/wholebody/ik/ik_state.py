"""The small records of the CoM IK (:mod:`.com_ik`): weights, joint bounds, held feet,
target positions and counters."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from hoapstack.model import Hoap2Model

RIGHT_ARM = ("r_shoulder_pitch", "r_shoulder_roll", "r_shoulder_yaw", "r_elbow")


@dataclass(frozen=True, slots=True)
class IkWeights:
    """Joint costs (large = moves less) of the two tasks."""

    com_right_arm: float = 100.0
    arm_waist: float = 3.0
    other: float = 1.0


@dataclass(frozen=True, slots=True)
class InverseWeights:
    """The diagonals of W^-1 of the two tasks, (21,) each; 0 locks a joint."""

    com: np.ndarray  # CoM/feet task
    arm: np.ndarray  # fist task (in the null space)

    @classmethod
    def from_costs(cls, model: Hoap2Model, costs: IkWeights) -> InverseWeights:
        """W^-1 from the joint costs (see the module docstring)."""
        n = len(model.joint_names)
        com = np.full(n, 1.0 / costs.other)
        com[[model.joint_index(j) for j in RIGHT_ARM]] = 1.0 / costs.com_right_arm
        arm = np.full(n, 1.0 / costs.other)
        arm[model.joint_index("waist")] = 1.0 / costs.arm_waist
        return cls(com, arm)

    def locking(self, joints: np.ndarray) -> InverseWeights:
        """These weights with the joints of the mask ``joints`` (21,) locked in both tasks."""
        com, arm = self.com.copy(), self.arm.copy()
        com[joints] = 0.0
        arm[joints] = 0.0
        return InverseWeights(com, arm)


@dataclass(frozen=True, slots=True)
class JointBounds:
    """Where a joint locks ([lo, hi]: the limits less the margin) and how fast it may move."""

    lo: np.ndarray     # [rad], (21,)
    hi: np.ndarray     # [rad], (21,)
    mid: np.ndarray    # centre (lo + hi) / 2 [rad], (21,)
    half: np.ndarray   # half width (hi - lo) / 2 [rad], (21,)
    v_max: np.ndarray  # [rad/s], (21,)

    @classmethod
    def from_limits(cls, lo: np.ndarray, hi: np.ndarray, v_max: np.ndarray) -> JointBounds:
        """Bounds [lo, hi] [rad] and speed limits [rad/s], (21,) each."""
        return cls(lo, hi, 0.5 * (lo + hi), 0.5 * (hi - lo), np.asarray(v_max, dtype=float))


@dataclass(slots=True)
class HeldFeet:
    """The feet's placement to hold (torso frame), taken by :meth:`ComIk.hold_feet`."""

    rel: np.ndarray = field(default_factory=lambda: np.zeros(3))  # p_l - p_r [m], (3,)
    rot: np.ndarray = field(default_factory=lambda: np.tile(np.eye(3), (2, 1, 1)))  # (2, 3, 3)
    rot_T: np.ndarray = field(default_factory=lambda: np.tile(np.eye(3), (2, 1, 1)))  # R^T

    @classmethod
    def at(cls, rel: np.ndarray, rot: np.ndarray) -> HeldFeet:
        """Hold p_l - p_r = rel [m] (3,) and the soles' rotations rot (2, 3, 3) (copied)."""
        rot = np.array(rot, dtype=float)
        return cls(np.array(rel, dtype=float), rot, rot.transpose(0, 2, 1).copy())


@dataclass(slots=True)
class TargetPositions:
    """Positions at the target posture (torso frame), set by :meth:`ComIk.prepare`.

    Made by :meth:`from_stacked`, the fields are views into one stacked buffer ``x``.
    """

    com: np.ndarray = field(default_factory=lambda: np.zeros(3))             # [m], (3,)
    fist: np.ndarray = field(default_factory=lambda: np.zeros(3))            # [m], (3,)
    sole_pos: np.ndarray = field(default_factory=lambda: np.zeros((2, 3)))   # [m], (2, 3)
    # first-order rotation of each sole from the kinematics' posture to the target [rad]
    sole_rot_shift: np.ndarray = field(default_factory=lambda: np.zeros((2, 3)))
    x: np.ndarray = field(default_factory=lambda: np.zeros(18))  # stacked as J_all's rows

    @classmethod
    def from_stacked(cls, x: np.ndarray) -> TargetPositions:
        """From the quantities stacked as the rows of ``Kinematics.J_all``, (18,): CoM, fist,
        [p; rotation] of the left and of the right sole; the fields are views into x."""
        soles = x[6:18].reshape(2, 6)
        return cls(com=x[0:3], fist=x[3:6], sole_pos=soles[:, :3], sole_rot_shift=soles[:, 3:],
                   x=x)


@dataclass(slots=True)
class IkCounters:
    """What the limit handling did since the start."""

    limit_counts: np.ndarray  # per joint: ticks it was locked at a limit, (21,)
    speed_scalings: int = 0   # ticks on which the arm part was scaled to the speed limits
