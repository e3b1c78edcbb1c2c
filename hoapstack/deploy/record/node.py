"""The robot node's recording of a run (docs/recording.md), as listeners and a loop hook.

What a run records comes from three places, each handing it over explicitly:

- the tick loop: :class:`~hoapstack.deploy.record.tap.RecordingTap`, a hook of the node's
  :class:`~hoapstack.runtime.loop.TickLoop` (every tick, the ramp and the stop included);
- the :class:`~hoapstack.deploy.nodes.inbox.Inbox`: every command taken, with its
  receipt, and every rejected payload as an event on ``/rejected``
  (:class:`~hoapstack.deploy.nodes.inbox.InboxListener`);
- the :class:`~hoapstack.deploy.nodes.robot_wire.RobotWire`: the bytes published, as sent,
  and every Status made (:class:`~hoapstack.deploy.nodes.robot_wire.WireListener`).

:class:`RunRecording` is that listener; it records only between :meth:`RunRecording.start`
and :meth:`RunRecording.stop`, stamped with the robot clock (the frame the backend last read).
"""

from __future__ import annotations

import contextlib
import threading
import time
from pathlib import Path
from typing import Any

from hoapstack.deploy.errors import PayloadRejected
from hoapstack.deploy.messages import LEVELS, ComVelocityCommand, Event, RobotState, Status
from hoapstack.deploy.record import channels as ch
from hoapstack.deploy.record.tap import RecordingTap, recording

_CHANNELS = {RobotState: ch.STATE, Event: ch.EVENTS}


class RunRecording:
    """One robot node's recording (module docstring).

    Args:
        path: the MCAP file, or None (nothing is recorded).
        robot_id: the robot's id (the events' sender).
        configuration: the metadata's run configuration.
        policy: the learned file (its hash in the metadata), or None.
    """

    def __init__(self, path: str | None, robot_id: str, configuration: dict[str, Any],
                 policy: Path | None = None):
        self.path, self.robot_id = path, robot_id
        self.configuration, self.policy = configuration, policy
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
            if self._tap is None:
                return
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
