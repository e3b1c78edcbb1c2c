"""One session with the HOAP-2: the link, the checked device, and the exchange of each tick.

A :class:`Session` is made by the backend's ``configure`` (:meth:`Session.open`:
port opened, handshake, device checked) and closed by ``reset`` or ``close``;
a reconnect makes a new one. What outlives a session (the link counters, the
loop and link timing) belongs to the backend and is lent to it.

The exchange: a command is sent and the STATE whose ``ack`` equals the
command's seq is awaited. An answer that does not come within ``timeout`` is
asked for again with the same seq (the device answers a repeat without acting
twice), at most ``retries`` times; then the tick ends with stale data. The
watchdog: when a command has gone ``deadline`` seconds without any valid
STATE arriving, :class:`~hoapstack.hal.wire.link.LinkLost` is raised. Its clock
starts at the oldest unanswered command, so a stall of the host's own loop is
not taken for a dead link (the device's watchdog covers that one).
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field
from typing import cast

from hoapstack.calibration import Calibration
from hoapstack.hal.exceptions import HalError
from hoapstack.hal.serial.config import SerialConfig
from hoapstack.hal.serial.handshake import check_device, handshake
from hoapstack.hal.serial.state import DeviceState
from hoapstack.hal.serial.timing import LinkTiming
from hoapstack.hal.wire import protocol as P
from hoapstack.hal.wire.link import Link, LinkCounters, LinkLost, SerialPort

log = logging.getLogger(__name__)


class DeviceFault(HalError):
    """The device reported a fault or a state that stops control (e-stop, its watchdog)."""


@dataclass(eq=False)
class Session:
    """What one configured session holds, from ``configure`` to ``reset`` or ``close``.

    Attributes:
        config: the backend's settings.
        calibration: maps counts to angles and names the wire slots.
        link: the open link to the device.
        device: what the device said it is (checked against the host's description).
        counters: the backend's link counters (kept across sessions).
        timing: the backend's round trips and watchdog reaction (kept across sessions).
        robot: what the host knows of the robot: the latest STATE, decoded.
        pending: the counts the next tick sends as TARGET; None sends HEARTBEAT.
        supervise: a report of servos off, holding or e-stop is a fault (set while active).
        late: the last paced tick overran its period.
        seen_gaps, seen_errors: the counters at the last read (a change is news).
        faults: FAULT messages the device sent in this session.
        tick_start: the start of the current tick [s, monotonic].
        closed: the link is closed; what the session saw stays readable.
    """

    config: SerialConfig
    calibration: Calibration
    link: Link
    device: P.Version
    counters: LinkCounters
    timing: LinkTiming
    robot: DeviceState = field(init=False)
    pending: tuple[int, ...] | None = None
    supervise: bool = False
    late: bool = False
    seen_gaps: int = 0
    seen_errors: int = 0
    faults: list[P.Fault] = field(default_factory=list)
    tick_start: float = field(default_factory=time.monotonic)
    closed: bool = False
    _waiting_since: float | None = None  # the oldest unanswered command's send [s]
    _deadline: float = 0.0  # the watchdog deadline of the exchange under way [s]

    def __post_init__(self) -> None:
        self.robot = DeviceState(self.calibration)
        self._deadline = self.config.deadline

    @classmethod
    def open(cls, config: SerialConfig, calibration: Calibration, counters: LinkCounters,
             timing: LinkTiming) -> Session:
        """Open the port, handshake and check the device; the link is closed on a failure.

        Raises:
            LinkLost: the port cannot be opened, or no answer to HELLO.
            DeviceMismatch: the device is not the robot the host describes.
        """
        port = cast(str, config.port)  # SerialConfig refuses a config without one
        serial_port = SerialPort(port, config.baud)
        link = Link(serial_port, counters=counters)
        try:
            serial_port.flush_input()
            device = handshake(link, port, config.retries + 1, config.handshake_timeout)
            check_device(device, calibration, port)
        except BaseException:
            link.close()
            raise
        return cls(config, calibration, link, device, counters, timing)

    @property
    def device_deadline_ms(self) -> int:
        """The device's watchdog deadline sent in SERVO [ms]."""
        return int(round(self.config.device_watchdog * 1000))

    def close(self) -> None:
        if not self.closed:
            self.link.close()
            self.closed = True

    # -- the exchange --------------------------------------------------------------
    def exchange(self, msg: P.Message, slow: bool = False) -> None:
        """Send ``msg`` and wait for the STATE answering it (retries, watchdog).

        ``slow``: a session command (SERVO, the first HEARTBEAT), which the device
        may take longer to act on than a tick; it waits ``handshake_timeout`` per
        try and its watchdog deadline is at least all the tries' waits,
        max(deadline, handshake_timeout (retries + 1)).
        """
        cfg = self.config
        timeout = cfg.handshake_timeout if slow else cfg.timeout
        self._deadline = max(cfg.deadline, timeout * (cfg.retries + 1)) if slow \
            else cfg.deadline
        seq = None
        for attempt in range(cfg.retries + 1):
            seq = self.link.send(msg, seq)
            if attempt:
                self.counters.retries += 1
            sent = time.monotonic()
            if self._waiting_since is None:
                self._waiting_since = sent  # the watchdog runs from the oldest unanswered command
            if self._await(seq, sent + timeout):
                self.timing.record(time.monotonic() - sent)
                return
            self.counters.timeouts += 1
        log.debug("hoap2: no answer to seq %s after %d tries", seq, cfg.retries + 1)

    def command(self, msg: P.Message, expect: P.Status | None) -> None:
        """A session command; raises :class:`DeviceFault` unless the device reports ``expect``."""
        self.exchange(msg, slow=True)
        status = self.robot.status
        if expect is not None and not status & expect:
            if status & P.Status.ESTOP:
                raise DeviceFault("device e-stop engaged: release it (release_estop) first")
            raise DeviceFault(f"device did not confirm {type(msg).__name__} "
                              f"(status 0x{int(status):02x})")

    def _await(self, seq: int, until: float) -> bool:
        """Receive until the STATE acking ``seq`` arrives (True) or ``until`` passes."""
        while True:
            now = time.monotonic()
            if self._waiting_since is None:  # an older report came in: ``seq`` still waits
                self._waiting_since = now
            watchdog = self._waiting_since + self._deadline
            if now >= watchdog:
                self._trip(now - watchdog)
            if now >= until:
                return False
            for _, msg in self.link.poll(min(until, watchdog) - now):
                if isinstance(msg, P.StateReport):
                    self._take_state(msg)
                    if msg.ack == seq:
                        return True
                elif isinstance(msg, P.Fault):
                    self._take_fault(msg)

    def _trip(self, late: float) -> None:
        self.timing.watchdog_late = late
        self.counters.watchdog_trips += 1
        deadline = self._deadline
        raise LinkLost(f"{self.config.port}: no valid STATE for {(deadline + late) * 1e3:.1f} ms "
                       f"(watchdog deadline {deadline * 1e3:.1f} ms)")

    def _take_state(self, s: P.StateReport) -> None:
        if not self.robot.take(s):
            self.counters.duplicates += 1
            return
        self._waiting_since = None
        if self.supervise:
            self._check_status(s.status)

    def _check_status(self, status: int) -> None:
        if status & P.Status.ESTOP:
            raise DeviceFault("device e-stop engaged")
        if status & (P.Status.HOLDING | P.Status.POWERED_DOWN):
            what = "holding" if status & P.Status.HOLDING else "powered down"
            raise DeviceFault(f"device watchdog fired (no command for "
                              f"{self.device_deadline_ms} ms): servos {what}")
        if not status & P.Status.SERVO_ON:
            raise DeviceFault("device reports servos off while active")

    def _take_fault(self, f: P.Fault) -> None:
        try:
            code = P.FaultCode(f.code).name
        except ValueError:
            code = f"code {f.code}"
        order = self.calibration.wire_order
        joint = order[f.slot] if f.slot < len(order) else f"slot {f.slot}"
        log.warning("hoap2: device fault %s (joint %s, value %d)", code, joint, f.value)
        self.faults.append(f)
