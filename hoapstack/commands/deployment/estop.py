"""``hoapstack estop``: stop a robot node from any host, and wait for its acknowledgement.

Example::

    hoapstack estop --robot-id hoap2 --zenoh-config lab-certs/operator.hoap2.operator/zenoh.json5

Publishes one :class:`~hoapstack.deploy.messages.EStop` on ``hoap/<id>/estop``; the robot
node holds its joints within one tick of receipt (its e-stop guard if its loop is stalled),
acknowledges on ``hoap/<id>/estop/ack`` and deactivates. Exit 0 with the acknowledgement,
1 without one within ``--timeout`` (default 0.5 s): the stop may have been dropped (an
access-control list that does not name this certificate) or the robot is down. There is
no release over the network.
"""

from __future__ import annotations

import socket
import sys

from hoapstack.commands.common import positive_float
from hoapstack.deploy import bus as busmod
from hoapstack.deploy.messages import HELD_BY
from hoapstack.deploy.nodes.tools import ACK_TIMEOUT, send_estop


def register(sub) -> None:
    p = sub.add_parser("estop", help="stop a robot node over Zenoh",
                       description=__doc__.split("\n\n")[0])
    p.add_argument("--robot-id", default="hoap2", help="robot id (default hoap2)")
    p.add_argument("--reason", default="operator", help="free text, sent with the stop")
    p.add_argument("--wait", type=positive_float, default=3.0,
                   help="longest wait for the robot node's subscriber [s] (default 3)")
    p.add_argument("--timeout", type=positive_float, default=ACK_TIMEOUT,
                   help="longest wait for the robot's acknowledgement after sending [s] "
                        f"(default {ACK_TIMEOUT:g})")
    busmod.add_arguments(p)
    p.set_defaults(func=run)


def run(args) -> int:
    source = f"estop@{socket.gethostname()}"[:64]
    r = send_estop(busmod.config_from_args(args), args.robot_id, source, args.reason,
                   args.wait, args.timeout)
    robot = args.robot_id
    if r.ack is None:
        why = ("no robot node was listening" if not r.matched else
               "the stop may have been dropped by the ACL or the robot is down")
        print(f"error: no acknowledgement from robot {robot!r} within {args.timeout:g} s: "
              f"{why}", file=sys.stderr)
        return 1
    a = r.ack
    rtt = r.round_trip if r.round_trip is not None else float("nan")
    print(f"estop acknowledged by robot {robot!r} in {rtt * 1e3:.1f} ms: joints held by the "
          f"{HELD_BY[a.held_by].lower()} at robot tick {a.held_tick} (received at "
          f"{a.received_tick})", file=sys.stderr)
    return 0
