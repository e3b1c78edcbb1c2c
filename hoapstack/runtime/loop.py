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
from typing import Any

import numpy as np

from hoapstack.constants import TICK
from hoapstack.hal.backend import Backend
from hoapstack.hal.capabilities import Paced, ServoStatistics, StartPosture
from hoapstack.hal.exceptions import HalError
from hoapstack.hal.types import JointCommand, SensorFrame
from hoapstack.model import Hoap2Model
from hoapstack.runtime.falls import FallDetector, run_criteria

ControlLaw = Callable[[SensorFrame], JointCommand]
"""What the loop calls once per tick: a sensor frame in, a joint command out."""


def joint_hold(backend: Backend, options: object = None) -> ControlLaw:
    """Hold the start posture: the backend's :class:`StartPosture` (the posture a simulated
    robot was built in, so the servos keep the targets they settled under), else the
    measured angles. ``options`` (the run's settings) are not used."""
    if isinstance(backend, StartPosture):
        q_hold = np.array(backend.start_posture())
    else:
        q_hold = np.array(backend.hold_command().q_target)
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


def run_loop(backend: Backend, controller: ControlLaw, duration: float,
             progress: Any = None) -> RunResult:
    """Run an ACTIVE backend for ``duration`` [s]: read, control, write, step, each tick.

    Args:
        backend: a configured and activated backend.
        controller: frame -> command, called once per tick.
        duration: simulated (or real) time to run [s].
        progress: optional tqdm-like object, updated in ticks.
    """
    model = backend.model
    first = backend.read()
    com0 = _com(model, first)
    falls = FallDetector(run_criteria(model), model, first)
    n = int(round(duration / TICK))
    drift, both_feet, min_force, fell = 0.0, 0, math.inf, False
    t_start = time.perf_counter()
    frame = first
    error = None
    try:
        for k in range(n):
            backend.write(controller(frame))
            backend.step()
            frame = backend.read()
            drift = max(drift, float(np.linalg.norm(_com(model, frame) - com0)))
            min_force = min(min_force, float(frame.sole_forces.sum()))
            if frame.truth is not None:
                both_feet += {"l_foot", "r_foot"} <= frame.truth.contacts
            if falls.see(frame) is not None:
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


def backend_counts(backend: Backend) -> dict[str, int | None]:
    """Servo torque saturations and late real-time ticks; None where a backend cannot know
    (the serial robot reports no torques), so that every backend prints the same keys."""
    return {"torque_saturations": backend.torque_saturations()
            if isinstance(backend, ServoStatistics) else None,
            "late_ticks": backend.late_tick_count() if isinstance(backend, Paced) else None}


def _com(model: Hoap2Model, frame: SensorFrame) -> np.ndarray:
    if frame.truth is not None:
        return np.asarray(frame.truth.com)
    return model.com(frame.q, model.standing_base(frame.q))
