"""The HOAP-2 wire protocol: message types and their fixed little-endian layouts.

One frame body is a 4-byte header and a fixed-size payload (see
``docs/protocol.md`` for the diagrams)::

    u8 version | u8 type | u16 seq | payload ...

framed by :mod:`hoapstack.hal.wire.framing` (COBS, CRC-32, 0x00 delimiter). Each
direction numbers its frames with its own ``seq`` (mod 2^16); a receiver counts
the frames it missed from the gaps. Joint values travel as int32 encoder counts
in the calibration's wire order (:meth:`Calibration.to_counts`). The host sends
one command per 1 ms tick (TARGET when active, HEARTBEAT otherwise) and the
device answers each with one STATE.

Every function here is pure: bytes in, values out, nothing kept between calls.
"""

from __future__ import annotations

import hashlib
import struct
from dataclasses import dataclass
from enum import IntEnum, IntFlag

import numpy as np

from hoapstack.hal.exceptions import HalError
from hoapstack.hal.wire.framing import encode_frame

PROTOCOL_VERSION = 1
N_JOINTS = 21
N_SOLE = 8
HEADER = struct.Struct("<BBH")

# Raw sensor units on the wire: one count (least significant bit) of each field.
FORCE_LSB = 0.01       # sole force [N]
GYRO_LSB = 0.001       # angular velocity [rad/s]
ACCEL_LSB = 0.001      # specific force [m/s^2]


class MsgType(IntEnum):
    """Message types; host -> device are below 0x80, device -> host above."""

    HELLO = 0x01       # host: start a session, say which protocol it speaks
    SERVO = 0x02       # host: servos on/off, watchdog deadline and what to do on it
    TARGET = 0x03      # host: joint position targets [counts]
    HEARTBEAT = 0x04   # host: no new target this tick; hold and report
    ESTOP = 0x05       # host: engage (1) or release (0) the emergency stop
    VERSION = 0x81     # device: answer to HELLO with what the device is
    STATE = 0x82       # device: one sensor report per command
    FAULT = 0x83       # device: something went wrong on the robot side


class Status(IntFlag):
    """Status word of a STATE report."""

    SERVO_ON = 1      # the servos are powered and track targets
    HOLDING = 2       # the device's own watchdog fired: holding the last target
    POWERED_DOWN = 4  # the device's watchdog fired and it cut servo power
    ESTOP = 8         # emergency stop engaged
    LIMIT = 16        # a target outside the device's limits was refused since the last report


class FaultCode(IntEnum):
    """Codes of a FAULT message."""

    WATCHDOG = 1      # no command within the device's deadline
    LIMIT = 2         # a target outside the joint limits (slot = wire slot, value = counts)
    ESTOP = 3         # emergency stop engaged
    BAD_STATE = 4     # a command that the device's state does not allow (e.g. TARGET, servo off)


class OnLoss(IntEnum):
    """What the device does when its watchdog fires."""

    HOLD = 0          # keep the servos on at the last target
    POWER_DOWN = 1    # cut servo power (the robot goes limp)


class ProtocolError(HalError):
    """A frame that passed its CRC but does not make sense (wrong size, unknown type)."""


class VersionError(ProtocolError):
    """A frame of a protocol version this side does not speak.

    Attributes:
        version: the version in the frame.
    """

    def __init__(self, version: int):
        self.version = version
        super().__init__(f"frame of protocol version {version}; this host speaks "
                         f"version {PROTOCOL_VERSION}")


@dataclass(frozen=True, slots=True)
class Hello:
    """Host -> device: start a session (payload ``u16 version, u8 n_joints, u8 0``)."""

    version: int = PROTOCOL_VERSION
    n_joints: int = N_JOINTS


@dataclass(frozen=True, slots=True)
class Servo:
    """Host -> device: servo power and the device's watchdog.

    Attributes:
        on: servos on (True) or off.
        deadline_ms: device watchdog: act when no command arrives for this long [ms];
            0 disables it.
        on_loss: :class:`OnLoss`.
    """

    on: bool
    deadline_ms: int = 20
    on_loss: OnLoss = OnLoss.HOLD


