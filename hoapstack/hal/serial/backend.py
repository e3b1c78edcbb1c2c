"""The real HOAP-2 behind the backend contract, over a serial link (pyserial).

Example::

    backend = SerialBackend(Hoap2Model(), port="/dev/ttyUSB0", baud=3_000_000)
    with backend:                    # configure: open the port, handshake, check the device
        backend.activate()           # servos on, holding the measured posture
        for _ in range(1000):
            frame = backend.read()
            backend.write(controller.tick(frame, reference))
            backend.step()           # one TARGET out, one STATE in

Each tick sends one command (TARGET when active, HEARTBEAT otherwise) and waits
for the STATE that answers it (its ``ack`` equals the command's seq). An answer
that does not come within ``timeout`` is asked for again with the same seq (the
device answers a repeat without acting twice), at most ``retries`` times; then
the tick ends with stale data. The watchdog: when a command has gone
``deadline`` seconds without any valid STATE arriving, the backend enters
ERROR and holds (or powers down) the servos as configured, and the device's
own watchdog does the same on its side. (The clock starts at the oldest
unanswered command, so a stall of the host's own loop is not taken for a dead
link; the device's watchdog covers that one.) Joint values cross the wire as
counts (:mod:`hoapstack.calibration`): a target is clamped by the base class
and checked again in counts here, so no count outside the joint limits is
ever sent.
"""

from __future__ import annotations

import logging
import time

import numpy as np

from hoapstack.calibration import load_calibration
from hoapstack.hal.backend import Backend
from hoapstack.hal.exceptions import HalError
from hoapstack.hal.lifecycle import State
from hoapstack.hal.serial.config import SerialConfig
from hoapstack.hal.serial.rt import LoopStats, RtReport, apply_rt
from hoapstack.hal.serial.session import DeviceMismatch, check_device, handshake
from hoapstack.hal.serial.state import DeviceState
from hoapstack.hal.types import Health, JointCommand, SensorFrame
from hoapstack.hal.wire import protocol as P
from hoapstack.hal.wire.link import Link, LinkCounters, LinkLost, SerialPort
from hoapstack.model import Hoap2Model

log = logging.getLogger(__name__)
ON_LOSS = {"hold": P.OnLoss.HOLD, "power_down": P.OnLoss.POWER_DOWN}


class DeviceFault(HalError):
    """The device reported a fault or a state that stops control (e-stop, its watchdog)."""


