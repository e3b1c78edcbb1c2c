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
for the STATE that answers it, with retries and a watchdog
(:mod:`hoapstack.hal.serial.session`). When the watchdog trips, the backend
enters ERROR and holds (or powers down) the servos as configured, and the
device's own watchdog does the same on its side. Joint values cross the wire as
counts (:mod:`hoapstack.calibration`): a target is clamped by the base class
and checked again in counts here, so no count outside the joint limits is
ever sent.

What a session creates (the link, the checked device, the latest report, the
pending target) lives in its :class:`~hoapstack.hal.serial.session.Session`;
the backend keeps what outlives one: the link ``counters``, the ``loop``
statistics, the link ``timing`` (round trips, ``watchdog_late``), the
``late_ticks`` and ``count_clips`` tallies and the ``rt_report``.
"""

from __future__ import annotations

import logging
import time
from typing import Any

import numpy as np

from hoapstack.calibration import load_calibration
from hoapstack.hal.backend import Backend
from hoapstack.hal.capabilities import Paced, PositionOnly
from hoapstack.hal.config import check_fields
from hoapstack.hal.exceptions import HalError
from hoapstack.hal.lifecycle import State
from hoapstack.hal.serial.config import SerialConfig
from hoapstack.hal.serial.rt import RtReport, apply_rt
from hoapstack.hal.serial.session import Session
from hoapstack.hal.serial.timing import LinkTiming, LoopStats
from hoapstack.hal.types import Health, JointCommand, SensorFrame
from hoapstack.hal.wire import protocol as P
from hoapstack.hal.wire.link import LinkCounters, LinkLost
from hoapstack.model import Hoap2Model

log = logging.getLogger(__name__)
ON_LOSS = {"hold": P.OnLoss.HOLD, "power_down": P.OnLoss.POWER_DOWN}


class SerialBackend(Backend, Paced, PositionOnly):
    """HOAP-2 over a serial link (settings: :class:`~hoapstack.hal.serial.config.SerialConfig`).

    Args:
        model: the nominal model (names, limits); loaded when None.
        config: the serial settings (``port`` is required).
        **fields: SerialConfig fields overriding ``config`` (e.g. ``port="/dev/ttyUSB0"``).

    Attributes:
        calibration: maps angles to the counts on the wire.
        session: the current (or last, once closed) session; None before the first.
        counters: link health over the backend's life (kept across reconnects).
        loop: period and execution time of the ticks.
        timing: round trips of the answered commands and the watchdog's reaction.
        rt_report: what the real-time options got, once configured with some.
        count_clips: targets clipped in counts (the base clamp should leave none).
        late_ticks: paced ticks whose work overran the 1 ms period.
    """

    name = "hoap2"
    config_class = SerialConfig
    config: SerialConfig

    def __init__(self, model: Hoap2Model | None = None, config: SerialConfig | None = None,
                 **fields: Any):
        if config is None:  # SerialConfig has no default port: build it from the fields
            check_fields(SerialConfig, fields, self.name)
            config, fields = SerialConfig(**fields), {}
        super().__init__(model, config, **fields)
        self.calibration = self.config.calibration or load_calibration(self.model.joint_names)
        lo = self.calibration.to_counts(self.model.lower)
        hi = self.calibration.to_counts(self.model.upper)
        self._count_lo, self._count_hi = np.minimum(lo, hi), np.maximum(lo, hi)
        self.session: Session | None = None
        self.counters = LinkCounters()
        self.loop = LoopStats(self.dt)
        self.timing = LinkTiming()
        self.rt_report: RtReport | None = None
        self.count_clips = 0
        self.late_ticks = 0
        self._sessions = 0
        self._logged: dict[str, int] = {}  # the counters at the last link log
        self._pace_to: float | None = None  # the deadline _pace sleeps to [s, monotonic]

    # -- what the last session saw ---------------------------------------------------
    @property
    def device(self) -> P.Version | None:
        """What the device said it is in the last session (None before one)."""
        return self.session.device if self.session is not None else None

    @property
    def device_status(self) -> P.Status:
        """Status bits of the latest STATE (servo on, holding, e-stop, ...)."""
        return self.session.robot.status if self.session is not None else P.Status(0)

    @property
    def device_faults(self) -> list[P.Fault]:
        """FAULT messages the device sent in the last session."""
        return self.session.faults if self.session is not None else []

    @property
    def watchdog_late(self) -> float | None:
        """How long past its deadline the watchdog noticed the last dead link [s]."""
        return self.timing.watchdog_late

    @property
    def on_loss(self) -> P.OnLoss:
        """What the servos do on a fault, as the device is told."""
        return ON_LOSS[self.config.on_loss]

    # -- lifecycle hooks -----------------------------------------------------------
    def _on_configure(self) -> None:
        rt = self.config.rt
        if rt is not None and self.rt_report is None:
            self.rt_report = apply_rt(rt)
        self.session = None
        self.session = s = Session.open(self.config, self.calibration, self.counters,
                                        self.timing)
        s.exchange(P.Heartbeat(), slow=True)
        if s.robot.report is None:
            raise LinkLost(f"{self.config.port}: no STATE after the handshake")
        if self._sessions:
            self.counters.reconnects += 1
        self._sessions += 1
        s.tick_start = time.monotonic()

    def _on_activate(self) -> None:
        s = self._open_session("activate")
        report = s.robot.report
        s.pending = report.counts if report is not None else None
        s.command(P.Servo(True, s.device_deadline_ms, self.on_loss), P.Status.SERVO_ON)
        s.supervise = True  # from now on a report of servos off or holding is a fault

    def _on_deactivate(self) -> None:
        s = self._open_session("deactivate")
        s.supervise = False
        s.command(P.Servo(False, s.device_deadline_ms, self.on_loss), None)
        s.pending = None

    def _on_error(self, reason: str) -> None:
        s = self.session
        controlling = s is not None and s.supervise and not s.closed
        if s is None or not controlling:  # servos were never ours: nothing to make safe
            log.error("hoap2: %s", reason)
            return
        s.supervise = False
        hold = self.on_loss is P.OnLoss.HOLD
        log.error("hoap2: %s; servos %s", reason, "held" if hold else "powered down")
        msg = P.Heartbeat() if hold else P.Servo(False, 0, self.on_loss)
        try:  # best effort: the device's own watchdog does the same if this is lost
            s.link.send(msg)
        except LinkLost:
            pass

    def _on_reset(self) -> None:
        self._close_session()

    def _on_close(self) -> None:
        log.info("hoap2: closing; link %s", self.counters.as_dict())
        self._close_session()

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

    def late_tick_count(self) -> int:
        """Paced ticks whose work overran the 1 ms period."""
        return int(self.late_ticks)

    def feed_forward_lead(self) -> float:
        """k_d/k_p of the servos [s] (``SerialConfig.feed_forward_lead``): the wire carries
        positions only, ``_write`` drops ``dq_ff``."""
        return float(self.config.feed_forward_lead)

    def _on_estop(self, hold: JointCommand) -> None:
        """The device's ESTOP frame (it switches the servos off until the stop is released
        at the robot: ``release_estop``); from here on the ticks send HEARTBEAT, and a report
        of the stop is no fault. A lost link raises: the backend faults, and the device's
        own watchdog stops it anyway."""
        s = self._open_session("e-stop")
        s.supervise, s.pending = False, None
        s.exchange(P.Estop(True), slow=True)
        log.warning("hoap2: e-stop engaged (%s): device ESTOP sent", self.estopped)

    def release_estop(self) -> None:
        """Release the device's emergency stop (configured, not active)."""
        self._require("release the e-stop", (State.INACTIVE,))
        self._open_session("release the e-stop").command(P.Estop(False), None)

    # -- the loop ------------------------------------------------------------------
    def _read(self) -> SensorFrame:
        s = self._open_session("read")
        robot, counters = s.robot, self.counters
        health = Health.OK
        if not robot.fresh:
            health |= Health.STALE
        if counters.seq_gaps != s.seen_gaps:
            health |= Health.DROPPED
        if counters.errors != s.seen_errors:
            health |= Health.LINK_ERROR
        if s.late:
            health |= Health.LATE
        if robot.status & P.Status.ESTOP:
            health |= Health.ESTOP
        if self.state is State.ERROR:
            health |= Health.FAULT
        robot.fresh = False
        s.seen_gaps, s.seen_errors = counters.seq_gaps, counters.errors
        forces, gyro, accel = robot.sensors()
        return SensorFrame(robot.t, robot.q, robot.dq, forces, gyro, accel, health,
                           link=counters.as_dict())

    def _write(self, command: JointCommand) -> None:
        counts = self.calibration.to_counts(command.q_target)
        safe = np.clip(counts, self._count_lo, self._count_hi)
        clipped = int(np.count_nonzero(safe != counts))
        if clipped:  # the base clamp should make this impossible: count it, never send it
            self.count_clips += clipped
            log.warning("hoap2: %d targets outside the limits in counts, clipped", clipped)
        self._open_session("write").pending = tuple(safe.tolist())

    def _step(self) -> None:
        s = self.session
        if self.state is State.ERROR or s is None or s.closed:
            return
        pending = s.pending if self.state is State.ACTIVE and self.estopped is None else None
        s.exchange(P.Target(pending) if pending is not None else P.Heartbeat())
        done = time.monotonic()
        self.loop.record(s.tick_start, done)
        pace = self.config.realtime
        s.late = pace and done - s.tick_start > self.dt
        self.late_ticks += s.late
        if self.loop.ticks % 1000 == 0:
            self._log_link()
        if pace:
            self._pace_to = s.tick_start + self.dt
        else:
            s.tick_start = done

    def _pace(self) -> None:
        """Sleep to the next tick of the 1 ms grid (``realtime``), outside the lock."""
        nxt, self._pace_to = self._pace_to, None
        s = self.session
        if nxt is None or s is None:
            return
        _sleep_until(nxt)
        # keep the 1 ms grid; an overrun by more than half a period restarts it now
        # rather than running short ticks to catch up
        now = time.monotonic()
        s.tick_start = now if now - nxt > 0.5 * self.dt else nxt

    # -- helpers -------------------------------------------------------------------
    def _open_session(self, operation: str) -> Session:
        """The session a configured backend has; a clear error when there is none."""
        s = self.session
        if s is None or s.closed:
            raise HalError(f"cannot {operation}: no session with a checked device "
                           "(configure first)")
        return s

    def _log_link(self) -> None:
        """Once a second: log what went wrong on the link since the last time, if anything."""
        now = self.counters.as_dict()
        grew = {k: v - self._logged.get(k, 0) for k, v in now.items()
                if k != "frames" and v != self._logged.get(k, 0)}
        if grew:
            log.warning("hoap2: link in the last %d ticks: %s", 1000,
                        ", ".join(f"+{v} {k}" for k, v in grew.items()))
        self._logged = now

    def _close_session(self) -> None:
        if self.session is not None:
            self.session.close()


def _sleep_until(t: float) -> None:
    """Sleep to about 0.2 ms before ``t`` [s, monotonic], then spin (sleep is coarse)."""
    left = t - time.monotonic()
    if left > 3e-4:
        time.sleep(left - 2e-4)
    while time.monotonic() < t:
        pass
