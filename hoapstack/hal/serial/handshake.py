"""What the HOAP-2 backend checks before it talks to a device: protocol, joints, calibration.

:func:`handshake` sends HELLO until the device answers with a VERSION message
(:class:`~hoapstack.hal.wire.protocol.Version`); :func:`check_device` then compares it.
The host refuses the session, with a message naming both sides, when

- the device speaks another protocol version (:class:`VersionMismatch`),
- its joints or their wire order differ from the URDF + calibration
  (:class:`JointSetMismatch`),
- its calibration (resolution, signs, offsets) differs from the host's file
  (:class:`CalibrationMismatch`): the same count would mean another angle.
"""

from __future__ import annotations

import time

from hoapstack.calibration import Calibration
from hoapstack.hal.exceptions import HalError
from hoapstack.hal.wire import protocol as P
from hoapstack.hal.wire.link import Link, LinkLost


class DeviceMismatch(HalError):
    """The device is not the robot the host's description says it is."""


class VersionMismatch(DeviceMismatch):
    """The device speaks another protocol version.

    Attributes:
        port: where the device is.
        versions: the versions seen in its frames.
    """

    def __init__(self, port: str, versions: list[int]):
        self.port, self.versions = port, tuple(versions)
        seen = ", ".join(str(v) for v in versions)
        super().__init__(f"{port}: protocol version mismatch: device speaks version {seen}, "
                         f"this host speaks version {P.PROTOCOL_VERSION}; update the host "
                         "or the device firmware")


class JointSetMismatch(DeviceMismatch):
    """The device's joints (or their wire order) differ from the host's."""


class CalibrationMismatch(DeviceMismatch):
    """The device's calibration differs from the host's calibration file."""


def check_device(device: P.Version, calibration: Calibration, port: str) -> None:
    """Raise a :class:`DeviceMismatch` unless ``device`` matches the host's description."""
    if device.version != P.PROTOCOL_VERSION:
        raise VersionMismatch(port, [device.version])
    host_set = P.joint_set_hash(calibration.wire_order)
    n = len(calibration.wire_order)
    if device.n_joints != n or device.joint_set != host_set:
        raise JointSetMismatch(
            f"{port}: joint set mismatch: device {device.device!r} reports {device.n_joints} "
            f"joints (joint-set hash {device.joint_set.hex()}), the host's URDF and wire order "
            f"have {n} (hash {host_set.hex()}); refusing to drive it")
    host_cal = P.calibration_hash(calibration)
    if device.calibration != host_cal:
        where = calibration.path or "the host's calibration"
        raise CalibrationMismatch(
            f"{port}: calibration mismatch: device calibration hash "
            f"{device.calibration.hex()}, host's ({where}) {host_cal.hex()}; the same "
            "counts would mean other angles: zero the robot with this file or load the "
            "device's calibration")


def handshake(link: Link, port: str, tries: int, timeout: float) -> P.Version:
    """Send HELLO until the device answers with VERSION (``tries`` x ``timeout`` [s]).

    Raises:
        VersionMismatch: the device answered in another protocol version.
        LinkLost: no answer at all.
    """
    for _ in range(tries):
        link.send(P.Hello())
        until = time.monotonic() + timeout
        while (left := until - time.monotonic()) > 0 and not link.foreign_versions:
            for _, msg in link.poll(left):
                if isinstance(msg, P.Version):
                    return msg
        if link.foreign_versions:
            raise VersionMismatch(port, sorted(link.foreign_versions))
        link.counters.timeouts += 1
    raise LinkLost(f"{port}: no answer to HELLO after {tries} tries of {timeout * 1e3:.0f} ms")
