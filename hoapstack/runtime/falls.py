"""Fall detection, once: criteria on the sensor frames, and a detector that says why.

Example::

    detector = FallDetector(RUN_CRITERIA, model, first_frame)
    for frame in frames:
        reason = detector.see(frame)          # None while standing

Each criterion is optional (None: not checked) and they are tried in this order, the
first that holds naming the fall:

1. Unloaded soles for ``unloaded_ticks`` ticks in a row: the total sole force below
   ``min_total_sole_force`` [N], or every sole sensor below ``min_each_sole_force`` [N]
   (both feet off the ground).
2. The true CoM outside the support polygon, margin
   :math:`\\min_i n_i \\cdot (a_i - c) < 0` (:class:`~hoapstack.wholebody.zmp.SupportPolygon`).
3. The torso below ``min_torso_height`` [m] or below ``min_height_ratio`` times its
   start height, or tilted more than ``max_tilt`` [rad], with the tilt of the torso's
   unit quaternion :math:`(q_x, q_y, q_z, q_w)` taken as
   :math:`\\theta = 2 \\arcsin \\sqrt{q_x^2 + q_y^2}`.
4. The controller's safety monitor tripped (passed in by the caller).

At the end of a run the capture point :math:`\\xi = c + \\dot c / \\omega`,
:math:`\\omega = \\sqrt{g / c_z}` (the linear inverted pendulum's), with :math:`\\dot c`
the true CoM's mean velocity over the last ``history - 1`` ticks, tells whether a robot
that cannot step can still stop: :meth:`FallDetector.cannot_stop`.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from hoapstack.constants import GRAVITY, TICK
from hoapstack.exceptions import HoapError
from hoapstack.hal.types import SensorFrame
from hoapstack.model import Hoap2Model
from hoapstack.wholebody.zmp import SupportPolygon

_READ_ONLY_POINT = np.zeros(3)
_READ_ONLY_POINT.setflags(write=False)


@dataclass(frozen=True, slots=True)
class FallCriteria:
    """Thresholds of a fall (None: that criterion is not checked).

    Attributes:
        unloaded_ticks: ticks in a row with unloaded soles that make a fall.
        min_total_sole_force: [N] total sole force below this: the tick is unloaded.
        min_each_sole_force: [N] every sole sensor below this: the tick is unloaded.
        com_in_polygon: a true CoM outside the support polygon is a fall.
        min_torso_height: [m] torso height below this is a fall.
        min_height_ratio: torso below this fraction of its start height is a fall.
        max_tilt: [rad] torso tilt above this is a fall.
        history: ticks of true CoM kept for the capture point (its velocity spans
            ``history - 1`` ticks).
    """

    unloaded_ticks: int = 50
    min_total_sole_force: float | None = None
    min_each_sole_force: float | None = None
    com_in_polygon: bool = False
    min_torso_height: float | None = None
    min_height_ratio: float | None = None
    max_tilt: float | None = None
    history: int = 11


def run_criteria(model: Hoap2Model) -> FallCriteria:
    """What :func:`~hoapstack.runtime.loop.run_loop` calls a fall: the torso below 70 % of
    its start height, or the soles carrying less than 10 % of the weight m g for 50 ms."""
    return FallCriteria(unloaded_ticks=50, min_total_sole_force=0.1 * (model.total_mass * GRAVITY),
                        min_height_ratio=0.7)


def torso_height(model: Hoap2Model, frame: SensorFrame) -> float:
    """Torso height [m]: ground truth when the frame has it, else the model's with the
    feet flat."""
    if frame.truth is not None:
        return float(frame.truth.base_pose[2])
    return float(model.standing_base(frame.q).translation[2])


def tilt(base_pose: np.ndarray) -> float:
    """Torso tilt [rad] from the pose (x, y, z, qx, qy, qz, qw): 2 asin |(qx, qy)|."""
    return 2.0 * math.asin(min(1.0, math.hypot(base_pose[3], base_pose[4])))


class FallDetector:
    """Sees one frame per tick and names the first fall criterion that holds.

    Args:
        criteria: the thresholds.
        model: the nominal model (torso height without ground truth).
        first: the first frame (the start height of ``min_height_ratio``).
        polygon: the support polygon (k, 2) [m], world, needed by ``com_in_polygon`` and
            :meth:`cannot_stop`.
    """

    def __init__(self, criteria: FallCriteria, model: Hoap2Model,
                 first: SensorFrame | None = None, polygon: np.ndarray | None = None):
        if criteria.min_height_ratio is not None and first is None:
            raise HoapError("a fall criterion relative to the start height needs the first frame")
        if criteria.com_in_polygon and polygon is None:
            raise HoapError("the CoM-in-polygon fall criterion needs the support polygon")
        self.criteria, self.model, self.polygon = criteria, model, polygon
        self._edges = SupportPolygon(polygon) if polygon is not None else None
        if self._edges is not None:  # compile its margin for the frames' read-only CoM now
            self._edges.margin(_READ_ONLY_POINT)
        self.start_height = torso_height(model, first) if first is not None else math.nan
        self.unloaded = 0
        self.coms: deque[np.ndarray] = deque(maxlen=criteria.history)

    def see(self, frame: SensorFrame, tripped: str | None = None) -> str | None:
        """The reason this frame shows a fall, or None.

        Args:
            frame: this tick's frame.
            tripped: the controller's safety trip reason, if it tripped.
        """
        c = self.criteria
        forces = frame.sole_forces
        low = ((c.min_total_sole_force is not None and float(forces.sum()) < c.min_total_sole_force)
               or (c.min_each_sole_force is not None and forces.max() < c.min_each_sole_force))
        self.unloaded = self.unloaded + 1 if low else 0
        truth = frame.truth
        if truth is not None:
            self.coms.append(truth.com)
        if self.unloaded >= c.unloaded_ticks:
            if c.min_each_sole_force is not None:
                return "both feet off the ground"
            return "soles unloaded"
        if c.com_in_polygon and truth is not None and self._edges is not None \
                and self._edges.margin(truth.com) < 0.0:
            return "fell (CoM outside the support polygon)"
        if c.min_torso_height is not None or c.max_tilt is not None:
            pose = truth.base_pose if truth is not None else None
            if pose is not None:
                theta = tilt(pose)
                if (c.min_torso_height is not None and pose[2] < c.min_torso_height) \
                        or (c.max_tilt is not None and theta > c.max_tilt):
                    return f"fell (torso at {pose[2]:.3f} m, tilt {theta:.2f} rad)"
        if c.min_height_ratio is not None:
            h = torso_height(self.model, frame)
            if h < c.min_height_ratio * self.start_height:
                return f"fell (torso at {h:.3f} m, below {c.min_height_ratio:.0%} of its start)"
        if tripped:
            return f"controller safety: {tripped}"
        return None

    def capture_point(self) -> np.ndarray:
        """xi = c + c' / omega [m], (2,), of the true CoM, c' over the kept history."""
        c = self.coms[-1]
        v = (c - self.coms[0]) / (TICK * (len(self.coms) - 1))
        return c[:2] + v[:2] / math.sqrt(GRAVITY / c[2])

    def cannot_stop(self) -> str | None:
        """Why a robot that cannot step will fall (capture point outside the polygon), or None."""
        if self._edges is None or len(self.coms) < 2:
            return None
        if self._edges.margin(self.capture_point()) < 0.0:
            return "cannot stop (capture point outside the support polygon)"
        return None
