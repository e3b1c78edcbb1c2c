"""The recording's channel names and the two standard ROS 2 types it writes itself.

| topic | type | rate |
|---|---|---|
| ``/joints``, ``/sensors``, ``/control`` | the tick types (:mod:`.log_messages`) | 1 kHz |
| ``/tf`` | ``tf2_msgs/msg/TFMessage`` | 100 Hz |
| ``/robot_description`` | ``std_msgs/msg/String``, the URDF | once |
| ``/state`` | ``hoapstack_msgs/msg/RobotState`` | as published |
| ``/cmd/com_velocity`` | ``hoapstack_msgs/msg/ComVelocityCommand`` | as received |
| ``/cmd/com_velocity/receipt`` | ``hoapstack_msgs/msg/CommandReceipt`` | as received |
| ``/status`` | ``hoapstack_msgs/msg/Status`` | 10 Hz and as queried |
| ``/rejected`` | ``hoapstack_msgs/msg/Event``: a payload rejected on receipt | as received |
| ``/events`` | ``hoapstack_msgs/msg/Event`` | as emitted |
| ``/rosout`` | ``rcl_interfaces/msg/Log``, the same events | as emitted |

Events go to ``/rosout`` as ``rcl_interfaces/msg/Log`` rather than ``foxglove.Log``: our
event levels already are the ``rcl_interfaces`` values (10..50), the type is a plain
``ros2msg``/``cdr`` schema like every other channel (one encoding in the file, decoded by
any ROS 2 tool and by ``mcap_ros2``), and Foxglove's Log panel reads it natively.
"""

from __future__ import annotations

import struct

JOINTS, SENSORS, CONTROL = "/joints", "/sensors", "/control"
CONTROL_START = "/control/start"
TICK_TOPICS = (JOINTS, SENSORS, CONTROL)
TF = "/tf"
ROBOT_DESCRIPTION = "/robot_description"
ROSOUT = "/rosout"
STATE = "/state"
COMMAND = "/cmd/com_velocity"
COMMAND_RECEIPT = "/cmd/com_velocity/receipt"
STATUS = "/status"
REJECTED = "/rejected"
EVENTS = "/events"

STRING_NAME = "std_msgs/msg/String"
STRING_DEFINITION = "string data\n"

LOG_NAME = "rcl_interfaces/msg/Log"
LOG_DEFINITION = "\n".join([
    "uint8 DEBUG=10", "uint8 INFO=20", "uint8 WARN=30", "uint8 ERROR=40", "uint8 FATAL=50",
    "builtin_interfaces/Time stamp", "uint8 level", "string name", "string msg",
    "string file", "string function", "uint32 line",
    "=" * 80, "MSG: builtin_interfaces/Time", "int32 sec", "uint32 nanosec",
]) + "\n"


def _string(buf: bytearray, text: str) -> None:
    data = text.encode("utf-8")
    buf.extend(b"\x00" * (-(len(buf) - 4) % 4))
    buf.extend(struct.pack("<I", len(data) + 1) + data + b"\x00")


def encode_string(text: str) -> bytes:
    """CDR bytes of a ``std_msgs/msg/String``."""
    buf = bytearray(b"\x00\x01\x00\x00")
    _string(buf, text)
    return bytes(buf)


def encode_log(stamp_ns: int, level: int, name: str, msg: str) -> bytes:
    """CDR bytes of an ``rcl_interfaces/msg/Log`` (no file, function or line)."""
    sec, nsec = divmod(int(stamp_ns), 1_000_000_000)
    buf = bytearray(b"\x00\x01\x00\x00")
    buf.extend(struct.pack("<iIB", sec, nsec, level))
    for text in (name, msg, "", ""):
        _string(buf, text)
    buf.extend(b"\x00" * (-(len(buf) - 4) % 4))
    buf.extend(struct.pack("<I", 0))
    return bytes(buf)
