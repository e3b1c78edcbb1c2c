"""``hoapstack status``: the live nodes of a robot and its status.

Example::

    hoapstack status --robot-id hoap2 --json
    hoapstack status --zenoh-config lab-certs/operator.hoap2.operator/zenoh.json5

Lists the liveliness tokens under ``hoap/<id>/alive/`` that reach this session and asks the
robot node's ``status`` queryable. It listens on nothing (unless ``--listen``) and gossip is
off, so its only link is the one it connects: to the robot, which forwards no other peer's
token. A fake node on the bus is not listed, and neither is the policy node. Only the reply
of the robot's own session is shown: the peer at the ``--connect`` endpoint (or
``--robot-session ZID``, e.g. through a router). Any other session that answers is named,
and the command then exits 1; it exits 1 too when the robot gave no status.
"""

from __future__ import annotations

from hoapstack.commands.common import positive_float, print_json
from hoapstack.deploy import bus as busmod
from hoapstack.deploy.nodes.tools import robot_status


def register(sub) -> None:
    p = sub.add_parser("status", help="live nodes and status of a robot over Zenoh",
                       description=__doc__.split("\n\n")[0])
    p.add_argument("--robot-id", default="hoap2", help="robot id (default hoap2)")
    p.add_argument("--wait", type=positive_float, default=1.0,
                   help="how long to gather tokens and wait for the status [s] (default 1)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--robot-session", metavar="ZID",
                   help="the robot node's Zenoh session id (default: the peer at --connect)")
    busmod.add_arguments(p)
    p.set_defaults(func=run, listen=[])  # a client: no peer may link to it and feed it tokens


def run(args) -> int:
    result = robot_status(busmod.config_from_args(args), args.robot_id, args.wait,
                          connect=args.connect, robot_session=args.robot_session)
    ok = result["status"] is not None and not result["other_repliers"]
    if args.json:
        print_json(result)
        return 0 if ok else 1
    print(f"robot {args.robot_id}: live nodes: {', '.join(result['nodes']) or 'none'}")
    session, status = result["robot_session"], result["status"]
    if session is None:
        print("  robot session unknown: give --connect to the robot's endpoint or "
              "--robot-session ZID; no reply is taken as its status")
    elif status is None:
        print(f"  no status answer from the robot's session {session}")
    else:
        print(f"  session: {session}")
        for key, value in status.items():
            print(f"  {key}: {value}")
    for other in result["other_repliers"]:
        print(f"  WARNING: session {other}, not the robot's, answered on the status key "
              "(ignored)")
    return 0 if ok else 1
