"""What stands behind the emulated HOAP-2's protocol: a kinematic or a DART plant.

A plant advances one 1 ms tick per call, lock-step with the commands the
emulator receives, and reports what the robot's sensors would read.

:class:`KinematicPlant` moves each joint toward its target at most at its
velocity limit (a perfect position servo) and loads the soles statically: the
robot's weight m g is shared among the eight sensors so that their centre of
pressure is the CoM's ground projection (the ZMP of a robot at rest),

.. math::

    \\min_w \\|w - \\tfrac18\\|^2 \\;\\text{s.t.}\\; \\textstyle\\sum_j w_j = 1,\\;
    \\sum_j w_j p_j = c_{xy}, \\qquad f_j = m g\\, w_j,

clipped to w >= 0 (the CoM outside the soles loads only the nearest edge).
:class:`DartPlant` runs the DART backend (real physics) in lock-step. The
DART backend has no servo power switch: with the servos "off" (or powered
down by the device watchdog) it keeps holding its last target, so a power-down
is visible in the device's status bits but not in the simulated robot.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hoapstack.constants import GRAVITY, TICK
from hoapstack.hal.emulator.target_watch import TargetWatch
from hoapstack.model import Hoap2Model


@dataclass(frozen=True, slots=True)
class PlantReading:
    """One tick's sensor values, model order; t [s], q [rad], forces [N], gyro [rad/s],
    accel [m/s^2]."""

    t: float
    q: np.ndarray
    forces: np.ndarray
    gyro: np.ndarray
    accel: np.ndarray


class KinematicPlant:
    """Perfect position servos and static sole loads (see the module docstring).

    Args:
        model: the robot model.
        q0: the starting posture [rad].
        dt: tick [s].
    """

    name = "kinematic"

    def __init__(self, model: Hoap2Model, q0: np.ndarray, dt: float = TICK):
        self.model, self.dt = model, dt
        self.q = np.clip(np.array(q0, dtype=float), model.lower, model.upper)
        self.t = 0.0
        self.powered = False
        self._step_max = model.velocity_limit * dt
        self._statics: tuple[bytes, np.ndarray, np.ndarray] | None = None

    def servo(self, on: bool) -> None:
        self.powered = on

    def tick(self, q_target: np.ndarray | None) -> PlantReading:
        """Advance one tick toward ``q_target`` [rad] (None or powered down: stay)."""
        if q_target is not None and self.powered:
            self.q = self.q + np.clip(q_target - self.q, -self._step_max, self._step_max)
        self.t += self.dt
        return self.reading()

    def reading(self) -> PlantReading:
        key = self.q.tobytes()
        if self._statics is None or self._statics[0] != key:  # a robot at rest: reuse the loads
            base = self.model.standing_base(self.q)
            com = self.model.com(self.q, base)
            pts = self.model.sole_corners(self.q, base)[:, :2]
            forces = self.model.total_mass * GRAVITY * _cop_weights(pts, com[:2])
            up = base.rotation.T @ np.array([0.0, 0.0, GRAVITY])  # specific force at rest, torso
            self._statics = (key, forces, up)
        _, forces, up = self._statics
        return PlantReading(self.t, self.q.copy(), forces.copy(), np.zeros(3), up.copy())

    def truth(self) -> None:
        """A kinematic plant has no physics to tell the truth about."""
        return None


def _cop_weights(points: np.ndarray, cop: np.ndarray) -> np.ndarray:
    """Weights w >= 0, sum 1, nearest to uniform, whose centroid is ``cop`` (when reachable)."""
    n = len(points)
    a = np.vstack([np.ones(n), points.T])  # (3, n)
    b = np.array([1.0, *cop])
    w = np.full(n, 1.0 / n)
    w = w + a.T @ np.linalg.solve(a @ a.T, b - a @ w)
    w = np.clip(w, 0.0, None)
    return w / w.sum()


class DartPlant:
    """The DART backend (real physics) stepped once per tick.

    Args:
        backend: a configured-or-not DART backend (``hoapstack.hal.dart.backend``).
        watch: measures the punch target on the ground truth each tick (a lab's eye,
            :mod:`.target_watch`), or None.
    """

    name = "dart"

    def __init__(self, backend, watch: TargetWatch | None = None):
        self.backend = backend
        backend.configure()
        self.powered = False
        self._hold: np.ndarray | None = None
        self.watch = watch
        if watch is not None:
            frame = backend.read()
            watch.see(frame.t, frame.truth)

    @property
    def q(self) -> np.ndarray:
        return np.array(self.backend.read().q)

    @property
    def t(self) -> float:
        return self.backend.read().t

    def servo(self, on: bool) -> None:
        from hoapstack.hal.lifecycle import State

        if on and self.backend.state is State.INACTIVE:
            self.backend.activate()
        elif not on and self.backend.state is State.ACTIVE:
            self.backend.deactivate()
        self.powered = on

    def tick(self, q_target: np.ndarray | None) -> PlantReading:
        from hoapstack.hal.types import JointCommand

        if self.powered and q_target is not None:
            self.backend.write(JointCommand(np.asarray(q_target, dtype=float)))
        self.backend.step()
        frame = self.backend.read()
        if self.watch is not None:
            self.watch.see(frame.t, frame.truth)
        return PlantReading(frame.t, np.array(frame.q), np.array(frame.sole_forces),
                            np.array(frame.gyro), np.array(frame.accel))

    def truth(self) -> dict:
        """The simulator's ground truth now: torso pose [m], CoM [m], bodies in contact."""
        g = self.backend.truth()
        return {"torso_pose": g.base_pose.tolist(), "com": g.com.tolist(),
                "contacts": sorted(g.contacts), "t": self.backend.read().t}

    def reading(self) -> PlantReading:
        f = self.backend.read()
        return PlantReading(f.t, np.array(f.q), np.array(f.sole_forces), np.array(f.gyro),
                            np.array(f.accel))
