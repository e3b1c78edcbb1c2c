"""The backend contract every controller talks to.

A backend is a robot, simulated or real, behind one loop::

    backend.configure()          # connect; state readable
    backend.activate()           # servos on; commands accepted
    while running:
        frame = backend.read()   # SensorFrame
        backend.write(controller.tick(frame, reference))
        backend.step()           # lock-step: advance one tick; real time: wait for it
    backend.deactivate(); backend.close()

Subclasses implement ``_read``, ``_write`` and ``_step`` and may override the
``_on_*`` hooks. The base class owns the lifecycle (:mod:`.lifecycle`), the
safety clamps (:mod:`.clamps`) and the error state: any exception raised by a
subclass while active sends the backend to ERROR with the reason attached, and
``_on_error`` makes the robot side hold or damp.

The e-stop (:meth:`Backend.estop`) is the one call meant for another thread: the loop's
``read``, ``write``, ``step`` and ``deactivate`` and the e-stop run under one lock, so an
e-stop guard can cut to hold while the loop is stalled between two calls (or waits at
most one call, e.g. one serial exchange, when it is inside one). Once engaged, the targets
are frozen at the last applied ones and every later ``write`` sends those, whatever it is
given, until the next ``activate``: a loop that wakes up again cannot move the joints.
"""

from __future__ import annotations

import abc
import logging
import threading
from collections.abc import Callable
from types import TracebackType
from typing import Any, ClassVar, Self, TypeVar

import numpy as np

from hoapstack.constants import TICK
from hoapstack.hal.clamps import SafetyClamp
from hoapstack.hal.config import BackendConfig, with_fields
from hoapstack.hal.exceptions import BackendFault, HalError, LifecycleError
from hoapstack.hal.lifecycle import READABLE, State
from hoapstack.hal.types import JointCommand, SensorFrame
from hoapstack.model import Hoap2Model

R = TypeVar("R")
log = logging.getLogger(__name__)

ESTOP_LOCK_WAIT = 0.05
"""Longest wait of :meth:`Backend.estop` for a loop call in progress to end [s]. Past it the
loop is stuck inside the backend: the stop is latched without the lock (the loop's next
write holds) and the device's own watchdog is the last line."""


