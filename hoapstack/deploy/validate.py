"""Checks on receipt: a payload is decoded, then validated against the receiver's context.

:meth:`Message.decode <hoapstack.deploy.schema.Message.decode>` rejects what is malformed
(size, encapsulation, truncation, trailing bytes, schema version, non-finite floats);
:func:`validate` rejects what is well formed but not for us or out of bounds (another
robot's id, a command faster than allowed). :func:`receive` does both. Either raises
:class:`~hoapstack.deploy.errors.PayloadRejected` and nothing else, so a node writes::

    try:
        cmd = receive(ComVelocityCommand, payload, robot_id="hoap2")
    except PayloadRejected as e:
        rejected[e.code] += 1   # and never act on it
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TypeVar

from hoapstack.deploy.errors import PayloadRejected, Reject
from hoapstack.deploy.messages import (
    HELD_BY,
    LEVELS,
    LIFECYCLE,
    MODES,
    ComVelocityCommand,
    EStopAck,
    Event,
)
from hoapstack.deploy.schema import Message

M = TypeVar("M", bound=Message)


@dataclass(frozen=True)
class Limits:
    """Bounds a receiver applies to commands.

    Attributes:
        max_com_velocity: largest accepted ``|velocity|`` [m/s].
        max_decision_time: largest accepted policy compute time [s]; a command that took
            longer was decided on an observation too old to trust.
    """

    max_com_velocity: float = 0.2
    max_decision_time: float = 0.05

    def __post_init__(self) -> None:
        if not (self.max_com_velocity > 0 and self.max_decision_time > 0):
            raise ValueError(f"limits must be positive: {self}")


def validate(msg: M, *, robot_id: str, limits: Limits = Limits()) -> M:
    """Return ``msg`` if it is for ``robot_id`` and within ``limits``, else raise.

    Raises:
        PayloadRejected: with code ``ROBOT_ID`` or ``BOUNDS``.
    """
    if msg.robot_id != robot_id:
        raise PayloadRejected(Reject.ROBOT_ID,
                              f"robot id {msg.robot_id!r} is not {robot_id!r}")
    if isinstance(msg, ComVelocityCommand):
        if abs(msg.velocity) > limits.max_com_velocity:
            raise PayloadRejected(Reject.BOUNDS, f"|velocity| {abs(msg.velocity):.6g} m/s "
                                                 f"exceeds {limits.max_com_velocity:g} m/s")
        if not 0.0 <= msg.decision_time <= limits.max_decision_time:
            raise PayloadRejected(Reject.BOUNDS, f"decision time {msg.decision_time:.6g} s "
                                                 f"not in 0..{limits.max_decision_time:g} s")
    if isinstance(msg, Event) and msg.level not in LEVELS.values():
        raise PayloadRejected(Reject.BOUNDS, f"event level {msg.level} is not one of "
                                             f"{sorted(LEVELS.values())}")
    if isinstance(msg, EStopAck) and msg.held_by >= len(HELD_BY):
        raise PayloadRejected(Reject.BOUNDS, f"held_by {msg.held_by} is not one of "
                                             f"0..{len(HELD_BY) - 1}")
    lifecycle, mode = getattr(msg, "lifecycle", 0), getattr(msg, "mode", 0)
    if lifecycle >= len(LIFECYCLE) or mode >= len(MODES):
        raise PayloadRejected(Reject.BOUNDS, f"lifecycle {lifecycle} or mode {mode} unknown")
    return msg


def receive(kind: type[M], payload: bytes | bytearray | memoryview, *, robot_id: str,
            limits: Limits = Limits()) -> M:
    """Decode ``payload`` as a ``kind`` and validate it; the one call a receiver makes.

    Raises:
        PayloadRejected: for any malformed, foreign or out-of-bounds payload.
    """
    return validate(kind.decode(bytes(payload)), robot_id=robot_id, limits=limits)
