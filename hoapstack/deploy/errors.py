"""Errors of the deployment layer: one root under :class:`~hoapstack.exceptions.HoapError`.

A receiving node catches :class:`PayloadRejected`, counts it by its :attr:`~PayloadRejected.code`
and drops the payload: nothing in a rejected payload is ever acted on.
"""

from __future__ import annotations

from enum import StrEnum

from hoapstack.exceptions import HoapError


class DeployError(HoapError):
    """Root of every error the deployment layer raises on purpose."""


class InvalidRobotId(DeployError, ValueError):
    """A robot id that does not match ``[a-z0-9_-]{1,32}`` (so could not scope a key).

    Attributes:
        robot_id: the id given.
    """

    def __init__(self, robot_id: object):
        self.robot_id = robot_id
        super().__init__(f"robot id {robot_id!r} must match [a-z0-9_-]{{1,32}}")


class InvalidName(DeployError, ValueError):
    """A node name (a key chunk) that is empty or contains ``/``, ``*``, ``$``, ``?`` or ``#``."""


class InvalidEndpoint(DeployError, ValueError):
    """A Zenoh endpoint that is not ``<proto>/<host>:<port>`` with a known protocol and a port.

    Attributes:
        endpoint: the endpoint given.
    """

    def __init__(self, endpoint: str, why: str):
        self.endpoint = endpoint
        super().__init__(f"endpoint {endpoint!r}: {why} (expected e.g. tcp/127.0.0.1:7447)")


class BusConfigError(DeployError):
    """A Zenoh configuration that cannot be read or that Zenoh refuses."""


class InsecureBus(BusConfigError):
    """A bus config that reaches beyond loopback without TLS and access control.

    A usage error (the CLI exits 2): the command line asked for an exposure it did not
    allow with ``--insecure``. The message is one line that names the fix.

    Attributes:
        exposed: each way the config is exposed (:func:`hoapstack.deploy.bus.exposure`).
    """

    def __init__(self, exposed: list[str]):
        self.exposed = list(exposed)
        super().__init__(
            f"refusing a bus beyond loopback without TLS and access control: "
            f"{'; '.join(self.exposed)}; anyone on that network could command the robot. "
            f"Use the node's config from `hoapstack certs` (--zenoh-config "
            f"DIR/zenoh.json5, docs/security.md), keep to loopback, or pass --insecure")


class Reject(StrEnum):
    """Why a payload was rejected: a small fixed set, so a node can count by it."""

    SIZE = "size"                # shorter or longer than the type allows
    ENCAPSULATION = "encapsulation"  # not the 4 bytes 00 01 00 00 (CDR little-endian)
    TRUNCATED = "truncated"      # a field runs past the end
    TRAILING = "trailing"        # bytes left after the last field
    VERSION = "version"          # a schema version this build does not know
    ROBOT_ID = "robot_id"        # another robot's message (or a malformed id)
    STRING = "string"            # a string without its NUL, not UTF-8, or too long
    BOOL = "bool"                # a bool byte other than 0 or 1
    NOT_FINITE = "not_finite"    # a NaN or infinity in a float field
    BOUNDS = "bounds"            # a value outside the configured limits
    # the command gate (hoapstack.deploy.command_gate): well formed, but not to be obeyed
    SENDER = "sender"            # not from the policy session the robot is bound to
    SEQ = "seq"                  # a seq not above the sender's last, or a jump too far
    TICK_AHEAD = "tick_ahead"    # answers a tick the robot has not published yet
    TICK_OLD = "tick_old"        # answers a state too many decisions old
    STAMP = "stamp"              # stamped too far from the robot's clock


class PayloadRejected(DeployError):
    """A received payload that is malformed or out of bounds; it must not be acted on.

    Attributes:
        code: the kind of problem (count by this).
        reason: what exactly, e.g. ``"robot id 'other' is not 'hoap2'"``.
        size: the payload's length in bytes, when the receiver knows it (the bus sets it).
    """

    def __init__(self, code: Reject, reason: str, size: int | None = None):
        self.code, self.reason, self.size = code, reason, size
        super().__init__(reason)
