"""Value types that cross the HAL boundary: sensor frames and joint commands.

Arrays are in the model's canonical joint order (``Hoap2Model.joint_names``)
and are made read-only on construction, so a frame can be shared with a
recorder thread without copying.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import IntFlag

import numpy as np
from numpy.typing import ArrayLike

SOLE_FORCE_ORDER = ("l_fsr_fl", "l_fsr_fr", "l_fsr_rl", "l_fsr_rr",
                    "r_fsr_fl", "r_fsr_fr", "r_fsr_rl", "r_fsr_rr")


class Health(IntFlag):
    """Health word of a sensor frame: 0 is healthy; bits say what is wrong."""

    OK = 0
    STALE = 1        # the data is not new since the last read
    DROPPED = 2      # a state report was lost
    LATE = 4         # the report arrived after its deadline
    LINK_ERROR = 8   # CRC errors, resyncs or timeouts since the last frame
    ESTOP = 16       # emergency stop engaged
    FAULT = 32       # the backend is in its error state


def _ro(a: ArrayLike, shape: tuple[int, ...], name: str) -> np.ndarray:
    """A read-only float array of ``shape``: a copy, or ``a`` itself when it already is one.

    No copy for a float64 array that owns its data and is already read-only: the
    backends build such arrays fresh for each frame and keep no writable view of them,
    so sharing one is as safe as a copy and saves the ten copies a frame would make on
    the 1 kHz path. A caller that passes one must not write through a view made earlier.
    """
    if type(a) is np.ndarray and a.dtype == np.float64:
        flags = a.flags
        if flags.owndata and not flags.writeable:
            if a.shape != shape:
                raise ValueError(f"{name} must have shape {shape}, got {a.shape}")
            return a
    out = np.array(a, dtype=float)
    if out.shape != shape:
        raise ValueError(f"{name} must have shape {shape}, got {out.shape}")
    out.setflags(write=False)
    return out


def _set_ro(obj: object, name: str, shape: tuple[int, ...]) -> None:
    """Replace a frozen dataclass field by its read-only array (no store when unchanged)."""
    a = getattr(obj, name)
    out = _ro(a, shape, name)
    if out is not a:
        object.__setattr__(obj, name, out)


_TRUTH_SHAPES = (("base_pose", (7,)), ("base_velocity", (6,)), ("com", (3,)),
                 ("ball_position", (3,)), ("ball_velocity", (3,)))


@dataclass(frozen=True, slots=True)
class GroundTruth:
    """What only a simulator knows; for rewards and evaluation, never for control.

    Attributes:
        base_pose: torso placement in the world, xyz [m] + quaternion (x, y, z, w), (7,).
        base_velocity: torso twist in the world [m/s, rad/s], (6,).
        com: whole-body CoM in the world [m], (3,).
        ball_position, ball_velocity: the ball [m], [m/s], (3,) each.
        contacts: names of bodies touching something ("l_foot", "r_foot", "ball").
    """

    base_pose: np.ndarray
    base_velocity: np.ndarray
    com: np.ndarray
    ball_position: np.ndarray
    ball_velocity: np.ndarray
    contacts: frozenset[str] = frozenset()

    def __post_init__(self) -> None:
        for name, shape in _TRUTH_SHAPES:
            _set_ro(self, name, shape)


@dataclass(frozen=True, slots=True)
class SensorFrame:
    """One reading of the robot.

    Attributes:
        t: monotonic time stamp [s] (simulated time in simulation).
        q, dq: joint angles [rad] and velocities [rad/s], (21,).
        sole_forces: normal forces [N] at the eight sole sensors, order
            :data:`SOLE_FORCE_ORDER`, (8,).
        gyro: torso angular velocity in the IMU frame [rad/s], (3,).
        accel: torso specific force in the IMU frame [m/s^2], (3,) (reads +g up at rest).
        health: :class:`Health` bits.
        truth: simulator ground truth, or None on hardware.
        link: link-health counters of a real backend (name -> count), else empty.
    """

    t: float
    q: np.ndarray
    dq: np.ndarray
    sole_forces: np.ndarray
    gyro: np.ndarray
    accel: np.ndarray
    health: Health = Health.OK
    truth: GroundTruth | None = None
    link: dict[str, int] = field(default_factory=dict)

    def __post_init__(self) -> None:
        n = (len(self.q),)
        for name, shape in (("q", n), ("dq", n), ("sole_forces", (8,)), ("gyro", (3,)),
                            ("accel", (3,))):
            _set_ro(self, name, shape)


@dataclass(frozen=True, slots=True)
class JointCommand:
    """Position targets for the servos (the HOAP-2 is position-controlled at 1 ms).

    Attributes:
        q_target: joint position targets [rad], (21,).
        dq_ff: optional feed-forward joint velocities [rad/s], (21,).
    """

    q_target: np.ndarray
    dq_ff: np.ndarray | None = None
