"""Recording a run: a :class:`~hoapstack.runtime.loop.Hook` on the loop that drives it.

Every loop that drives a robot goes through a :class:`~hoapstack.runtime.loop.TickLoop`
(``PunchEnv``'s tick, ``run_loop``, the robot node's ramp and stop), which hands each tick
to its hooks. :class:`RecordingTap` is one: its ``after_tick`` records the tick (the frame
read, the command sent, the command applied) and, when the controller ran
(:class:`~hoapstack.runtime.loop.ControlStep`), how it ran and the reference it was given,
so that the tick row carries what ``hoapstack replay --mode controller`` needs
(``ControlTick.controlled``, ``ref_*``); a ``take_over``'s targets in force go once to
``/control/start``. After a controller tick the "sent" command recorded is the
controller's own (its targets and q'): a loop may transform it before writing (the no-ball
task folds the feed-forward velocity into the targets for a position-only robot); what the
backend applied is ``target_applied``.

Ticks without a controller run (the start-up ramp, frozen targets) are recorded with
``controlled = 0``.

On a lock-stepped backend (:class:`~hoapstack.hal.capabilities.LockStepped`: a simulation
not paced to the wall clock) each tick waits while the writer's backlog is above half the
ring (:meth:`~.recorder.Recorder.wait_for_writer`), so that a loaded machine slows the run
rather than dropping ticks; on a real-time backend the control thread never waits.

The robot node records more than its ticks, each handed over explicitly:
:class:`RunRecording` is the listener of its
:class:`~hoapstack.deploy.nodes.inbox.Inbox` (every command taken, with its receipt, and
every rejected payload as an event on ``/rejected``) and of its
:class:`~hoapstack.deploy.nodes.robot_wire.RobotWire` (the bytes published, as sent, and
every Status made), and opens the tap for the run's loops; it records only between
:meth:`RunRecording.start` and :meth:`RunRecording.stop`, at the robot clock (the frame
the backend last read).
"""

from __future__ import annotations

import contextlib
import json
import threading
import time
from collections.abc import Iterator
from dataclasses import asdict
from pathlib import Path
from typing import Any, Protocol

from hoapstack.deploy.errors import PayloadRejected
from hoapstack.deploy.messages import LEVELS, ComVelocityCommand, Event, RobotState, Status
from hoapstack.deploy.record import channels as ch
from hoapstack.deploy.record.layout import wholebody_internals
from hoapstack.deploy.record.log_messages import ControllerStart
from hoapstack.deploy.record.recorder import Recorder, RecorderConfig
from hoapstack.hal.capabilities import lock_stepped
from hoapstack.runtime.loop import Control, Hook, Tick

TICK, FIRST_MEASURED, TAKE_OVER = Control.TICK, Control.FIRST_MEASURED, Control.TAKE_OVER
"""``ControlTick.controlled`` values (0: the controller did not run)."""


def controller_configuration(controller) -> dict[str, Any]:
    """The metadata entry a replay rebuilds the controller from (JSON-able, exact floats)."""
    return json.loads(json.dumps(asdict(controller.config)))


class RecordingTap(Hook):
    """Records every tick of the loop it is a hook of through ``recorder`` (module docstring).

    Args:
        recorder: a started :class:`~.recorder.Recorder`.
        backend: the backend the loop drives (whether it may wait for the writer).
        controller: the whole-body controller, if one is there from the start (or later
            with :meth:`controller`).
    """

    def __init__(self, recorder: Recorder, backend, controller=None):
        self.recorder = recorder
        self.backend = backend
        self._controller: Any = controller
        self._wait = lock_stepped(backend)  # may the loop wait for the writer?

    def controller(self, controller) -> None:
        """The controller whose runs the ticks carry; give it before its first tick."""
        self._controller = controller

    def after_tick(self, tick: Tick) -> None:
        c, step = self._controller, tick.control
        control, sent = None, tick.sent
        if step is not None and c is not None:
            sent = step.command  # the controller's own output, before the loop folded it
            if step.kind == TAKE_OVER and c.start.q_from is not None:
                msg = ControllerStart(self.recorder.config.robot_id, 0, tick.frame.t,
                                      self.recorder.next_tick, tuple(c.start.q_from))
                self.recorder.record(ch.CONTROL_START, msg, tick.frame.t)
            control = wholebody_internals(c, int(step.kind), step.reference)
        elif c is not None and c.start is not None:
            control = wholebody_internals(c)  # its last state, not running
        self.recorder.tick(tick.frame, sent, tick.applied, control)
        if self._wait and not self.recorder.wait_for_writer():
            self._wait = False  # the writer is stuck or gone: drop and count, as real time


