"""The fixed-rate loop every run goes through: read -> control -> write -> step, each tick.

:class:`TickLoop` is that tick, once: every loop that drives a backend (``run_loop``,
:class:`~hoapstack.learning.task.PunchEnv`, :class:`~.sequence.RobotSequence`, the robot
node's start-up ramp, stop and joint-trajectory play) reads, writes and steps through one,
so that what must happen around every tick is a :class:`Hook` passed in, never a method
patched onto a live backend or controller:

- ``before_tick(k)``: between two ticks, before the frame is read (an e-stop check: raise
  :class:`StopLoop` to end the run there; the caller then runs its stop);
- ``reference(frame, ref)``: the CoM reference on its way to the controller, returned as
  the controller is to track it (a reference governor: clip the commanded CoM velocity so
  that the CoM stays inside the support polygon); every controller tick of a loop goes
  through :meth:`TickLoop.control`, which passes the reference through these in order;
- ``after_tick(tick)``: after the step, with the :class:`Tick` (frame, command sent,
  command applied, how the controller ran): the recording tap, the GIL hand-over,
  publishing the state;
- ``on_event(event)``: a phase change the loop's owner reports (:meth:`TickLoop.event`);
- ``on_stop(reason)``: the run stops (:meth:`TickLoop.stop`).

Hooks run in the order given. A hook that does not override a method costs nothing per
tick: the loop keeps only the overriding methods.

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

import enum
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Protocol, runtime_checkable

import numpy as np

from hoapstack.constants import TICK
from hoapstack.exceptions import HoapError
from hoapstack.hal.backend import Backend
from hoapstack.hal.capabilities import Paced, ServoStatistics, StartPosture
from hoapstack.hal.exceptions import HalError
from hoapstack.hal.types import JointCommand, SensorFrame
from hoapstack.model import Hoap2Model
from hoapstack.runtime.falls import FallDetector, run_criteria

if TYPE_CHECKING:  # the loop itself runs any law; only the helper ticks the controller
    from hoapstack.wholebody.controller import Controller
    from hoapstack.wholebody.references import ComReference

ControlLaw = Callable[[SensorFrame], JointCommand]
"""What the loop calls once per tick: a sensor frame in, a joint command out."""


class Control(enum.IntEnum):
    """How the whole-body controller ran in a tick (``ControlTick.controlled``)."""

    NONE = 0            # it did not run (a ramp, frozen targets, a joint trajectory)
    TICK = 1            # a tick
    FIRST_MEASURED = 2  # its first tick, from the measured posture
    TAKE_OVER = 3       # its first tick, from the targets in force (``take_over``)


@dataclass(slots=True)  # not frozen: made every tick, and a frozen init costs ~10x more
class ControlStep:
    """One run of the controller: how, the reference it was given (None: it held its
    start) and its own command (before a loop transforms it, e.g. folds q' in). Read it;
    do not change it."""

    kind: Control
    reference: ComReference | None
    command: JointCommand


def run_controller(controller: Controller, frame: SensorFrame,
                   reference: ComReference | None = None,
                   q_in_force: np.ndarray | None = None) -> ControlStep:
    """Tick ``controller`` on ``frame`` (``take_over`` from ``q_in_force`` when given)."""
    first = controller.start is None
    if q_in_force is not None:
        command = controller.take_over(frame, q_in_force, reference)
    else:
        command = controller.tick(frame, reference)
    kind = _TICK
    if first and controller.start is not None:
        kind = Control.FIRST_MEASURED if controller.start.q_from is None else Control.TAKE_OVER
    return ControlStep(kind, reference, command)


_TICK = Control.TICK  # looked up once: an enum member's lookup costs a little every tick


@dataclass(slots=True)  # not frozen: made every tick that has after_tick hooks
class Tick:
    """What one tick did, for the hooks (read it; do not change it).

    Attributes:
        index: the loop's tick count before this tick (0 first).
        frame: the frame read at its start.
        sent: the command written; applied: what the backend applied (clamped).
        control: how the controller ran, or None (it did not).
    """

    index: int
    frame: SensorFrame
    sent: JointCommand
    applied: JointCommand
    control: ControlStep | None


class StopLoop(HoapError):
    """Raised by a ``before_tick`` hook to end the run before the next tick (estop, signal).

    Attributes:
        reason: what the summary reports ("estop", "signal").
    """

    def __init__(self, reason: str):
        self.reason = reason
        super().__init__(reason)


class Hook:
    """What runs around each tick (module docstring); every method a no-op here."""

    def before_tick(self, k: int) -> None:
        """Between ticks, before tick ``k`` reads (may raise :class:`StopLoop`)."""

    def reference(self, frame: SensorFrame, ref: ComReference | None
                  ) -> ComReference | None:
        """The reference the controller tracks this tick (None: it holds its start)."""
        return ref

    def after_tick(self, tick: Tick) -> None:
        """After tick ``tick.index`` stepped."""

    def on_event(self, event: object) -> None:
        """A phase change of the run (its owner's event object)."""

    def on_stop(self, reason: str) -> None:
        """The run stops (``reason``: "end", "estop", "signal", "fault: ...")."""


def _overriding(hooks: Sequence[Hook], name: str) -> tuple[Callable[..., Any], ...]:
    base = getattr(Hook, name)
    return tuple(getattr(h, name) for h in hooks if getattr(type(h), name) is not base)


class TickLoop:
    """The tick on one backend: :meth:`read`, the law (:meth:`control` for the whole-body
    controller), :meth:`write` (writes, steps, then the ``after_tick`` hooks);
    :meth:`between` runs the ``before_tick`` hooks.

    Args:
        backend: an active backend.
        hooks: run in this order around every tick.
    """

    def __init__(self, backend: Backend, hooks: Sequence[Hook] = ()):
        self.backend = backend
        self.hooks = tuple(hooks)
        self.ticks = 0
        self._before = _overriding(self.hooks, "before_tick")
        self._filters = _overriding(self.hooks, "reference")
        self._after = _overriding(self.hooks, "after_tick")

    def between(self) -> None:
        """The ``before_tick`` hooks (raise :class:`StopLoop` to end the run here)."""
        for hook in self._before:
            hook(self.ticks)

    def read(self) -> SensorFrame:
        return self.backend.read()

    def control(self, controller: Controller, frame: SensorFrame,
                ref: ComReference | None = None,
                q_in_force: np.ndarray | None = None) -> ControlStep:
        """Tick ``controller`` on ``frame`` with ``ref`` as the ``reference`` hooks leave it
        (:func:`run_controller`)."""
        for hook in self._filters:
            ref = hook(frame, ref)
        return run_controller(controller, frame, ref, q_in_force)

    def write(self, frame: SensorFrame, command: JointCommand,
              control: ControlStep | None = None) -> JointCommand:
        """Write ``command`` (read from ``frame``), step, run the ``after_tick`` hooks;
        the command applied."""
        applied = self.backend.write(command)
        self.backend.step()
        if self._after:
            tick = Tick(self.ticks, frame, command, applied, control)
            for hook in self._after:
                hook(tick)
        self.ticks += 1
        return applied

    def tick(self, law: ControlLaw) -> JointCommand:
        """One whole tick: between, read, ``law``, write; the command applied."""
        self.between()
        frame = self.backend.read()
        return self.write(frame, law(frame))

    def event(self, event: object) -> None:
        for hook in self.hooks:
            hook.on_event(event)

    def stop(self, reason: str) -> None:
        for hook in self.hooks:
            hook.on_stop(reason)


@runtime_checkable
class Controlled(Protocol):
    """A control law that says how the controller ran (the recording needs it)."""

    def control(self, frame: SensorFrame) -> ControlStep: ...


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
             progress: Any = None, hooks: Sequence[Hook] = ()) -> RunResult:
    """Run an ACTIVE backend for ``duration`` [s]: read, control, write, step, each tick.

    Args:
        backend: a configured and activated backend.
        controller: frame -> command, called once per tick (a :class:`Controlled` one
            through its ``control``, so that the hooks see how the controller ran).
        duration: simulated (or real) time to run [s].
        progress: optional tqdm-like object, updated in ticks.
        hooks: around every tick (e.g. the recording tap).
    """
    loop = TickLoop(backend, hooks)
    control = controller.control if isinstance(controller, Controlled) else None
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
            loop.between()
            if control is not None:
                step = control(frame)
                loop.write(frame, step.command, step)
            else:
                loop.write(frame, controller(frame))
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
