"""The robot node's start-up before the controller: ramp to the stance, settle, wait.

As on a real robot: the servos first hold what they held when they went on (the targets
in force, :func:`~hoapstack.runtime.ramp.targets_in_force`); a minimum-jerk ramp takes them
to the calibration stance over ``ramp`` seconds (refused if a joint would move faster than
0.5 rad/s), the stance is held ``settle`` seconds, and then, still on the stance targets,
the node waits (bounded) for a policy node before the controller takes over from exactly
those targets (:meth:`~hoapstack.wholebody.controller.Controller.take_over`).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from hoapstack.calibration import load_calibration
from hoapstack.constants import TICK
from hoapstack.hal.types import JointCommand, SensorFrame
from hoapstack.runtime.loop import TickLoop
from hoapstack.runtime.ramp import make_ramp, targets_in_force

MAX_RAMP_SPEED = 0.5  # [rad/s] the largest target speed of the start-up ramp


@dataclass(frozen=True)
class StartUp:
    """The start-up's numbers.

    Attributes:
        posture: the calibration posture to ramp to (the stance).
        ramp: ramp duration [s] (robot clock).
        settle: stance held after the ramp [s].
        wait_policy: longest wait for a policy node on the stance [s, wall clock].
    """

    posture: str = "crouched"
    ramp: float = 3.0
    settle: float = 0.5
    wait_policy: float = 20.0


def ramp_to_stance(loop: TickLoop, cfg: StartUp, ready: Callable[[], bool],
                   on_tick: Callable[[SensorFrame], None],
                   on_phase: Callable[[str], None]) -> np.ndarray:
    """Ramp, settle and wait on an ACTIVE backend; the targets in force at the end [rad].

    Args:
        loop: the tick loop on the active backend (nothing written yet).
        cfg: the numbers.
        ready: whether the policy node is there (polled while waiting; never blocks).
        on_tick: called with each tick's frame (may raise to stop: the caller then holds
            :attr:`last` targets).
        on_phase: called with "ramp", "settle", "wait" and "ready" as they begin.

    Raises:
        SequenceError: the ramp would be too fast, or the stance is outside the limits.
    """
    backend = loop.backend
    q_to = load_calibration(backend.joint_names).posture(cfg.posture)
    ramp = make_ramp(backend.model, targets_in_force(backend), q_to, cfg.ramp, MAX_RAMP_SPEED)
    on_phase("ramp")
    t0 = None
    phase = "ramp"
    deadline = None
    applied = ramp.q_from
    while True:
        loop.between()
        frame = loop.read()
        t0 = frame.t if t0 is None else t0
        tau = frame.t - t0
        if phase == "ramp" and tau >= ramp.duration:
            phase = "settle"
            on_phase(phase)
        if phase == "settle" and tau >= ramp.duration + cfg.settle:
            phase, deadline = "wait", time.monotonic() + cfg.wait_policy
            on_phase(phase)
        if phase == "wait" and (ready() or time.monotonic() >= (deadline or 0.0)):
            on_phase("ready")
            return np.array(applied, dtype=float)
        q, dq = ramp.at(tau) if phase == "ramp" else (q_to, np.zeros_like(q_to))
        applied = loop.write(frame, JointCommand(q, dq)).q_target
        on_tick(frame)


def freeze_then_deactivate(loop: TickLoop, seconds: float,
                           on_tick: Callable[[SensorFrame], None]) -> None:
    """Send the last applied targets, no velocity, for ``seconds`` [s], then deactivate.

    The end of every stop: the controller has brought the CoM to rest; its last targets,
    frozen, let the servos settle before they go off (or hold, by the backend's choice).
    A stop is not interrupted: its ticks do not run the ``before_tick`` hooks.
    """
    backend = loop.backend
    frozen = JointCommand(np.array(backend.hold_command().q_target))
    for _ in range(max(1, round(seconds / TICK))):
        frame = loop.read()
        loop.write(frame, frozen)
        on_tick(frame)
    backend.deactivate()
