"""``hoapstack status``: the live nodes of a robot and its status.

Example::

    hoapstack status --robot-id hoap2 --json
    hoapstack status --zenoh-config lab-certs/operator.hoap2.operator/zenoh.json5

Lists the liveliness tokens under ``hoap/<id>/alive/`` that reach this session and asks the
robot node's ``status`` queryable. It listens on nothing (unless ``--listen``) and gossip is
off, so its only link is the one it connects: to the robot, which forwards no other peer's
token. A fake node on the bus is not listed, and neither is the policy node.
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
    busmod.add_arguments(p)
    p.set_defaults(func=run, listen=[])  # a client: no peer may link to it and feed it tokens


def run(args) -> int:
    result = robot_status(busmod.config_from_args(args), args.robot_id, args.wait)
    if args.json:
        print_json(result)
        return 0
    print(f"robot {args.robot_id}: live nodes: {', '.join(result['nodes']) or 'none'}")
    status = result["status"]
    if status is None:
        print("  no status answer (no robot node reachable)")
    else:
        for key, value in status.items():
            print(f"  {key}: {value}")
    return 0
