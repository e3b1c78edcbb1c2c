"""What a lab measures of the punch target in front of the emulated robot (the DART plant).

The host never learns what its fist did (a serial HOAP-2 has no ball sensor); the lab
measures it outside, and so does this watch, on the plant's ground truth, tick by tick:

- ``speed``: the target's peak speed after the fist first touched it [m/s]: the car's
  forward speed v_x (it rolls along x, away from the robot), the ball's horizontal speed
  |v_xy| (the learning task's measure). For the toy car that is its speed as the fist lets
  go: from then on rolling resistance only slows it (c_rr g = 0.29 m/s^2), so the peak is
  what a speed gate just in front of the car, or a video's first frames after the blow,
  would read. It is the paper's "car speed" (sec. 7: 0.42 m/s initial, 0.71 m/s learned).
  (Signed for the car, so that a car rolled into the fist is measured by its rebound.)
- ``t_contact``, ``contact_ticks``, ``t_peak``: when the fist first touched it, for how many
  ticks in all, when the peak came (plant time [s]).
- ``rolled``: how far it moved from where it stood when the report was made [m].
- ``torso_z_min``, ``torso_z_start``: the robot's lowest torso height over the run [m]
  against its start: a robot that fell shows it.
- ``trace``: every 5 ticks (200 Hz), plant time, the true CoM x and y, the target's x and
  its x-speed, for plots.
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path
from typing import Any

import numpy as np

TRACE_EVERY = 5  # ticks between trace samples


class TargetWatch:
    """Watches the plant's ground truth for the target's speed (module docstring).

    Args:
        target: "ball" or "car" (reported).
        mass: the target's mass [kg] (reported, with the momentum m v).
    """

    def __init__(self, target: str, mass: float):
        self.target, self.mass = target, float(mass)
        self.ticks = 0
        self.t_contact: float | None = None
        self.contact_ticks = 0
        self.speed, self.t_peak = 0.0, math.nan
        self.start: np.ndarray | None = None
        self.last: np.ndarray | None = None
        self.torso_z_start, self.torso_z_min = math.nan, math.inf
        self.trace: dict[str, list[float]] = {"t": [], "com_x": [], "com_y": [],
                                              "target_x": [], "target_vx": []}

    def see(self, t: float, truth: Any) -> None:
        """One tick's ground truth (:class:`~hoapstack.hal.types.GroundTruth`) at time t [s]."""
        p, v = truth.ball_position, truth.ball_velocity
        if self.start is None:
            self.start = np.array(p)
            self.torso_z_start = float(truth.base_pose[2])
        self.last = np.array(p)
        self.torso_z_min = min(self.torso_z_min, float(truth.base_pose[2]))
        if "ball" in truth.contacts:  # the fist touches the target (ball or car)
            self.contact_ticks += 1
            if self.t_contact is None:
                self.t_contact = t
        if self.t_contact is not None:
            s = float(v[0]) if self.target == "car" else math.hypot(float(v[0]), float(v[1]))
            if s > self.speed:
                self.speed, self.t_peak = s, t
        if self.ticks % TRACE_EVERY == 0:
            tr = self.trace
            tr["t"].append(round(t, 6))
            tr["com_x"].append(float(truth.com[0]))
            tr["com_y"].append(float(truth.com[1]))
            tr["target_x"].append(float(p[0]))
            tr["target_vx"].append(float(v[0]))
        self.ticks += 1

    def report(self) -> dict[str, Any]:
        """What was measured (module docstring), JSON-able."""
        moved = (float(np.linalg.norm(self.last - self.start))
                 if self.start is not None and self.last is not None else 0.0)
        touched = self.t_contact is not None
        return {"target": self.target, "mass": self.mass, "ticks": self.ticks,
                "touched": touched, "t_contact": self.t_contact,
                "contact_ticks": self.contact_ticks,
                "speed": self.speed, "momentum": self.mass * self.speed,
                "t_peak": self.t_peak if touched else None, "rolled": moved,
                "start": None if self.start is None else self.start.tolist(),
                "torso_z_start": _finite(self.torso_z_start),
                "torso_z_min": _finite(self.torso_z_min),
                "trace": self.trace}


def _finite(x: float) -> float | None:
    return x if math.isfinite(x) else None


def write_report(report: dict[str, Any], path: str | Path) -> Path:
    """Write ``report`` as JSON to ``path`` atomically (temporary file, then rename)."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.{os.getpid()}")
    tmp.write_text(json.dumps(report))
    os.replace(tmp, path)
    return path
