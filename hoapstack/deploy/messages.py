"""The hoapstack deployment messages, one frozen dataclass per channel schema.

Each type is a ROS 2 message (``hoapstack_msgs/msg/<Type>``, schema encoding
``ros2msg``, message encoding ``cdr``): :meth:`~.schema.Message.encode` gives the bytes
that go both over Zenoh and into the MCAP recording, and Foxglove decodes them with
:meth:`~.schema.Message.definition`. Arrays are tuples of floats, so a message is immutable
and compares by value; ``np.asarray(msg.q)`` gives an array.

Which key carries which type: :mod:`hoapstack.deploy.keys`.
"""

from __future__ import annotations

from dataclasses import dataclass

from hoapstack.deploy.schema import Message, wire

N_JOINTS = 21
"""HOAP-2 joints (``hoapstack.model.N_JOINTS``; not imported: that pulls in pinocchio)."""

# Lifecycle states of the robot node, as hoapstack.hal.lifecycle.State.
LIFECYCLE = ("UNCONFIGURED", "INACTIVE", "ACTIVE", "ERROR", "FINALIZED")
_LIFECYCLE_CONSTANTS = tuple(f"uint8 LIFECYCLE_{name}={i}" for i, name in enumerate(LIFECYCLE))

# What the whole-body controller is doing.
MODES = ("IDLE", "TRACKING", "SAFE_HOLD")
_MODE_CONSTANTS = tuple(f"uint8 MODE_{name}={i}" for i, name in enumerate(MODES))

# Event levels, the values of rcl_interfaces/msg/Log.
LEVELS = {"DEBUG": 10, "INFO": 20, "WARN": 30, "ERROR": 40, "FATAL": 50}


@dataclass(frozen=True)
class RobotState(Message):
    """Robot state, published by the robot at 50-200 Hz on ``hoap/<id>/state``."""

    NAME = "hoapstack_msgs/msg/RobotState"
    CONSTANTS = _LIFECYCLE_CONSTANTS + _MODE_CONSTANTS

    t: float = wire("float64", "[s] robot clock (the sensor frame stamp)")
    tick: int = wire("uint64", "control ticks (1 ms) since the controller started")
    com: tuple[float, ...] = wire("float64[3]", "[m] CoM estimate, world frame (x fwd, z up)")
    com_velocity: tuple[float, ...] = wire("float64[3]", "[m/s] CoM velocity estimate")
    zmp: tuple[float, ...] = wire("float64[2]", "[m] ZMP from the sole sensors, x y")
    q: tuple[float, ...] = wire(f"float64[{N_JOINTS}]",
                                "[rad] joint angles, hoapstack canonical (URDF) order")
    health: int = wire("uint32", "health word, bits of hoapstack.hal.types.Health; 0 = OK")
    lifecycle: int = wire("uint8", "robot node lifecycle, LIFECYCLE_*")
    mode: int = wire("uint8", "controller mode, MODE_*")


@dataclass(frozen=True)
class ComVelocityCommand(Message):
    """Desired CoM velocity along the psi line, policy -> robot on ``hoap/<id>/cmd/com_velocity``.

    The robot uses only the newest fresh command (see :mod:`hoapstack.deploy.watchdog`).
    ``observed_tick``/``observed_t`` say which published :class:`RobotState` the command
    answers, so a lock-stepped robot matches a command to its decision and a real-time one
    can tell how old the observation behind it is (version 2 added them).
    """

    NAME = "hoapstack_msgs/msg/ComVelocityCommand"
    SCHEMA_VERSION = 2

    velocity: float = wire("float64", "[m/s] desired CoM velocity along the psi line")
    decision_time: float = wire("float64",
                                "[s] policy compute time, observation in to command out")
    observed_tick: int = wire("uint64", "tick of the RobotState this command answers")
    observed_t: float = wire("float64", "[s] robot clock (t) of that RobotState")


@dataclass(frozen=True)
class EStop(Message):
    """Emergency stop request on ``hoap/<id>/estop``: every valid one stops the robot.

    There is no release over the network: the stop is cleared at the robot.
    """

    NAME = "hoapstack_msgs/msg/EStop"

    source: str = wire("string", "node that asked for the stop")
    reason: str = wire("string", "why, free text")


HELD_BY = ("LOOP", "GUARD", "INACTIVE")
"""Who acted on an e-stop: the control loop, the e-stop guard (the loop had not acted within
a tick), or nobody because the backend was not active (nothing powered to hold)."""


@dataclass(frozen=True)
class EStopAck(Message):
    """The robot's acknowledgement of one EStop, on ``hoap/<id>/estop/ack``: the joints are
    held (or nothing was powered). Keyed by the stop's ``estop_seq`` and ``estop_source``."""

    NAME = "hoapstack_msgs/msg/EStopAck"
    CONSTANTS = tuple(f"uint8 HELD_BY_{name}={i}" for i, name in enumerate(HELD_BY))

    estop_seq: int = wire("uint64", "seq of the EStop acknowledged")
    estop_source: str = wire("string", "source of the EStop acknowledged")
    received_tick: int = wire("uint64", "robot ticks (1 ms) stepped when the stop arrived")
    held_tick: int = wire("uint64", "robot ticks stepped when the joints were held")
    t: float = wire("float64", "[s] robot clock (the last sensor frame) at the hold")
    held_by: int = wire("uint8", "HELD_BY_*: who held the joints")


@dataclass(frozen=True)
class Status(Message):
    """Robot node status, the reply of the ``hoap/<id>/status`` queryable."""

    NAME = "hoapstack_msgs/msg/Status"
    CONSTANTS = _LIFECYCLE_CONSTANTS + _MODE_CONSTANTS

    lifecycle: int = wire("uint8", "robot node lifecycle, LIFECYCLE_*")
    mode: int = wire("uint8", "controller mode, MODE_*")
    tick_rate: float = wire("float64", "[Hz] measured control tick rate")
    overruns: int = wire("uint64", "ticks that missed their deadline since start")
    health: int = wire("uint32", "health word of the last frame, hoapstack.hal.types.Health")
    link_frames: int = wire("uint64", "link frames received intact")
    link_errors: int = wire("uint64", "link frames rejected (CRC, framing, protocol, version)")
    link_timeouts: int = wire("uint64", "link waits that ran out")
    commands_rejected: int = wire("uint64", "command payloads rejected on receipt")
    commands_stale: int = wire("uint64", "times the command stream went stale")


@dataclass(frozen=True)
class Event(Message):
    """A log-like text event on ``hoap/<id>/events``."""

    NAME = "hoapstack_msgs/msg/Event"
    CONSTANTS = tuple(f"uint8 {name}={value}" for name, value in LEVELS.items())
    MAX_STRING = 1024

    level: int = wire("uint8", "DEBUG, INFO, WARN, ERROR or FATAL")
    source: str = wire("string", "node or module that emitted the event")
    text: str = wire("string", "the message, one line")


MESSAGE_TYPES: tuple[type[Message], ...] = (RobotState, ComVelocityCommand, EStop, EStopAck,
                                            Status, Event)
"""Every message type, for recorders (one MCAP schema each)."""
