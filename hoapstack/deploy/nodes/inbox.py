"""What the robot node receives, handed from Zenoh's threads to the control loop.

Zenoh calls the subscribers on its own threads; the control loop must never wait on them.
:class:`Inbox` is the hand-over: the callbacks validate (through
:meth:`hoapstack.deploy.bus.Bus.subscribe`), count and store under a lock, and the loop
reads the newest command and the estop flag without blocking. Only the lock-stepped clock
waits, on purpose, for the command that answers a given tick (:meth:`Inbox.wait_for_tick`).

The callbacks need the GIL, and a loop that never blocks (lock-stepped between decisions,
or real-time and behind) starves them: CPython makes the holder drop the GIL only after a
waiter has seen no switch for 5 ms, and a loop whose DART and numpy calls release and retake
it every few microseconds resets that clock each time. :class:`YieldGil`, a hook of the
tick loop, gives the GIL away once a tick instead.

Whoever must see each receipt (the run's recording) is the inbox's :class:`InboxListener`,
given to its constructor; a receipt is counted and passed on under one lock, and once the
run has stopped (:meth:`Inbox.close`) none is taken: the summary's counts are the file's.
"""

from __future__ import annotations

import threading
import time
from collections import Counter, deque
from collections.abc import Callable
from typing import Protocol

import numpy as np

from hoapstack.deploy.command_gate import CommandGate, Sender
from hoapstack.deploy.errors import PayloadRejected
from hoapstack.deploy.messages import ComVelocityCommand, EStop
from hoapstack.runtime.loop import Hook, StopLoop, Tick


class InboxListener(Protocol):
    """Sees every receipt the inbox takes (called on Zenoh's threads, under the inbox's
    receipt lock)."""

    def command(self, cmd: ComVelocityCommand) -> None:
        """A valid command, after the inbox stored it."""

    def rejected(self, what: str, err: PayloadRejected, count: int) -> None:
        """A rejected ``what`` ("command" or "estop") payload; ``count`` such so far."""


LATENCY_WINDOW = 10_000
"""Command latencies kept for the percentiles: the newest 10 000 (a run's decisions are
~30; a flood must not grow the list: 80 kB at most)."""


class Inbox:
    """Commands and stops received by the robot node, with their counters.

    Everything the network feeds is bounded: counters by a fixed set of codes, the newest
    command, the first stop, the last :data:`LATENCY_WINDOW` latencies.

    Args:
        gate: decides which valid commands are obeyed (default: :class:`CommandGate`'s
            rules, no peer check).
        listener: sees every receipt taken (e.g. to record it), or None.

    Attributes:
        received: valid commands received (and admitted by the gate).
        rejected: rejected command payloads by :class:`~hoapstack.deploy.errors.Reject` code,
            the gate's rejections included.
        estop_rejected: rejected stop payloads by code (they are not acted on either).
        after_close: valid commands that arrived after :meth:`close` (not taken).
    """

    def __init__(self, gate: CommandGate | None = None,
                 listener: InboxListener | None = None) -> None:
        self._lock = threading.Condition()
        self.gate = gate if gate is not None else CommandGate()
        self._receipt = threading.Lock()  # a receipt is taken and passed on as one
        self._closed = False
        self._listener = listener
        self.received = 0
        self.after_close = 0
        self.rejected: Counter[str] = Counter()
        self.estop_rejected: Counter[str] = Counter()
        self._latest: ComVelocityCommand | None = None
        self._latencies: deque[float] = deque(maxlen=LATENCY_WINDOW)
        self.estop: EStop | None = None
        self.estop_received_at: float | None = None
        """``time.monotonic()`` when the first valid stop arrived [s]."""
        self.interrupted = False  # set by the signal handler (from the main thread)

    def close(self) -> None:
        """The run has stopped: take no more commands or rejections (counted in
        ``after_close``); stops are still taken."""
        with self._receipt:
            self._closed = True

    # -- Zenoh threads --------------------------------------------------------------
    def on_command_from(self, cmd: ComVelocityCommand, sender: Sender | None) -> None:
        """A valid command from ``sender``: through the gate, then :meth:`on_command`.

        Raises:
            PayloadRejected: the gate's verdict (the bus counts it via the reject callback).
        """
        self.gate.admit(cmd, sender, time.time())
        self.on_command(cmd)

    def on_command(self, cmd: ComVelocityCommand) -> None:
        now = time.time()
        with self._receipt:
            if self._closed:
                self.after_close += 1
                return
            with self._lock:
                self.received += 1
                # same host: the sender's stamp and our clock are the same clock
                self._latencies.append(now - cmd.stamp)
                if self._latest is None or cmd.observed_tick >= self._latest.observed_tick:
                    self._latest = cmd
                self._lock.notify_all()
            if self._listener is not None:
                self._listener.command(cmd)

    def on_command_rejected(self, err: PayloadRejected) -> None:
        self._rejected("command", self.rejected, err)

    def on_estop(self, stop: EStop) -> None:
        with self._lock:
            if self.estop is None:
                self.estop, self.estop_received_at = stop, time.monotonic()
            self._lock.notify_all()

    def on_estop_rejected(self, err: PayloadRejected) -> None:
        self._rejected("estop", self.estop_rejected, err)

    def _rejected(self, what: str, counts: Counter[str], err: PayloadRejected) -> None:
        with self._receipt:
            if self._closed:
                return
            with self._lock:
                counts[str(err.code)] += 1
                total = sum(counts.values())
            if self._listener is not None:
                self._listener.rejected(what, err, total)

    def interrupt(self) -> None:
        """Ask the loop to stop (signal handler). Never blocks."""
        self.interrupted = True

    # -- the control loop -------------------------------------------------------------
    @property
    def latest(self) -> ComVelocityCommand | None:
        """The newest valid command (by the tick it answers), or None."""
        with self._lock:
            return self._latest

    def stop_reason(self) -> str | None:
        """"estop" or "signal" if the loop must stop now, else None."""
        if self.estop is not None:
            return "estop"
        return "signal" if self.interrupted else None

    def wait_for_tick(self, tick: int, timeout: float,
                      give_up: Callable[[], bool] = lambda: False) -> ComVelocityCommand | None:
        """The newest command answering ``tick`` or later, waiting up to ``timeout`` [s].

        Returns None on timeout, on a stop request, or as soon as ``give_up()`` holds
        (checked every 10 ms: the policy's liveliness token is gone).
        """
        deadline = time.monotonic() + timeout
        with self._lock:
            while True:
                cmd = self._latest
                if cmd is not None and cmd.observed_tick >= tick:
                    return cmd
                left = deadline - time.monotonic()
                if left <= 0 or self.stop_reason() is not None or give_up():
                    return None
                self._lock.wait(min(left, 0.01))

    def latency_us(self) -> tuple[float, float]:
        """Command latency policy -> robot, p50 and p99 [us] (NaN before any command)."""
        with self._lock:
            lat = np.array(self._latencies) * 1e6
        if lat.size == 0:
            return float("nan"), float("nan")
        return float(np.percentile(lat, 50)), float(np.percentile(lat, 99))