@dataclass(frozen=True, slots=True)
class Target:
    """Host -> device: joint targets, int32 counts in wire order, (21,)."""

    counts: tuple[int, ...]


@dataclass(frozen=True, slots=True)
class Heartbeat:
    """Host -> device: nothing new; keep holding and report state."""


@dataclass(frozen=True, slots=True)
class Estop:
    """Host -> device: engage (True) or release the emergency stop."""

    engage: bool


@dataclass(frozen=True, slots=True)
class Version:
    """Device -> host: answer to HELLO.

    Attributes:
        version: the protocol version the device speaks.
        n_joints: driven joints on the device.
        joint_set: 8-byte hash of the device's wire order (:func:`joint_set_hash`).
        calibration: 8-byte hash of its calibration (:func:`calibration_hash`).
        device: device name, up to 16 bytes of ASCII.
    """

    version: int
    n_joints: int
    joint_set: bytes
    calibration: bytes
    device: str = "hoap2"


@dataclass(frozen=True, slots=True)
class StateReport:
    """Device -> host: one report.

    Attributes:
        t_us: device clock [us] (mod 2^32).
        status: :class:`Status` bits.
        ack: seq of the host command this report answers.
        counts: joint positions, int32 counts in wire order, (21,).
        forces: sole forces, uint16 in units of :data:`FORCE_LSB`, (8,).
        gyro, accel: raw IMU, int16 in :data:`GYRO_LSB` / :data:`ACCEL_LSB`, (3,) each.
    """

    t_us: int
    status: int
    ack: int
    counts: tuple[int, ...]
    forces: tuple[int, ...]
    gyro: tuple[int, ...]
    accel: tuple[int, ...]


@dataclass(frozen=True, slots=True)
class Fault:
    """Device -> host: a fault (``code`` :class:`FaultCode`, wire ``slot``, ``value``)."""

    code: int
    slot: int = 0
    value: int = 0


Message = Hello | Servo | Target | Heartbeat | Estop | Version | StateReport | Fault

_LAYOUT = {
    MsgType.HELLO: struct.Struct("<HBx"),
    MsgType.SERVO: struct.Struct("<BBH"),
    MsgType.TARGET: struct.Struct(f"<{N_JOINTS}i"),
    MsgType.HEARTBEAT: struct.Struct("<"),
    MsgType.ESTOP: struct.Struct("<B"),
    MsgType.VERSION: struct.Struct("<HBx8s8s16s"),
    MsgType.STATE: struct.Struct(f"<IHH{N_JOINTS}i{N_SOLE}H3h3h"),
    MsgType.FAULT: struct.Struct("<HHi"),
}
_TYPE_OF = {Hello: MsgType.HELLO, Servo: MsgType.SERVO, Target: MsgType.TARGET,
            Heartbeat: MsgType.HEARTBEAT, Estop: MsgType.ESTOP, Version: MsgType.VERSION,
            StateReport: MsgType.STATE, Fault: MsgType.FAULT}
PAYLOAD_SIZE = {t: s.size for t, s in _LAYOUT.items()}


def _fields(msg: Message) -> tuple:
    if isinstance(msg, Hello):
        return msg.version, msg.n_joints
    if isinstance(msg, Servo):
        return int(msg.on), int(msg.on_loss), msg.deadline_ms
    if isinstance(msg, Target):
        return tuple(msg.counts)
    if isinstance(msg, Heartbeat):
        return ()
    if isinstance(msg, Estop):
        return (int(msg.engage),)
    if isinstance(msg, Version):
        return (msg.version, msg.n_joints, msg.joint_set, msg.calibration,
                msg.device.encode("ascii"))
    if isinstance(msg, StateReport):
        return (msg.t_us, msg.status, msg.ack, *msg.counts, *msg.forces, *msg.gyro, *msg.accel)
    return msg.code, msg.slot, msg.value


