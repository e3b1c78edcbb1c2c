"""The robot side of the protocol: what an emulated HOAP-2 does with each message.

:class:`Firmware` is the device firmware's state machine, free of any I/O: it
takes a received ``(seq, message)`` and returns the messages to answer with.

- HELLO starts a session and is answered with VERSION; the servos keep their
  state (a host reconnecting after a cable fault finds the robot holding).
- SERVO on/off powers the plant; on, it holds the measured posture until a
  TARGET arrives, and arms the device watchdog with the given deadline.
- TARGET moves the plant one tick toward the counts, after checking each
  against the device's own limits (a target outside them is refused, the
  previous one kept, and a FAULT LIMIT sent).
- HEARTBEAT ticks the plant holding the current target.
- ESTOP engages (servos off until released) or releases the stop; each engaging frame's
  receipt time is kept in ``estop_times`` (the host's latency is measured against it).
- A command repeating the last seq is a retry: the last answer is sent again,
  the plant does not tick twice.
- The watchdog: no command for ``deadline_ms`` while powered latches HOLDING
  (or POWERED_DOWN) until the next SERVO on, and sends FAULT WATCHDOG.
"""

from __future__ import annotations

import numpy as np

from hoapstack.calibration import Calibration
from hoapstack.hal.emulator.plants import PlantReading
from hoapstack.hal.wire import protocol as P
from hoapstack.model import Hoap2Model


class Firmware:
    """Firmware of an emulated HOAP-2 around a plant (kinematic or DART).

    Args:
        plant: has ``servo(on)``, ``tick(q_target | None) -> PlantReading``, ``reading()``.
        model: the robot model (limits).
        calibration: the device's calibration (the counts it speaks).
        name: device name reported in VERSION.
    """

    def __init__(self, plant, model: Hoap2Model, calibration: Calibration, name: str = "hoap2-emu"):
        self.plant, self.calibration, self.name = plant, calibration, name
        lo, hi = calibration.to_counts(model.lower), calibration.to_counts(model.upper)
        self.count_lo, self.count_hi = np.minimum(lo, hi), np.maximum(lo, hi)
        self.session = False
        self.servo_on = False
        self.status = 0
        self.estop = False
        self.deadline_ms = 0
        self.on_loss = P.OnLoss.HOLD
        self.target: np.ndarray | None = None  # [rad], model order
        self.last_seq: int | None = None
        self.last_reply: list[P.Message] = []
        self.last_command_t: float | None = None
        self.reading: PlantReading = plant.reading()
        self.limit_faults = 0
        self.ticks = 0
        self.estop_times: list[float] = []  # receipt of each engaging ESTOP [s, the caller's clock]

    def version(self, version: int = P.PROTOCOL_VERSION) -> P.Version:
        return P.Version(version, len(self.calibration.wire_order),
                         P.joint_set_hash(self.calibration.wire_order),
                         P.calibration_hash(self.calibration), self.name)

    def handle(self, seq: int, msg: P.Message, now: float) -> list[P.Message]:
        """Act on one received message at wall time ``now`` [s]; returns the answers."""
        if isinstance(msg, P.Hello):
            self._start_session()
            return [self.version()]
        if not self.session:
            return [P.Fault(P.FaultCode.BAD_STATE)]
        if seq == self.last_seq:  # a retry: answer again, do not act twice
            return self.last_reply
        self.last_seq = seq
        self.last_command_t = now
        if isinstance(msg, P.Estop) and msg.engage:
            self.estop_times.append(now)
        replies = self._act(msg)
        replies.append(self.state(seq))
        self.last_reply = replies
        return replies

    def _act(self, msg: P.Message) -> list[P.Message]:
        out: list[P.Message] = []
        if isinstance(msg, P.Servo):
            if msg.on and self.estop:
                out.append(P.Fault(P.FaultCode.ESTOP))
            else:
                self._power(msg.on)
                self.deadline_ms, self.on_loss = msg.deadline_ms, msg.on_loss
                self.status &= ~(P.Status.HOLDING | P.Status.POWERED_DOWN)
            self._tick(None)
        elif isinstance(msg, P.Target):
            if not self.servo_on or self.status & (P.Status.HOLDING | P.Status.POWERED_DOWN):
                out.append(P.Fault(P.FaultCode.BAD_STATE))
            else:
                out += self._accept(np.asarray(msg.counts, dtype=np.int64))
            self._tick(self.target)
        elif isinstance(msg, P.Heartbeat):
            self._tick(self.target)
        elif isinstance(msg, P.Estop):
            self.estop = msg.engage
            if msg.engage:
                self._power(False)
                self.status |= P.Status.ESTOP
            else:
                self.status &= ~P.Status.ESTOP
            self._tick(None)
        return out

    def _accept(self, counts: np.ndarray) -> list[P.Message]:
        bad = np.flatnonzero((counts < self.count_lo) | (counts > self.count_hi))
        if bad.size:
            self.limit_faults += 1
            self.status |= P.Status.LIMIT
            k = int(bad[0])
            return [P.Fault(P.FaultCode.LIMIT, k, int(counts[k]))]
        self.target = self.calibration.from_counts(counts)
        return []

    def _tick(self, target: np.ndarray | None) -> None:
        self.reading = self.plant.tick(target if self.servo_on else None)
        self.ticks += 1

    def free_tick(self) -> None:
        """Advance the plant without a command (the device's own clock while the host is away)."""
        self._tick(self.target)

    def check_watchdog(self, now: float) -> list[P.Message]:
        """Fire the device watchdog when the host has been silent too long."""
        if (not self.servo_on or not self.deadline_ms or self.last_command_t is None
                or self.status & (P.Status.HOLDING | P.Status.POWERED_DOWN)):
            return []
        if (now - self.last_command_t) * 1e3 < self.deadline_ms:
            return []
        if self.on_loss is P.OnLoss.HOLD:
            self.status |= P.Status.HOLDING
        else:
            self.status |= P.Status.POWERED_DOWN
            self._power(False)
        return [P.Fault(P.FaultCode.WATCHDOG)]

    @property
    def holding(self) -> bool:
        return bool(self.servo_on and self.status & P.Status.HOLDING)

    def state(self, ack: int) -> P.StateReport:
        r = self.reading
        counts = self.calibration.to_counts(r.q)
        status = self.status | (P.Status.SERVO_ON if self.servo_on else 0)
        self.status &= ~P.Status.LIMIT  # reported once
        t_us = int(round(r.t * 1e6)) & 0xFFFFFFFF
        return P.StateReport(t_us, int(status), ack, tuple(counts.tolist()),
                       tuple(P.clip_uint16(r.forces / P.FORCE_LSB).tolist()),
                       tuple(P.clip_int16(r.gyro / P.GYRO_LSB).tolist()),
                       tuple(P.clip_int16(r.accel / P.ACCEL_LSB).tolist()))

    def _power(self, on: bool) -> None:
        if on and not self.servo_on:
            self.target = np.array(self.reading.q)  # hold where the robot is
        self.servo_on = on
        self.plant.servo(on)

    def _start_session(self) -> None:
        # the servos keep what they were doing: a host that reconnects after a cable
        # fault finds the robot holding, and takes over with SERVO on
        self.session = True
        self.last_seq = None
        self.last_reply = []
        self.last_command_t = None