class RateBudget:
    """At most ``per_second`` events per key in each second (one-second windows); the rest
    are refused, so a flood of rejected payloads is recorded at a bounded rate (the
    counters still count every one, and each recorded event carries the count so far).

    Args:
        per_second: events allowed per key and second (20: with the ~16 reject codes of
            commands and stops, at most ~320 recorded events a second, against the 10 000
            payloads a second of the flood test).
        max_keys: keys tracked; a new key beyond them is refused (the keys are reject
            codes, a fixed set: this only bounds the dict).
    """

    def __init__(self, per_second: int = 20, max_keys: int = 64):
        self.per_second, self.max_keys = per_second, max_keys
        self._window: dict[str, tuple[int, int]] = {}  # key -> (second, events in it)
        self.refused = 0

    def take(self, key: str, now: float) -> bool:
        """Whether an event of ``key`` at ``now`` [s, monotonic] is within the budget."""
        second = int(now)
        start, n = self._window.get(key, (second, 0))
        if start != second:
            n = 0
        if n >= self.per_second or (key not in self._window
                                    and len(self._window) >= self.max_keys):
            self.refused += 1
            return False
        self._window[key] = (second, n + 1)
        return True


class YieldGil(Hook):
    """Let Zenoh's callbacks run after each tick (the module docstring).

    Measured on this 2-core machine, a DART + whole-body controller loop at full speed held
    a 20 Hz subscriber's callbacks back 271 ms at the median (522 ms at most, 49 of 60
    messages not delivered within 3 s); with ``time.sleep(0)`` after each tick, 1.3 ms
    (15 ms at most), for a syscall of a few us.
    """

    def after_tick(self, tick: Tick) -> None:
        time.sleep(0)  # releases the GIL to a waiting thread


class StopRequests(Hook):
    """Ends the run between two ticks when a stop is asked (an estop or a signal): its
    ``before_tick`` raises :class:`~hoapstack.runtime.loop.StopLoop` with the reason, and
    the loop's owner runs its stop. The e-stop check of the loop, as a hook."""

    def __init__(self, inbox: Inbox):
        self.inbox = inbox

    def before_tick(self, k: int) -> None:
        reason = self.inbox.stop_reason()
        if reason is not None:
            raise StopLoop(reason)