@contextlib.contextmanager
def recording(path: str | Path, backend, controller=None, *, robot_id: str = "hoap2",
              configuration: dict[str, Any] | None = None, policy: Path | None = None,
              config: RecorderConfig | None = None) -> Iterator[RecordingTap]:
    """Record the ticks of a loop on ``backend`` (and ``controller``'s references) to
    ``path`` while open: the :class:`RecordingTap` it yields is a hook for that loop.

    The controller's configuration goes into the metadata (``controller_config``) so that
    ``hoapstack replay --mode controller`` can rebuild it; a controller tapped later
    (:meth:`RecordingTap.controller`) must be given here as None and its configuration in
    ``configuration["controller_config"]``.

    Raises:
        RecordingError: the file cannot be written or the writer died (on close).
    """
    conf = dict(configuration or {})
    conf.setdefault("backend", backend.name)  # what replay --mode sim starts from
    if controller is not None:
        conf.setdefault("controller_config", controller_configuration(controller))
    cfg = config if config is not None else RecorderConfig(robot_id=robot_id)
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    rec = Recorder(path, backend.model, cfg, configuration=conf, policy=policy)
    rec.start()
    tap = RecordingTap(rec, backend, controller)
    try:
        yield tap
    finally:
        rec.close()


_CHANNELS = {RobotState: ch.STATE, Event: ch.EVENTS}


class EventBudget(Protocol):
    """How many events of a kind may be recorded (e.g. the inbox's ``RateBudget``)."""

    def take(self, key: str, now: float) -> bool:
        """Whether an event of ``key`` at ``now`` [s, monotonic] may be recorded."""


class RunRecording:
    """One robot node's recording: the tap of its loops and its listeners (module docstring).

    Args:
        path: the MCAP file, or None (nothing is recorded).
        robot_id: the robot's id (the events' sender).
        configuration: the metadata's run configuration.
        policy: the learned file (its hash in the metadata), or None.
        rejections: bounds the rejected payloads recorded (keyed ``what/code``: a flood
            is recorded at a bounded rate; the inbox counts every one), or None: all.
    """

    def __init__(self, path: str | None, robot_id: str, configuration: dict[str, Any],
                 policy: Path | None = None, rejections: EventBudget | None = None):
        self.path, self.robot_id = path, robot_id
        self.configuration, self.policy = configuration, policy
        self._budget = rejections
        self._lock = threading.Lock()  # Zenoh's threads and the loop's
        self._context: contextlib.AbstractContextManager[RecordingTap] | None = None
        self._tap: RecordingTap | None = None
        self._backend: Any = None
        self._rejections = 0  # rejected payloads recorded

    def start(self, backend: Any, controller: Any) -> RecordingTap | None:
        """Open the file for ``backend``'s run (``controller``'s configuration in it); the
        tap to add to the loop's hooks, or None without a path. Call once the backend is
        configured, before its first write."""
        if self.path is None or self._tap is not None:
            return self._tap
        context = recording(self.path, backend, controller, robot_id=self.robot_id,
                            configuration=self.configuration, policy=self.policy)
        tap = context.__enter__()
        with self._lock:
            self._context, self._tap, self._backend = context, tap, backend
        return tap

    def stop(self) -> None:
        """Finish the file (idempotent); nothing more is recorded."""
        with self._lock:
            context, self._context, self._tap = self._context, None, None
        if context is not None:
            context.__exit__(None, None, None)

    @property
    def active(self) -> bool:
        """Whether the file is open."""
        return self._tap is not None

    def _clock(self) -> float:
        """The robot clock [s]: the frame the backend last read."""
        frame = self._backend.last_frame if self._backend is not None else None
        return float(frame.t) if frame is not None else 0.0

    # -- the inbox's listener (Zenoh threads) ----------------------------------------------
    def command(self, cmd: ComVelocityCommand) -> None:
        """A command taken: recorded with its receipt (stamps are wall clock)."""
        with self._lock:
            if self._tap is not None:
                self._tap.recorder.command(cmd.encode(), cmd, self._clock(),
                                           age=time.time() - cmd.stamp)

    def rejected(self, what: str, err: PayloadRejected, count: int) -> None:
        """A rejected payload: an event on ``/rejected`` (code, size, the count so far;
        logged at the receipt's robot clock, stamped with the wall clock). Not published:
        a flood of garbage must not become a flood of events on the network."""
        with self._lock:
            if self._tap is None or (self._budget is not None and not self._budget.take(
                    f"{what}/{err.code}", time.monotonic())):
                return  # counted by the inbox; a flood is recorded at a bounded rate
            self._rejections += 1
            text = (f"rejected {what} payload: code={err.code} size={err.size} bytes, "
                    f"{count} {what} payloads rejected so far: {err.reason}")
            self._tap.recorder.record(ch.REJECTED, Event(
                self.robot_id, self._rejections, time.time(), level=LEVELS["WARN"],
                source="robot/inbox", text=text[:Event.MAX_STRING]), self._clock())

    # -- the wire's listener -----------------------------------------------------------
    def published(self, kind: type[RobotState] | type[Event], data: bytes) -> None:
        """The bytes published, recorded as sent."""
        with self._lock:
            if self._tap is not None:
                self._tap.recorder.message(_CHANNELS[kind], kind.NAME, bytes(data),
                                           self._clock())

    def status(self, msg: Status) -> None:
        """Every Status made: the queryable's replies and the loop's 10 Hz (progress)."""
        with self._lock:
            if self._tap is not None:
                self._tap.recorder.record(ch.STATUS, msg, self._clock())
