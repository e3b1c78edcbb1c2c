"""The recording's own message types: the 1 kHz tick channels and the command receipt.

They are :class:`~hoapstack.deploy.schema.Message` subclasses like the wire types, so the
``ros2msg`` definition in the MCAP schema record and the CDR bytes come from one field
list. The tick types have only fixed-size fields after the header, so their layout is
constant for a given robot id: :class:`FastEncoder` packs one with a single
``struct.pack`` (the recorder encodes three of them per millisecond) and the tests check
that its bytes equal :meth:`~hoapstack.deploy.schema.Message.encode`.

Per-tick channels (one message each per control tick, ``seq`` = the tick):

- ``/joints`` :class:`JointTick`: measured q, dq; targets sent and after the HAL clamps;
  the feed-forward velocity (the IK's q', arms' null-space motion included);
- ``/sensors`` :class:`SensorTick`: sole forces at the 8 corners, IMU, health, and the
  simulator's true CoM and torso pose when there is one (``has_truth``);
- ``/control`` :class:`ControlTick`: the controller's estimate and internals, and what
  ``hoapstack replay --mode controller`` needs to run a fresh controller on the recorded
  inputs: whether (and how) the controller ran this tick and the CoM reference it was given.

Once per run, ``/control/start`` :class:`ControllerStart`: the targets in force a
``take_over`` started from.
"""

from __future__ import annotations

import re
import struct
from collections.abc import Callable
from dataclasses import dataclass

from hoapstack.deploy.messages import N_JOINTS
from hoapstack.deploy.schema import Message, wire

_ARRAY = re.compile(r"float64\[(\d+)\]")
_FMT = {"bool": "?", "uint8": "B", "uint16": "H", "uint32": "I", "uint64": "Q", "float64": "d"}


@dataclass(frozen=True)
class JointTick(Message):
    """Joint state and targets of one control tick (1 kHz)."""

    NAME = "hoapstack_msgs/msg/JointTick"

    t: float = wire("float64", "[s] robot clock (the sensor frame stamp)")
    tick: int = wire("uint64", "control tick index since the recording started")
    position: tuple[float, ...] = wire(f"float64[{N_JOINTS}]", "[rad] measured joint angles")
    velocity: tuple[float, ...] = wire(f"float64[{N_JOINTS}]", "[rad/s] measured velocities")
    target_sent: tuple[float, ...] = wire(f"float64[{N_JOINTS}]",
                                          "[rad] targets the controller sent")
    target_applied: tuple[float, ...] = wire(f"float64[{N_JOINTS}]",
                                             "[rad] targets after the HAL safety clamps")
    velocity_ff: tuple[float, ...] = wire(f"float64[{N_JOINTS}]",
                                          "[rad/s] feed-forward q' (IK output), 0 if none")


@dataclass(frozen=True)
class SensorTick(Message):
    """Sole forces, IMU and (in simulation) ground truth of one control tick (1 kHz)."""

    NAME = "hoapstack_msgs/msg/SensorTick"

    t: float = wire("float64", "[s] robot clock (the sensor frame stamp)")
    tick: int = wire("uint64", "control tick index since the recording started")
    sole_forces: tuple[float, ...] = wire("float64[8]", "[N] l_fsr_fl ... r_fsr_rr")
    gyro: tuple[float, ...] = wire("float64[3]", "[rad/s] torso angular velocity, IMU frame")
    accel: tuple[float, ...] = wire("float64[3]", "[m/s^2] specific force, IMU frame")
    health: int = wire("uint32", "health word, hoapstack.hal.types.Health bits")
    has_truth: bool = wire("bool", "true in simulation: com_true and base_pose are set")
    com_true: tuple[float, ...] = wire("float64[3]", "[m] true CoM, world (0 without)")
    base_pose: tuple[float, ...] = wire("float64[7]",
                                        "[m] true torso pose xyz + quaternion xyzw (0 without)")


