"""The fixed-rate loop every run goes through: read -> control -> write -> step, each tick.

Example::

    from hoapstack.hal.registry import make_backend
    from hoapstack.runtime.loop import run_loop, joint_hold
    with make_backend("dart") as robot:
        robot.activate()
        result = run_loop(robot, joint_hold(robot), duration=2.0)
    print(result.fell, result.com_drift_m)

Time comes from the frame stamps; the backend decides whether a tick is lock-stepped
(simulation) or paced by the wall clock (hardware, ``realtime``).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from hoapstack.constants import GRAVITY, TICK
from hoapstack.hal.exceptions import HalError
from hoapstack.hal.types import JointCommand, SensorFrame

ControlLaw = Callable[[SensorFrame], JointCommand]
"""What the loop calls once per tick: a sensor frame in, a joint command out."""

FALL_HEIGHT_RATIO = 0.7  # fallen: torso below 70 % of its start height (or no load on the soles)


def joint_hold(backend, args=None) -> ControlLaw:
    """Hold the start posture: the backend's ``q_start`` (the posture a simulated robot was
    built in, so the servos keep the targets they settled under), else the measured angles."""
    q_start = getattr(backend, "q_start", None)
    q_hold = np.array(q_start if q_start is not None else backend.hold_command().q_target)
    command = JointCommand(q_hold)

    def hold(frame: SensorFrame) -> JointCommand:
        return command

    return hold


@dataclass(frozen=True, slots=True)
class RunResult:
    """What a run did.

    Attributes:
        fell: the torso dropped below 70 % of its start height, or the soles carried
            less than 10 % of the weight for 50 ms.
        com_drift_m: largest distance of the CoM from its start [m] (ground truth when
            the backend has it, else the model's CoM with the feet flat).
        sim_seconds: time the run covered [s] (frame stamps).
        wall_seconds: wall-clock time [s].
        ticks: 1 ms ticks run.
        clamp_count: HAL clamps that acted (all kinds, all joints).
        clamps: non-zero clamp counts by kind and joint.
        feet_contact_fraction: ticks with both feet in contact / ticks (truth; NaN without).
        min_sole_force_n: smallest total sole force seen [N].
        error: the backend's error reason, if it entered ERROR.
    """

    fell: bool
    com_drift_m: float
    sim_seconds: float
    wall_seconds: float
    ticks: int
    clamp_count: int
    clamps: dict
    feet_contact_fraction: float
    min_sole_force_n: float
    error: str | None

    @property
    def real_time_factor(self) -> float:
        return self.sim_seconds / self.wall_seconds if self.wall_seconds > 0 else math.inf


def run_loop(backend, controller: ControlLaw, duration: float, progress=None) -> RunResult:
    """Run an ACTIVE backend for ``duration`` [s]: read, control, write, step, each tick.

    Args:
        backend: a configured and activated backend.
        controller: frame -> command, called once per tick.
        duration: simulated (or real) time to run [s].
        progress: optional tqdm-like object, updated in ticks.
    """
    model = backend.model
    weight = model.total_mass * GRAVITY
    first = backend.read()
    com0 = _com(model, first)
    height0 = _torso_height(model, first)
    n = int(round(duration / TICK))
    drift, both_feet, unloaded, min_force, fell = 0.0, 0, 0, math.inf, False
    t_start = time.perf_counter()
    frame = first
    error = None
    try:
        for k in range(n):
            backend.write(controller(frame))
            backend.step()
            frame = backend.read()
            drift = max(drift, float(np.linalg.norm(_com(model, frame) - com0)))
            load = float(frame.sole_forces.sum())
            min_force = min(min_force, load)
            unloaded = unloaded + 1 if load < 0.1 * weight else 0
            if frame.truth is not None:
                both_feet += {"l_foot", "r_foot"} <= frame.truth.contacts
            if unloaded >= 50 or _torso_height(model, frame) < FALL_HEIGHT_RATIO * height0:
                fell = True
            if progress is not None and (k + 1) % 100 == 0:
                progress.update(100)
    except HalError as err:
        error = str(err)
    wall = time.perf_counter() - t_start
    ticks = backend.ticks
    sim_seconds = frame.t - first.t
    has_truth = first.truth is not None
    fraction = both_feet / max(1, round(sim_seconds / TICK)) if has_truth else math.nan
    return RunResult(fell, drift, sim_seconds, wall, ticks,
                     backend.clamp.counts.total, backend.clamp.counts.as_dict(model.joint_names),
                     fraction, min_force, error)


def _com(model, frame: SensorFrame) -> np.ndarray:
    if frame.truth is not None:
        return np.asarray(frame.truth.com)
    return model.com(frame.q, model.standing_base(frame.q))


def _torso_height(model, frame: SensorFrame) -> float:
    if frame.truth is not None:
        return float(frame.truth.base_pose[2])
    return float(model.standing_base(frame.q).translation[2])


