"""The robot node's side of the bus: its publishers, token, subscriptions and status.

Everything the robot node sends goes through :class:`RobotWire`; the control loop calls
its ``publish_*`` methods (a Zenoh ``put`` queues the sample and returns: the loop does
not wait on the network) and the :class:`~.inbox.Inbox` receives. Whoever must see what is
sent (the run's recording: the bytes as published) is its :class:`WireListener`.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from hoapstack.deploy.bus import Bus
from hoapstack.deploy.messages import (
    LEVELS,
    LIFECYCLE,
    MODES,
    ComVelocityCommand,
    EStop,
    Event,
    RobotState,
    Status,
)
from hoapstack.deploy.nodes.inbox import Inbox
from hoapstack.hal.lifecycle import State

IDLE, TRACKING, SAFE_HOLD = (MODES.index(m) for m in MODES)
# The serial link's counters that mean a rejected frame (hoapstack.hal.wire.link).
_LINK_ERRORS = ("crc_errors", "framing_errors", "overflows", "protocol_errors", "version_errors")


class WireListener(Protocol):
    """Sees what the robot node sends."""

    def published(self, kind: type[RobotState] | type[Event], data: bytes) -> None:
        """The bytes of a ``kind`` message just put (on the loop's thread)."""

    def status(self, msg: Status) -> None:
        """A Status made (a query's reply on a Zenoh thread, or the loop's own)."""


def lifecycle_code(state: State) -> int:
    """The ``LIFECYCLE_*`` value of a HAL lifecycle state."""
    return LIFECYCLE.index(state.name)


@dataclass
class LoopFigures:
    """What the loop measured, for the status queryable (written by the loop thread only).

    Attributes:
        lifecycle, mode: ``LIFECYCLE_*``, ``MODE_*`` values.
        tick_rate: measured ticks per wall-clock second [Hz].
        overruns: ticks that missed their 1 ms deadline.
        health: the last frame's health word.
        link: the last frame's link counters (a real backend's).
        stale_events: fresh -> stale transitions of the command stream.
    """

    lifecycle: int = 0
    mode: int = IDLE
    tick_rate: float = 0.0
    overruns: int = 0
    health: int = 0
    link: dict[str, int] = field(default_factory=dict)
    stale_events: int = 0


class RobotWire:
    """Publishers, subscriptions, the token and the status queryable of one robot node.

    Args:
        bus: the node's open bus.
        inbox: where received commands and stops go.
        figures: the loop's figures, read by the status queryable.
        listener: sees every message sent and Status made (e.g. to record them), or None.
    """

    def __init__(self, bus: Bus, inbox: Inbox, figures: LoopFigures,
                 listener: WireListener | None = None):
        self.bus, self.inbox, self.figures = bus, inbox, figures
        self._listener = listener
        k = bus.keys
        self.robot_id = k.robot_id
        self._state_pub = bus.publisher(k.state, RobotState)
        self._event_pub = bus.publisher(k.events, Event)
        self._seq = {"state": 0, "event": 0, "status": 0}
        self._subs = [
            bus.subscribe_from(k.cmd_com_velocity, ComVelocityCommand, inbox.on_command_from,
                               inbox.on_command_rejected, screen=inbox.gate.screen),
            bus.subscribe(k.estop, EStop, inbox.on_estop, inbox.on_estop_rejected),
        ]
        self._queryable = bus.serve_status(self.status)
        self.policies = bus.watch(k.alive_policies)
        # Kept for the node's lifetime: Zenoh undeclares a token whose object is dropped.
        self._token = bus.token(k.alive_robot)

    def _next(self, key: str) -> int:
        self._seq[key] += 1
        return self._seq[key]

    def publish_state(self, t: float, tick: int, com: np.ndarray, com_velocity: np.ndarray,
                      zmp: np.ndarray, q: np.ndarray) -> None:
        f = self.figures
        # plain lists of floats; RobotState makes them tuples (and checks their lengths)
        msg = RobotState(self.robot_id, self._next("state"), time.time(), t=float(t), tick=tick,
                         com=np.asarray(com, dtype=float).tolist(),
                         com_velocity=np.asarray(com_velocity, dtype=float).tolist(),
                         zmp=np.asarray(zmp, dtype=float).tolist(),
                         q=np.asarray(q, dtype=float).tolist(),
                         health=f.health, lifecycle=f.lifecycle, mode=f.mode)
        data = msg.encode()
        self.inbox.gate.published(tick)  # before the put: an answer may come at once
        self._state_pub.put(data)
        if self._listener is not None:
            self._listener.published(RobotState, data)

    def event(self, level: str, text: str) -> None:
        """Publish an Event and print it on stderr (progress)."""
        import sys
        print(f"robot[{self.robot_id}] {level.lower()}: {text}", file=sys.stderr, flush=True)
        msg = Event(self.robot_id, self._next("event"), time.time(), level=LEVELS[level],
                    source="robot", text=text[:Event.MAX_STRING])
        data = msg.encode()
        self._event_pub.put(data)
        if self._listener is not None:
            self._listener.published(Event, data)

    def status(self) -> Status:
        """The reply of the status queryable (runs on a Zenoh thread), also made by the
        recording robot node at 10 Hz; every one goes to the listener."""
        f, inbox = self.figures, self.inbox
        msg = Status(self.robot_id, self._next("status"), time.time(), lifecycle=f.lifecycle,
                     mode=f.mode, tick_rate=f.tick_rate, overruns=f.overruns, health=f.health,
                     link_frames=int(f.link.get("frames", 0)),
                     link_errors=sum(int(f.link.get(k, 0)) for k in _LINK_ERRORS),
                     link_timeouts=int(f.link.get("timeouts", 0)),
                     commands_rejected=sum(inbox.rejected.values()),
                     commands_stale=f.stale_events)
        if self._listener is not None:
            self._listener.status(msg)
        return msg

    def close(self) -> None:
        """Undeclare the token first: peers learn at once that the robot node is gone."""
        self._token.undeclare()
        for sub in self._subs:
            sub.undeclare()
        self._queryable.undeclare()
