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
"""

from __future__ import annotations

import contextlib
import json
from collections.abc import Iterator
from dataclasses import asdict
from pathlib import Path
from typing import Any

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
