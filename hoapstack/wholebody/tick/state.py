"""What a controller tick saw and did (:class:`TickState`) and what its first frame fixed
(:class:`StartPose`)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from hoapstack.wholebody.references import ComReference
from hoapstack.wholebody.zmp import SoleGeometry, SupportPolygon


@dataclass
class TickState:
    """What the last tick saw and did (for logs and tests; overwritten each tick)."""

    t: float = 0.0
    com: np.ndarray = field(default_factory=lambda: np.zeros(3))
    com_velocity: np.ndarray = field(default_factory=lambda: np.zeros(3))
    com_ref: np.ndarray = field(default_factory=lambda: np.zeros(2))
    com_error: float = 0.0
    zmp: np.ndarray = field(default_factory=lambda: np.zeros(2))
    zmp_objective: np.ndarray = field(default_factory=lambda: np.zeros(2))
    zmp_margin: float = 0.0
    force_total: float = 0.0
    fist: np.ndarray = field(default_factory=lambda: np.zeros(3))
    fist_target: np.ndarray = field(default_factory=lambda: np.zeros(3))
    arm_velocity: np.ndarray = field(default_factory=lambda: np.zeros(21))
    """The arm task's part of q' in the CoM task's null space, q' - q'_1 = s N k [rad/s]
    (:mod:`.ik.com_ik`); zeros without an arm task or in the safe hold."""


@dataclass(frozen=True, slots=True)
class StartPose:
    """What the first frame fixes: the world frame, the support polygon and what is held."""

    t0: float                  # stamp of the first frame [s]
    R_wb: np.ndarray           # torso rotation in the world, (3, 3)
    soles: SoleGeometry        # sensor points on the ground
    polygon: SupportPolygon    # the support polygon (world)
    inner: SupportPolygon      # ... shrunk by zmp_inset: where the objective ZMP may go
    com: np.ndarray            # CoM [m], (3,), world
    height: float              # CoM height z_0 [m] to hold
    fist: np.ndarray           # right fist [m], (3,), torso frame
    hold: ComReference         # the reference without one given: hold the starting CoM
    q_from: np.ndarray | None = None  # the targets in force it took over from [rad], (21,);
    #                                   None: it started from the measured posture