def encode_body(msg: Message, seq: int, version: int = PROTOCOL_VERSION) -> bytes:
    """The frame body of ``msg``: header + payload (no framing)."""
    kind = _TYPE_OF[type(msg)]
    try:
        payload = _LAYOUT[kind].pack(*_fields(msg))
    except struct.error as err:
        raise ProtocolError(f"cannot encode {type(msg).__name__}: {err}") from err
    return HEADER.pack(version, kind, seq & 0xFFFF) + payload


def encode(msg: Message, seq: int, version: int = PROTOCOL_VERSION) -> bytes:
    """Wire bytes of ``msg`` with sequence number ``seq``: body, CRC, COBS, delimiter."""
    return encode_frame(encode_body(msg, seq, version))


def decode_body(body: bytes) -> tuple[int, Message]:
    """``(seq, message)`` of a checked frame body.

    Raises:
        VersionError: the header names another protocol version.
        ProtocolError: an unknown type or a payload of the wrong size.
    """
    if len(body) < HEADER.size:
        raise ProtocolError(f"frame of {len(body)} bytes has no header")
    version, kind, seq = HEADER.unpack_from(body)
    if version != PROTOCOL_VERSION:
        raise VersionError(version)
    try:
        kind = MsgType(kind)
    except ValueError:
        raise ProtocolError(f"unknown message type 0x{kind:02x}") from None
    layout = _LAYOUT[kind]
    if len(body) - HEADER.size != layout.size:
        raise ProtocolError(f"{kind.name} payload of {len(body) - HEADER.size} bytes; "
                            f"expected {layout.size}")
    v = layout.unpack_from(body, HEADER.size)
    return seq, _build(kind, v)


def _build(kind: MsgType, v: tuple) -> Message:
    if kind is MsgType.STATE:
        n, m = 3 + N_JOINTS, 3 + N_JOINTS + N_SOLE
        return StateReport(v[0], v[1], v[2], v[3:n], v[n:m], v[m:m + 3], v[m + 3:m + 6])
    if kind is MsgType.TARGET:
        return Target(v)
    if kind is MsgType.HELLO:
        return Hello(v[0], v[1])
    if kind is MsgType.SERVO:
        if v[0] > 1 or v[1] > 1:
            raise ProtocolError(f"SERVO with on={v[0]}, on_loss={v[1]}; each must be 0 or 1")
        return Servo(bool(v[0]), v[2], OnLoss(v[1]))
    if kind is MsgType.HEARTBEAT:
        return Heartbeat()
    if kind is MsgType.ESTOP:
        return Estop(bool(v[0]))
    if kind is MsgType.VERSION:
        device = v[4].rstrip(b"\x00").decode("ascii", errors="replace")
        return Version(v[0], v[1], v[2], v[3], device)
    return Fault(*v)


def seq_gap(previous: int | None, seq: int) -> int:
    """Frames missed between ``previous`` and ``seq`` (mod 2^16); 0 when in order.

    A repeated or older seq (a duplicate) also gives 0.
    """
    if previous is None:
        return 0
    d = (seq - previous) & 0xFFFF
    return d - 1 if 0 < d < 0x8000 else 0


def joint_set_hash(wire_order: tuple[str, ...] | list[str]) -> bytes:
    """8 bytes identifying the joints and their order on the wire (SHA-256 prefix)."""
    return hashlib.sha256("\n".join(wire_order).encode()).digest()[:8]


def calibration_hash(calibration) -> bytes:
    """8 bytes identifying what maps angles to counts: resolution, order, signs, offsets.

    Servo gains and postures are left out: they do not change what a count means.
    """
    idx = calibration.wire_index
    text = "|".join([repr(float(calibration.counts_per_degree)), *calibration.wire_order,
                     *(str(int(s)) for s in calibration.sign[idx]),
                     *(str(int(o)) for o in calibration.offset_counts[idx])])
    return hashlib.sha256(text.encode()).digest()[:8]


def clip_int16(x: np.ndarray) -> np.ndarray:
    """Round and saturate to int16 (a raw IMU reading)."""
    return np.clip(np.rint(x), -32768, 32767).astype(np.int64)


def clip_uint16(x: np.ndarray) -> np.ndarray:
    """Round and saturate to uint16 (a raw force reading)."""
    return np.clip(np.rint(x), 0, 65535).astype(np.int64)