class SerialBackend(Backend):
    """HOAP-2 over a serial link (settings: :class:`~hoapstack.hal.serial.config.SerialConfig`).

    Args:
        model: the nominal model (names, limits); loaded when None.
        config: the serial settings (``port`` is required).
        **fields: SerialConfig fields overriding ``config`` (e.g. ``port="/dev/ttyUSB0"``).
    """

    name = "hoap2"
    config_class = SerialConfig
    config: SerialConfig

    def __init__(self, model: Hoap2Model | None = None, config: SerialConfig | None = None,
                 **fields):
        if config is None:
            config = SerialConfig(**fields)  # validates the port before anything else
            fields = {}
        super().__init__(model, config, **fields)
        cfg, model = self.config, self.model
        self.port, self.baud = cfg.port, cfg.baud
        self.calibration = cfg.calibration or load_calibration(model.joint_names)
        self.deadline, self.timeout, self.retries = cfg.deadline, cfg.timeout, cfg.retries
        self.on_loss = ON_LOSS[cfg.on_loss]
        self.device_deadline_ms = int(round(cfg.device_watchdog * 1000))
        self.handshake_timeout, self.pace, self.rt = cfg.handshake_timeout, cfg.realtime, cfg.rt
        self.counters = LinkCounters()
        self._logged: dict[str, int] = {}
        self.loop = LoopStats(self.dt)
        self.rt_report: RtReport | None = None
        self.device: P.Version | None = None
        self.watchdog_late: float | None = None  # detection time past the deadline [s]
        self.count_clips = 0
        self.late_ticks = 0  # paced ticks whose work overran the 1 ms period
        self.round_trips = np.zeros(65536)  # ring of send -> answer times [s]
        self.n_round_trips = 0
        self._link: Link | None = None
        self._sessions = 0
        lo = self.calibration.to_counts(model.lower)
        hi = self.calibration.to_counts(model.upper)
        self._count_lo, self._count_hi = np.minimum(lo, hi), np.maximum(lo, hi)
        self._dev = DeviceState(self.calibration)
        self._forget_state()

    # -- lifecycle hooks -----------------------------------------------------------
    def _on_configure(self) -> None:
        if self.rt is not None and self.rt_report is None:
            self.rt_report = apply_rt(self.rt)
        self._forget_state()
        self._link = Link(SerialPort(self.port, self.baud), counters=self.counters)
        self._link.port.flush_input()
        self.device = handshake(self._link, self.port, self.retries + 1, self.handshake_timeout)
        check_device(self.device, self.calibration, self.port)
        self._exchange(P.Heartbeat(), slow=True)
        if self._dev.report is None:
            raise LinkLost(f"{self.port}: no STATE after the handshake")
        if self._sessions:
            self.counters.reconnects += 1
        self._sessions += 1
        self._tick_start = time.monotonic()

    def _on_activate(self) -> None:
        if self.device is None:
            raise DeviceMismatch("activate without a checked device")
        self._pending = self._dev.report.counts
        self._command(P.Servo(True, self.device_deadline_ms, self.on_loss), P.Status.SERVO_ON)
        self._supervise = True  # from now on a report of servos off or holding is a fault

    def _on_deactivate(self) -> None:
        self._supervise = False
        self._command(P.Servo(False, self.device_deadline_ms, self.on_loss), None)
        self._pending = None

    def _on_error(self, reason: str) -> None:
        controlling, self._supervise = self._supervise, False
        if not controlling or self._link is None:  # servos were never ours: nothing to make safe
            log.error("hoap2: %s", reason)
            return
        log.error("hoap2: %s; servos %s", reason,
                  "held" if self.on_loss is P.OnLoss.HOLD else "powered down")
        msg = P.Heartbeat() if self.on_loss is P.OnLoss.HOLD else P.Servo(False, 0, self.on_loss)
        try:  # best effort: the device's own watchdog does the same if this is lost
            self._link.send(msg)
        except LinkLost:
            pass

    def _on_reset(self) -> None:
        self._close_link()

    def _on_close(self) -> None:
        log.info("hoap2: closing; link %s", self.counters.as_dict())
        self._close_link()

    def reconnect(self, attempts: int = 20, wait: float = 0.05) -> None:
        """Leave ERROR and configure again, retrying while the device comes back [s]."""
        if self.state is State.ERROR:
            self.reset()
        for attempt in range(attempts):
            try:
                self.configure()
                return
            except (LinkLost, P.ProtocolError):
                if attempt == attempts - 1:
                    raise
                self.reset()
                time.sleep(wait)

    @property
    def device_status(self) -> P.Status:
        """Status bits of the latest STATE (servo on, holding, e-stop, ...)."""
        return self._dev.status

    def estop(self) -> None:
        """Engage the device's emergency stop (servos off) and enter ERROR."""
        self._supervise = False
        if self._link is not None:
            try:
                self._exchange(P.Estop(True), slow=True)
            except LinkLost:  # the device's own watchdog stops it anyway
                pass
        self.fault("e-stop engaged by the host")

    def release_estop(self) -> None:
        """Release the device's emergency stop (configured, not active)."""
        self._require("release the e-stop", (State.INACTIVE,))
        self._command(P.Estop(False), None)

    # -- the loop ------------------------------------------------------------------
    def _read(self) -> SensorFrame:
        dev = self._dev
        health = Health.OK
        if not dev.fresh:
            health |= Health.STALE
        if self.counters.seq_gaps != self._seen_gaps:
            health |= Health.DROPPED
        if self.counters.errors != self._seen_errors:
            health |= Health.LINK_ERROR
        if self._late:
            health |= Health.LATE
        if dev.status & P.Status.ESTOP:
            health |= Health.ESTOP
        if self.state is State.ERROR:
            health |= Health.FAULT
        dev.fresh = False
        self._seen_gaps, self._seen_errors = self.counters.seq_gaps, self.counters.errors
        forces, gyro, accel = dev.sensors()
        return SensorFrame(dev.t, dev.q, dev.dq, forces, gyro, accel, health,
                           link=self.counters.as_dict())

    def _write(self, command: JointCommand) -> None:
        counts = self.calibration.to_counts(command.q_target)
        safe = np.clip(counts, self._count_lo, self._count_hi)
        clipped = int(np.count_nonzero(safe != counts))
        if clipped:  # the base clamp should make this impossible: count it, never send it
            self.count_clips += clipped
            log.warning("hoap2: %d targets outside the limits in counts, clipped", clipped)
        self._pending = tuple(safe.tolist())

    def _step(self) -> None:
        if self.state is State.ERROR or self._link is None:
            return
        active = self.state is State.ACTIVE and self._pending is not None
        self._exchange(P.Target(self._pending) if active else P.Heartbeat())
        done = time.monotonic()
        self.loop.record(self._tick_start, done)
        self._late = self.pace and done - self._tick_start > self.dt
        self.late_ticks += self._late
        if self.loop.ticks % 1000 == 0:
            self._log_link()
        if self.pace:
            nxt = self._tick_start + self.dt
            _sleep_until(nxt)
            # keep the 1 ms grid; an overrun by more than half a period restarts it now
            # rather than running short ticks to catch up
            now = time.monotonic()
            self._tick_start = now if now - nxt > 0.5 * self.dt else nxt
        else:
            self._tick_start = done

    # -- the exchange --------------------------------------------------------------
    def _exchange(self, msg: P.Message, slow: bool = False) -> None:
        """Send ``msg`` and wait for the STATE answering it (retries, watchdog).

        ``slow``: a session command (SERVO, the first HEARTBEAT), which the device
        may take longer to act on than a tick; it waits ``handshake_timeout`` per
        try and is judged by that rather than the tick's watchdog deadline.
        """
        timeout = self.handshake_timeout if slow else self.timeout
        self._deadline_now = max(self.deadline, timeout * (self.retries + 1)) if slow \
            else self.deadline
        link = self._link
        seq = None
        for attempt in range(self.retries + 1):
            seq = link.send(msg, seq)
            if attempt:
                self.counters.retries += 1
            sent = time.monotonic()
            if self._waiting_since is None:
                self._waiting_since = sent  # the watchdog runs from the oldest unanswered command
            if self._await(seq, sent + timeout):
                self._record_round_trip(time.monotonic() - sent)
                return
            self.counters.timeouts += 1
        log.debug("hoap2: no answer to seq %d after %d tries", seq, self.retries + 1)

    def _await(self, seq: int, until: float) -> bool:
        """Receive until the STATE acking ``seq`` arrives (True) or ``until`` passes."""
        link = self._link
        while True:
            now = time.monotonic()
            if self._waiting_since is None:  # an older report came in: ``seq`` still waits
                self._waiting_since = now
            watchdog = self._waiting_since + self._deadline_now
            if now >= watchdog:
                self._trip(now - watchdog)
            if now >= until:
                return False
            for _, msg in link.poll(min(until, watchdog) - now):
                if isinstance(msg, P.StateReport):
                    self._take_state(msg)
                    if msg.ack == seq:
                        return True
                elif isinstance(msg, P.Fault):
                    self._take_fault(msg)

    def _trip(self, late: float) -> None:
        self.watchdog_late = late
        self.counters.watchdog_trips += 1
        deadline = self._deadline_now
        raise LinkLost(f"{self.port}: no valid STATE for {(deadline + late) * 1e3:.1f} ms "
                       f"(watchdog deadline {deadline * 1e3:.1f} ms)")

    def _take_state(self, s: P.StateReport) -> None:
        if not self._dev.take(s):
            self.counters.duplicates += 1
            return
        self._waiting_since = None
        if self._supervise:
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
        joint = self.calibration.wire_order[f.slot] if f.slot < len(
            self.calibration.wire_order) else f"slot {f.slot}"
        log.warning("hoap2: device fault %s (joint %s, value %d)", code, joint, f.value)
        self.device_faults.append(f)

    def _command(self, msg: P.Message, expect: P.Status | None) -> None:
        self._exchange(msg, slow=True)
        if expect is not None and not self._dev.status & expect:
            if self._dev.status & P.Status.ESTOP:
                raise DeviceFault("device e-stop engaged: release it (release_estop) first")
            raise DeviceFault(f"device did not confirm {type(msg).__name__} "
                              f"(status 0x{int(self._dev.status):02x})")

    # -- helpers -------------------------------------------------------------------
    def _log_link(self) -> None:
        """Once a second: log what went wrong on the link since the last time, if anything."""
        now = self.counters.as_dict()
        grew = {k: v - self._logged.get(k, 0) for k, v in now.items()
                if k != "frames" and v != self._logged.get(k, 0)}
        if grew:
            log.warning("hoap2: link in the last %d ticks: %s", 1000,
                        ", ".join(f"+{v} {k}" for k, v in grew.items()))
        self._logged = now

    def _record_round_trip(self, rtt: float) -> None:
        self.round_trips[self.n_round_trips % len(self.round_trips)] = rtt
        self.n_round_trips += 1

    def round_trip_samples(self) -> np.ndarray:
        """The kept send -> answer times [s]."""
        return self.round_trips[:min(self.n_round_trips, len(self.round_trips))].copy()

    def _forget_state(self) -> None:
        self._dev.reset()
        self._pending: tuple[int, ...] | None = None
        self._seen_gaps = self._seen_errors = 0
        self._supervise = False
        self._late = False
        self._waiting_since: float | None = None
        self._deadline_now = self.deadline
        self._tick_start = time.monotonic()
        self.device_faults: list[P.Fault] = []

    def _close_link(self) -> None:
        if self._link is not None:
            self._link.close()
            self._link = None


def _sleep_until(t: float) -> None:
    """Sleep to about 0.2 ms before ``t`` [s, monotonic], then spin (sleep is coarse)."""
    left = t - time.monotonic()
    if left > 3e-4:
        time.sleep(left - 2e-4)
    while time.monotonic() < t:
        pass
