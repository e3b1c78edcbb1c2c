"""The Zenoh key scheme: every key is scoped by the robot id.

===============================  =========  ==========================================
key expression                   kind       payload
===============================  =========  ==========================================
``hoap/<id>/state``              put        :class:`RobotState`, 50-200 Hz, robot -> all
``hoap/<id>/cmd/com_velocity``   put        :class:`ComVelocityCommand`, policy -> robot
``hoap/<id>/estop``              put        :class:`EStop`, anyone -> robot
``hoap/<id>/estop/ack``          put        :class:`EStopAck`, robot -> the stop's sender
``hoap/<id>/status``             queryable  :class:`Status`, the robot answers a ``get``
``hoap/<id>/events``             put        :class:`Event`, text events, robot -> all
``hoap/<id>/alive/robot``        liveliness token of the robot node
``hoap/<id>/alive/policy/<n>``   liveliness token of policy node ``<n>``
===============================  =========  ==========================================

A robot id matches ``[a-z0-9_-]{1,32}``: it can never hold a key-expression wildcard
(``*``, ``**``, ``$*``) or a ``/``, so ``hoap/<id>/...`` never matches another robot's keys.
The same id travels in every message header, and a receiver rejects a message whose id
is not its own (a second line of defence against a misrouted or replayed payload).
"""

from __future__ import annotations

import re
from dataclasses import dataclass

from hoapstack.deploy.errors import InvalidName, InvalidRobotId

ROOT = "hoap"
"""First chunk of every key."""

_ROBOT_ID = re.compile(r"[a-z0-9_-]{1,32}")
# A node name is one key chunk: no separator, no wildcard, no verbatim/`$` chunk syntax.
_NODE = re.compile(r"[A-Za-z0-9_.-]{1,64}")


def check_robot_id(robot_id: object) -> str:
    """Return ``robot_id`` if it is a valid robot id, else raise :class:`InvalidRobotId`."""
    if not isinstance(robot_id, str) or not _ROBOT_ID.fullmatch(robot_id):
        raise InvalidRobotId(robot_id)
    return robot_id


def check_node_name(name: object) -> str:
    """Return ``name`` if it can be one key chunk (``[A-Za-z0-9_.-]{1,64}``)."""
    if not isinstance(name, str) or not _NODE.fullmatch(name):
        raise InvalidName(f"node name {name!r} must match [A-Za-z0-9_.-]{{1,64}}")
    return name


@dataclass(frozen=True)
class Keys:
    """The key expressions of one robot.

    Attributes:
        robot_id: the robot, checked on construction.
    """

    robot_id: str

    def __post_init__(self) -> None:
        check_robot_id(self.robot_id)

    @property
    def prefix(self) -> str:
        return f"{ROOT}/{self.robot_id}"

    @property
    def state(self) -> str:
        return f"{self.prefix}/state"

    @property
    def cmd_com_velocity(self) -> str:
        return f"{self.prefix}/cmd/com_velocity"

    @property
    def estop(self) -> str:
        return f"{self.prefix}/estop"

    @property
    def estop_ack(self) -> str:
        return f"{self.prefix}/estop/ack"

    @property
    def status(self) -> str:
        return f"{self.prefix}/status"

    @property
    def events(self) -> str:
        return f"{self.prefix}/events"

    @property
    def alive_robot(self) -> str:
        return f"{self.prefix}/alive/robot"

    def alive_policy(self, node: str) -> str:
        """Liveliness token key of policy node ``node``."""
        return f"{self.prefix}/alive/policy/{check_node_name(node)}"

    @property
    def alive_any(self) -> str:
        """Matches every liveliness token of this robot (robot and policies)."""
        return f"{self.prefix}/alive/**"

    @property
    def alive_policies(self) -> str:
        """Matches the liveliness tokens of all policy nodes of this robot."""
        return f"{self.prefix}/alive/policy/*"
