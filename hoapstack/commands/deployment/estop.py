"""``hoapstack estop``: stop a robot node from any host.

Example::

    hoapstack estop --robot-id hoap2 --zenoh-config lab-certs/operator.hoap2.operator/zenoh.json5

Publishes one :class:`~hoapstack.deploy.messages.EStop` on ``hoap/<id>/estop``; the robot
node holds its CoM where it is and deactivates within 50 ms of receipt. There is no
release over the network.
"""

from __future__ import annotations

import socket
import sys

from hoapstack.commands.common import positive_float
from hoapstack.deploy import bus as busmod
from hoapstack.deploy.nodes.tools import send_estop


def register(sub) -> None:
    p = sub.add_parser("estop", help="stop a robot node over Zenoh",
                       description=__doc__.split("\n\n")[0])
    p.add_argument("--robot-id", default="hoap2", help="robot id (default hoap2)")
    p.add_argument("--reason", default="operator", help="free text, sent with the stop")
    p.add_argument("--wait", type=positive_float, default=3.0,
                   help="longest wait for the robot node's subscriber [s] (default 3)")
    busmod.add_arguments(p)
    p.set_defaults(func=run)


def run(args) -> int:
    source = f"estop@{socket.gethostname()}"[:64]
    matched = send_estop(busmod.config_from_args(args), args.robot_id, source, args.reason,
                         args.wait)
    if not matched:
        print(f"estop sent on hoap/{args.robot_id}/estop, but no robot node was listening "
              f"within {args.wait:g} s", file=sys.stderr)
        return 1
    print(f"estop sent to robot {args.robot_id!r}", file=sys.stderr)
    return 0
