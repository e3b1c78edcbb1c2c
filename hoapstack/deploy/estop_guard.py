"""The e-stop guard: a thread of the robot node that holds the joints when the loop does not.

The control loop acts on an e-stop between two ticks (:meth:`EStopGuard.hold`: the
backend's targets frozen at once, :meth:`~hoapstack.hal.backend.Backend.estop`; on the
serial HOAP-2 also the device's ESTOP frame), then runs the documented safe state (hold
``stop_hold``, deactivate). The guard does not rely on that loop. It has its own subscriber
on ``hoap/<id>/estop`` (the inbox's subscriber counts the rejected ones) and its own thread:
when a valid stop arrives and the loop has not held within one tick period (1 ms of wall
clock), the guard cuts to hold itself through the same thread-safe backend call. A loop
stalled or hung between two backend calls is stopped this way; one hung *inside* a backend
call is latched (its next write holds) and the device's own watchdog is the last line.

Every valid stop is acknowledged once the joints are held (or at once when no backend is
active: nothing is powered to hold), by an :class:`~hoapstack.deploy.messages.EStopAck` on
``hoap/<id>/estop/ack`` naming the stop's ``seq`` and ``source``, with the robot ticks at
its receipt and at the hold and who held (``HELD_BY_LOOP``, ``_GUARD``, ``_INACTIVE``).
``hoapstack estop`` waits for it (:func:`~hoapstack.deploy.nodes.tools.send_estop`).

The figure that matters is in the robot's own ticks: ``held_tick - received_tick``, the
steps the robot ran on targets not held after the stop arrived (0 or 1 when the loop
checks at every tick; the summary's ``estop_ticks``).
"""

from __future__ import annotations

import logging
import threading
import time
from collections import deque
from typing import Any

from hoapstack.constants import TICK
from hoapstack.deploy.bus import Bus
from hoapstack.deploy.messages import HELD_BY, EStop, EStopAck
from hoapstack.hal.backend import Backend
from hoapstack.hal.exceptions import HalError
from hoapstack.hal.lifecycle import State

log = logging.getLogger(__name__)
LOOP, GUARD, INACTIVE = range(len(HELD_BY))
MAX_PENDING = 64
"""Stops waiting for their acknowledgement; a flood beyond it drops the oldest (bounded)."""


class EStopGuard:
    """Holds the backend on a valid e-stop if the loop has not, and acknowledges each stop.

    Args:
        bus: the robot node's open bus.
        grace: how long the loop has to hold after a stop's receipt before the guard does
            [s, wall clock]; one tick period.
    """

    def __init__(self, bus: Bus, grace: float = TICK):
        k = bus.keys
        self.robot_id, self.grace = k.robot_id, grace
        self._backend: Backend | None = None
        self._lock = threading.Lock()  # the hold: loop or guard, once
        self._arrived = threading.Condition()
        self._pending: deque[tuple[EStop, int | None]] = deque(maxlen=MAX_PENDING)
        self._held = threading.Event()
        self._closed = False
        self._seq = 0
        self.received_tick: int | None = None
        self.received_at: float | None = None
        """``time.monotonic()`` at the first valid stop's receipt [s]."""
        self.held_tick: int | None = None
        self.held_by: int | None = None
        self.acked = 0
        self._ack_pub = bus.publisher(k.estop_ack, EStopAck)
        self._sub = bus.subscribe(k.estop, EStop, self._on_estop)
        self._thread = threading.Thread(target=self._run, name="estop-guard", daemon=True)

    # -- the node's side ----------------------------------------------------------------
    def start(self) -> None:
        self._thread.start()

    def close(self) -> None:
        """Stop the thread and undeclare the subscriber (idempotent)."""
        with self._arrived:
            if self._closed:
                return
            self._closed = True
            self._arrived.notify_all()
        self._sub.undeclare()
        if self._thread.is_alive():
            self._thread.join(timeout=1.0)
        self._ack_pub.undeclare()

    def attach(self, backend: Backend) -> None:
        """The backend the loop drives from now on (the guard holds it)."""
        self._backend = backend

    def hold(self, backend: Backend) -> None:
        """The loop acts on the stop: hold ``backend``'s joints now (once; the guard may have
        already). Called by the loop thread between two ticks."""
        self._backend = backend
        self._engage(LOOP)

    def summary(self) -> dict[str, Any]:
        """The run's e-stop figures: receipt and hold in robot ticks, who held, acks sent."""
        ticks = None
        if self.held_tick is not None and self.received_tick is not None:
            ticks = max(0, self.held_tick - self.received_tick)
        return {"estop_ticks": ticks, "estop_received_tick": self.received_tick,
                "estop_held_tick": self.held_tick, "estops_acked": self.acked,
                "estop_held_by": None if self.held_by is None else HELD_BY[self.held_by].lower()}

    # -- Zenoh's thread -------------------------------------------------------------------
    def _on_estop(self, stop: EStop) -> None:
        now, b = time.monotonic(), self._backend
        tick = b.ticks if b is not None else None  # an int read: no lock needed
        with self._arrived:
            if self.received_at is None:
                self.received_at = now
            if self.received_tick is None and tick is not None:
                self.received_tick = tick
            self._pending.append((stop, tick))
            self._arrived.notify_all()

    # -- the guard's thread ---------------------------------------------------------------
    def _run(self) -> None:
        while True:
            with self._arrived:
                while not self._pending and not self._closed:
                    self._arrived.wait()
                if self._closed:
                    return
                stop, _ = self._pending.popleft()
            if not self._held.wait(self.grace):  # the loop had its tick: cut to hold
                self._engage(GUARD)
            self._ack(stop)

    def _engage(self, by: int) -> None:
        """Hold the attached backend once (the first caller wins); record who and when."""
        with self._lock:
            b = self._backend
            active = b is not None and b.state is State.ACTIVE
            if self.held_by in (LOOP, GUARD) or (self.held_by is not None and not active):
                return  # held already (an active backend once, or nothing to hold again)
            if active and b is not None:
                try:
                    b.estop(f"e-stop ({HELD_BY[by].lower()})")
                except HalError as err:  # the backend faulted: its error state holds
                    log.error("e-stop: the backend faulted while holding: %s", err)
            self.held_by = by if active else INACTIVE
            held = b.estop_tick if b is not None else None
            self.held_tick = held if held is not None else (b.ticks if b is not None else None)
            if self.received_tick is None:
                self.received_tick = self.held_tick
            self._held.set()
        log.warning("e-stop: joints held by the %s at robot tick %s (stop received at %s)",
                    HELD_BY[self.held_by].lower(), self.held_tick, self.received_tick)

    def _ack(self, stop: EStop) -> None:
        b = self._backend
        frame = b.last_frame if b is not None else None
        self._seq += 1
        msg = EStopAck(self.robot_id, self._seq, time.time(), estop_seq=stop.seq,
                       estop_source=stop.source, received_tick=self.received_tick or 0,
                       held_tick=self.held_tick or 0,
                       t=float(frame.t) if frame is not None else 0.0,
                       held_by=self.held_by if self.held_by is not None else INACTIVE)
        self._ack_pub.put(msg.encode())
        self.acked += 1