class Backend(abc.ABC):
    """A HOAP-2, simulated or real.

    Args:
        model: the nominal robot model (names, limits); the default model when None.
        config: the backend's :attr:`config_class` instance; its defaults when None.
        **fields: config fields overriding ``config`` (``DartBackend(realtime=True)``).
    """

    name: ClassVar[str] = "backend"
    config_class: ClassVar[type[BackendConfig]] = BackendConfig

    def __init__(self, model: Hoap2Model | None = None, config: BackendConfig | None = None,
                 **fields: Any) -> None:
        model = model if model is not None else Hoap2Model()
        config = config if config is not None else self.config_class()
        if not isinstance(config, self.config_class):
            raise HalError(f"backend {self.name!r} takes a {self.config_class.__name__}, "
                           f"got {type(config).__name__}")
        self.config = with_fields(config, fields, self.name)
        max_step = self.config.max_step
        self.model = model
        self.dt = TICK
        self.state = State.UNCONFIGURED
        self.error_reason: str | None = None
        self.ticks = 0
        self.clamp = SafetyClamp(model.joint_names, model.lower, model.upper,
                                 model.velocity_limit, TICK, max_step)
        self.last_frame: SensorFrame | None = None
        self._lock = threading.RLock()  # the loop's calls and estop() (module docstring)
        self.estopped: str | None = None
        """Why the e-stop is engaged (None: it is not); cleared by ``activate``."""
        self.estop_tick: int | None = None
        """``ticks`` when the e-stop engaged: the first step run on the held targets."""

    @property
    def joint_names(self) -> tuple[str, ...]:
        """The joints in the model's canonical order (the order of every array)."""
        return self.model.joint_names

    # -- lifecycle -------------------------------------------------------------
    def configure(self) -> None:
        """Connect (or build the world): UNCONFIGURED -> INACTIVE, the state readable."""
        self._require("configure", (State.UNCONFIGURED,))
        self._guard(self._on_configure)
        self.state = State.INACTIVE

    def activate(self) -> None:
        """Servos on: INACTIVE -> ACTIVE; the clamps start from the measured posture."""
        self._require("activate", (State.INACTIVE,))
        frame = self.read()
        self._guard(self._on_activate)
        self.clamp.reset(frame.q)
        self.estopped, self.estop_tick = None, None
        self.state = State.ACTIVE

    def deactivate(self) -> None:
        """Servos off (or holding): ACTIVE -> INACTIVE."""
        with self._lock:
            self._require("deactivate", (State.ACTIVE,))
            self._guard(self._on_deactivate)
            self.state = State.INACTIVE

    def estop(self, reason: str = "e-stop") -> bool:
        """Hold the joints now, from any thread: freeze the targets at the last applied ones
        (the measured posture before any) and send them at once; every later ``write``
        sends them too, until the next ``activate``. A backend with a device's own stop
        (the serial HOAP-2's ESTOP frame) engages it as well (``_on_estop``).

        Returns True if this call engaged the stop; False if it was engaged already or the
        backend is not active (nothing to hold). Safe to call while the loop runs: it waits
        for a loop call in progress (at most :data:`ESTOP_LOCK_WAIT`); if that call is stuck,
        the stop is latched without the lock and logged.
        """
        if not self._lock.acquire(timeout=ESTOP_LOCK_WAIT):
            if self.estopped is None and self.state is State.ACTIVE:
                self.estopped, self.estop_tick = reason, self.ticks  # the next write holds
                log.error("%s: e-stop latched while the loop is stuck inside the backend; "
                          "the device watchdog is the last line", self.name)
                return True
            return False
        try:
            if self.estopped is not None or self.state is not State.ACTIVE:
                return False
            hold = self.hold_command()
            self.estopped, self.estop_tick = reason, self.ticks
            self.clamp.reset(hold.q_target)
            self._guard(self._on_estop, hold)
            return True
        finally:
            self._lock.release()

    def reset(self) -> None:
        """Leave the error state for UNCONFIGURED (configure again to reconnect)."""
        self._require("reset", (State.ERROR,))
        self._on_reset()
        self.error_reason = None
        self.state = State.UNCONFIGURED

    def close(self) -> None:
        """Deactivate if active, release everything: any state -> FINALIZED (idempotent)."""
        if self.state is State.FINALIZED:
            return
        if self.state is State.ACTIVE:
            self.deactivate()
        self._on_close()
        self.state = State.FINALIZED

    def fault(self, reason: str) -> None:
        """Enter the error state: the robot side holds or damps; ``error_reason`` says why."""
        if self.state in (State.ERROR, State.FINALIZED):
            return
        self.error_reason = reason
        self.state = State.ERROR
        self._on_error(reason)

    def __enter__(self) -> Self:
        self.configure()
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()

    # -- the loop --------------------------------------------------------------
    def read(self) -> SensorFrame:
        """The latest sensor frame (allowed once configured, also in ERROR)."""
        with self._lock:
            self._require("read", READABLE)
            frame = self._guard(self._read)
            self.last_frame = frame
            return frame

    def write(self, command: JointCommand) -> JointCommand:
        """Clamp and send a command; returns the command actually sent (after an e-stop:
        the held targets, whatever ``command`` is)."""
        with self._lock:
            self._require("write", (State.ACTIVE,))
            if self.estopped is not None:
                command = self.hold_command()
            applied = self.clamp.apply(command)
            self._guard(self._write, applied)
            return applied

    def step(self) -> None:
        """Advance one tick: lock-step in simulation, wait for the period on hardware.

        The wait for the period (``_pace``) runs outside the lock: an e-stop from another
        thread gets in while the loop sleeps to its next tick, not a tick later."""
        with self._lock:
            self._require("step", (State.INACTIVE, State.ACTIVE, State.ERROR))
            self._guard(self._step)
            self.ticks += 1
        self._pace()

    def hold_command(self) -> JointCommand:
        """Hold the last applied target (or the measured posture before any)."""
        q = self.clamp.previous
        if q is None:
            q = self.read().q
        return JointCommand(np.array(q))

    # -- for subclasses ----------------------------------------------------------
    @abc.abstractmethod
    def _read(self) -> SensorFrame: ...

    @abc.abstractmethod
    def _write(self, command: JointCommand) -> None: ...

    @abc.abstractmethod
    def _step(self) -> None: ...

    def _pace(self) -> None:
        """Wait for the next tick's start (a real-time backend); called after ``_step``,
        outside the lock."""

    def _on_configure(self) -> None: ...

    def _on_activate(self) -> None: ...

    def _on_deactivate(self) -> None: ...

    def _on_error(self, reason: str) -> None:
        """Make the robot safe (hold the last target, or damp)."""

    def _on_estop(self, hold: JointCommand) -> None:
        """Send ``hold`` (the frozen targets) at once; a device's own stop goes here too."""
        self._write(hold)

    def _on_reset(self) -> None: ...

    def _on_close(self) -> None: ...

    # -- helpers -----------------------------------------------------------------
    def _require(self, operation: str, allowed: tuple[State, ...]) -> None:
        if self.state not in allowed:
            raise LifecycleError(operation, self.state, allowed)

    def _guard(self, fn: Callable[..., R], *args: Any) -> R:
        """Run a subclass call; a fault in it sends the backend to ERROR and re-raises."""
        try:
            return fn(*args)
        except HalError as err:
            self.fault(str(err))
            raise
        except Exception as err:  # a subclass bug or a device fault: fail safe, then report
            self.fault(f"{type(err).__name__}: {err}")
            raise BackendFault(self.error_reason or str(err)) from err
