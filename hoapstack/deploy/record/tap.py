"""Recording a run from outside its loop: taps on ``backend.write`` and ``controller.tick``.

The loops that drive the robot (``PunchEnv``'s tick, ``run_loop``, the robot node's ramp
and stop) keep the command they send and the one the backend applied in local variables.
Rather than thread a recorder through each of them, :class:`RecordingTap` wraps two
bound methods *on the instances* (never the classes, so other backends and controllers in
the process are untouched, and ``isinstance`` checks such as ``Paced`` still hold):

- ``backend.write``: every command written is one recorded tick (frame = the frame the
  backend last read, the command sent, the command applied);  after a controller tick
  the "sent" command recorded is the controller's own (its targets and q'): a loop may
  transform it before writing (the no-ball task folds the feed-forward velocity into the
  targets for a position-only robot); what the backend applied is ``target_applied``;
- ``controller.tick``: the reference the controller was given and how it started, so that
  the tick row carries what ``hoapstack replay --mode controller`` needs
  (``ControlTick.controlled``, ``ref_*``); a ``take_over``'s targets in force go once to
  ``/control/start``.

Ticks written without a controller tick before them (the start-up ramp, frozen targets)
are recorded with ``controlled = 0``.

On a lock-stepped backend (:class:`~hoapstack.hal.capabilities.LockStepped`: a simulation
not paced to the wall clock) each write waits while the writer's backlog is above half the
ring (:meth:`~.recorder.Recorder.wait_for_writer`), so that a loaded machine slows the run
rather than dropping ticks; on a real-time backend the control thread never waits.
"""

from __future__ import annotations

import contextlib
import json
from collections.abc import Callable, Iterator
from dataclasses import asdict
from pathlib import Path
from typing import Any

from hoapstack.deploy.record import channels as ch
from hoapstack.deploy.record.layout import wholebody_internals
from hoapstack.deploy.record.log_messages import ControllerStart
from hoapstack.deploy.record.recorder import Recorder, RecorderConfig
from hoapstack.hal.capabilities import lock_stepped

TICK, FIRST_MEASURED, TAKE_OVER = 1, 2, 3
"""``ControlTick.controlled`` values (0: the controller did not run)."""


def controller_configuration(controller) -> dict[str, Any]:
    """The metadata entry a replay rebuilds the controller from (JSON-able, exact floats)."""
    return json.loads(json.dumps(asdict(controller.config)))


class RecordingTap:
    """Records every tick of ``backend`` through ``recorder`` (module docstring).

    Args:
        recorder: a started :class:`~.recorder.Recorder`.
        backend: the backend whose writes are the ticks.
        controller: the whole-body controller, if one is there from the start (or later
            with :meth:`controller`).
    """

    def __init__(self, recorder: Recorder, backend, controller=None):
        self.recorder = recorder
        self.backend = backend
        self._pending: tuple[Any, int, Any, Any] | None = None  # frame, controlled, ref, cmd
        self._controller: Any = None
        self._write = backend.write
        self._wait = lock_stepped(backend)  # may the loop wait for the writer?
        backend.write = self._on_write  # instance attribute: shadows the class's method
        if controller is not None:
            self.controller(controller)

    def controller(self, controller) -> None:
        """Tap ``controller.tick`` (``take_over`` calls it too); call before its first tick."""
        self._controller = controller
        inner = controller.tick

        def tick(frame, reference=None):
            first = controller.start is None
            command = inner(frame, reference)
            kind = TICK
            if first:
                q_from = controller.start.q_from
                kind = FIRST_MEASURED if q_from is None else TAKE_OVER
                if q_from is not None:
                    msg = ControllerStart(self.recorder.config.robot_id, 0, frame.t,
                                          self.recorder.next_tick, tuple(q_from))
                    self.recorder.record(ch.CONTROL_START, msg, frame.t)
            self._pending = (frame, kind, reference, command)
            return command

        controller.tick = tick

    def detach(self) -> None:
        """Give the backend its own ``write`` back (the controller keeps the tap: it is
        dropped with it)."""
        if self.backend.__dict__.get("write") == self._on_write:
            del self.backend.write

    def _on_write(self, command):
        applied = self._write(command)
        pending, self._pending = self._pending, None
        frame = self.backend.last_frame
        control, sent = None, command
        if pending is not None and self._controller is not None:
            frame, sent = pending[0], pending[3]  # the frame the controller saw, its output
            control = wholebody_internals(self._controller, pending[1], pending[2])
        elif self._controller is not None and self._controller.start is not None:
            control = wholebody_internals(self._controller)  # its last state, not running
        if frame is not None:
            self.recorder.tick(frame, sent, applied, control)
            if self._wait and not self.recorder.wait_for_writer():
                self._wait = False  # the writer is stuck or gone: drop and count, as real time
        return applied


@contextlib.contextmanager
def recording(path: str | Path, backend, controller=None, *, robot_id: str = "hoap2",
              configuration: dict[str, Any] | None = None, policy: Path | None = None,
              config: RecorderConfig | None = None) -> Iterator[RecordingTap]:
    """Record ``backend``'s ticks (and ``controller``'s references) to ``path`` while open.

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
        tap.detach()
        rec.close()


class RecordedPublisher:
    """A publisher that also records what it puts: the same CDR bytes, at robot time.

    Args:
        inner: the Zenoh publisher (anything with ``put(bytes)``).
        recorder: the recorder.
        topic, type_name: the recording channel and its ``hoapstack_msgs`` type.
        clock: the robot clock now [s] (e.g. the backend's last frame stamp).
    """

    def __init__(self, inner, recorder: Recorder, topic: str, type_name: str,
                 clock: Callable[[], float]):
        self.inner, self.recorder = inner, recorder
        self.topic, self.type_name, self.clock = topic, type_name, clock

    def put(self, data: bytes, *args: Any, **kwargs: Any) -> None:
        self.inner.put(data, *args, **kwargs)
        self.recorder.message(self.topic, self.type_name, bytes(data), self.clock())

    def __getattr__(self, name: str) -> Any:  # everything else is the publisher's
        return getattr(self.inner, name)