@dataclass(frozen=True)
class ControlTick(Message):
    """The whole-body controller's estimate and internals of one control tick (1 kHz)."""

    NAME = "hoapstack_msgs/msg/ControlTick"
    SCHEMA_VERSION = 3  # 2: controlled, ref_* (the replay's inputs); 3: PID terms, arm q'

    t: float = wire("float64", "[s] robot clock (the sensor frame stamp)")
    tick: int = wire("uint64", "control tick index since the recording started")
    com: tuple[float, ...] = wire("float64[3]", "[m] CoM estimate, controller world frame")
    com_velocity: tuple[float, ...] = wire("float64[3]", "[m/s] CoM velocity estimate")
    com_desired: tuple[float, ...] = wire("float64[2]", "[m] CoM reference x y")
    zmp: tuple[float, ...] = wire("float64[2]", "[m] ZMP measured from the sole forces")
    zmp_desired: tuple[float, ...] = wire("float64[2]", "[m] objective ZMP from the IP PID")
    zmp_margin: float = wire("float64", "[m] ZMP distance inside the support polygon")
    force_total: float = wire("float64", "[N] total sole force")
    com_error: float = wire("float64", "[m] CoM error the safety monitor checks")
    pid_integral: tuple[float, ...] = wire("float64[2]",
                                           "[m] IP PID integral term, int (v - v_ref) dt")
    pid_p: tuple[float, ...] = wire("float64[2]", "[m/s] IP PID P term of p_o', K_P (v - v_ref)")
    pid_i: tuple[float, ...] = wire("float64[2]", "[m/s] IP PID I term of p_o', K_I E")
    pid_d: tuple[float, ...] = wire("float64[2]",
                                    "[m/s] IP PID D term of p_o', K_D (v' - v'_ref)")
    fist: tuple[float, ...] = wire("float64[3]", "[m] measured right fist, torso frame")
    fist_target: tuple[float, ...] = wire("float64[3]", "[m] fist reference, torso frame")
    arm_velocity: tuple[float, ...] = wire(f"float64[{N_JOINTS}]",
                                           "[rad/s] arm task's null-space part of q', "
                                           "q' - q'_1 (0 without an arm task)")
    controlled: int = wire("uint16", "0: no controller this tick (ramp, frozen targets); "
                                    "1: tick; 2: first tick, measured start; 3: take_over")
    ref_mode: int = wire("uint16", "CoM reference given: 0 none (hold the start), "
                                  "1 position, 2 velocity")
    ref_position: tuple[float, ...] = wire("float64[2]", "[m] reference x_r (position mode)")
    ref_velocity: tuple[float, ...] = wire("float64[2]", "[m/s] reference velocity")
    ref_acceleration: tuple[float, ...] = wire("float64[2]", "[m/s^2] reference x_r''")


@dataclass(frozen=True)
class ControllerStart(Message):
    """The controller's first tick when it took over from the targets in force (once)."""

    NAME = "hoapstack_msgs/msg/ControllerStart"

    tick: int = wire("uint64", "the recording's tick of the take-over")
    q_from: tuple[float, ...] = wire(f"float64[{N_JOINTS}]", "[rad] the targets in force")


@dataclass(frozen=True)
class CommandReceipt(Message):
    """When the robot received a ``ComVelocityCommand`` and how old it was then."""

    NAME = "hoapstack_msgs/msg/CommandReceipt"

    command_seq: int = wire("uint64", "seq of the command received")
    received: float = wire("float64", "[s] robot clock at receipt")
    age: float = wire("float64", "[s] receipt time minus the command's stamp")
    accepted: bool = wire("bool", "false: rejected on receipt or stale")


TICK_TYPES: tuple[type[Message], ...] = (JointTick, SensorTick, ControlTick)


def field_sizes(cls: type[Message]) -> list[tuple[str, str, int]]:
    """(name, scalar ROS type, element count) of each field after the header."""
    out = []
    for name, kind, _ in cls.body():
        m = _ARRAY.fullmatch(kind)
        out.append((name, "float64", int(m.group(1))) if m else (name, kind, 1))
    return out


def width(cls: type[Message]) -> int:
    """Number of values in a flat row of the type's body fields."""
    return sum(n for _, _, n in field_sizes(cls))


class FastEncoder:
    """CDR bytes of a fixed-layout message type for one robot id, from a flat value list.

    Args:
        cls: a type whose body fields are all primitives or fixed ``float64[N]`` arrays.
        robot_id: the header's robot id.

    ``encode(seq, stamp, values)`` takes the body values flattened in field order (the
    integer and bool fields as numbers, converted here) and returns exactly what
    ``cls(...).encode()`` would.
    """

    def __init__(self, cls: type[Message], robot_id: str):
        rid = robot_id.encode("utf-8")
        pos = 4 + len(rid) + 1  # after the string's uint32 length (at 0) and its bytes
        fmt = ["<I", f"{len(rid) + 1}s"]
        converters: list[Callable] = []

        def put(kind: str, count: int) -> None:
            nonlocal pos
            size = struct.calcsize(_FMT[kind])
            pad = -pos % size
            fmt.append("x" * pad + _FMT[kind] * count)
            pos += pad + size * count

        put("uint64", 1)
        put("float64", 1)
        put("uint16", 1)
        for _, kind, count in field_sizes(cls):
            if kind == "string":
                raise TypeError(f"{cls.NAME} has a string field: no fixed layout")
            put(kind, count)
            conv = float if kind == "float64" else (bool if kind == "bool" else int)
            converters += [conv] * count
        self._struct = struct.Struct("".join(fmt))
        self._head = (len(rid) + 1, rid + b"\x00")
        self._version = cls.SCHEMA_VERSION
        self._ints = [i for i, c in enumerate(converters) if c is not float]
        self._conv = converters
        self.width = len(converters)

    def decode(self, data: bytes) -> tuple:
        """(seq, stamp, schema version, *body values) of a payload of this layout.

        Raises:
            ValueError: the payload is not this type's size for this robot id, or not
                this robot id.
        """
        if len(data) != 4 + self._struct.size:
            raise ValueError(f"{len(data)} bytes, expected {4 + self._struct.size}")
        fields = self._struct.unpack_from(data, 4)
        if fields[1] != self._head[1]:
            raise ValueError("another robot id")
        return fields[2:]

    def encode(self, seq: int, stamp: float, values: list) -> bytes:
        """The payload, encapsulation header included."""
        for i in self._ints:
            values[i] = self._conv[i](values[i])
        return b"\x00\x01\x00\x00" + self._struct.pack(*self._head, seq, stamp,
                                                        self._version, *values)
