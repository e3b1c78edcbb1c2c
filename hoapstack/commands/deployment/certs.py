"""``hoapstack certs``: the CA, certificates and Zenoh configs for mutual TLS on a lab network.

Example::

    hoapstack certs --out lab-certs --robot-id hoap2 --robot-listen tls/192.168.1.10:7447 \\
        --policy-node ppo --operator desk

writes ``lab-certs/ca/`` (keep it off the nodes) and one folder per node (``robot.hoap2/``,
``policy.hoap2.ppo/``, ``operator.hoap2.desk/``) to copy to that node's host; each node then
runs with ``--zenoh-config <folder>/zenoh.json5``. See docs/security.md.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from hoapstack.deploy.bus import check_endpoint
from hoapstack.deploy.errors import InvalidEndpoint
from hoapstack.deploy.security.bundle import write_lab
from hoapstack.deploy.security.config import CONFIG_FILE, Lab


def register(sub) -> None:
    p = sub.add_parser("certs", help="make the CA, node certificates and secure Zenoh configs",
                       description="Make a lab CA (or reuse the one in OUT/ca), a key and "
                                   "certificate for the robot node, each policy node and each "
                                   "operator, and each node's Zenoh config: mutual TLS, and "
                                   "access control on the robot so that only the policy nodes "
                                   "may command it.")
    p.add_argument("--out", type=Path, required=True, metavar="DIR", help="output folder")
    p.add_argument("--robot-id", default="hoap2", help="robot id (default hoap2)")
    p.add_argument("--robot-listen", action="append", default=[], metavar="ENDPOINT",
                   type=_tls_endpoint,
                   help="the robot's TLS endpoint, e.g. tls/192.168.1.10:7447 (repeatable; "
                        "default tls/127.0.0.1:7447); the other nodes connect to it")
    p.add_argument("--robot-host", action="append", default=[], metavar="NAME",
                   help="another hostname or address of the robot for its certificate")
    p.add_argument("--policy-node", action="append", metavar="NAME",
                   help="a node allowed to command the robot (repeatable; default 'policy')")
    p.add_argument("--operator", action="append", metavar="NAME",
                   help="an identity allowed to e-stop only (repeatable; default 'operator')")
    p.add_argument("--install-dir", type=Path, metavar="DIR",
                   help="where each node's folder will be on its host (default: where it is "
                        "written); the configs name the certificate files there")
    p.add_argument("--force", action="store_true",
                   help="overwrite existing node keys, certificates and configs (an existing "
                        "CA is always reused, never overwritten)")
    p.set_defaults(func=run)


def _tls_endpoint(text: str) -> str:
    """argparse type: a well-formed ``tls/<host>:<port>`` endpoint."""
    try:
        if check_endpoint(text).partition("/")[0] != "tls":
            raise InvalidEndpoint(text, "the robot listens on tls/ only")
    except InvalidEndpoint as e:
        raise argparse.ArgumentTypeError(str(e)) from None
    return text


def run(args) -> int:
    lab = Lab(args.robot_id, tuple(args.policy_node or ("policy",)),
              tuple(args.operator or ("operator",)))
    written = write_lab(args.out, lab, robot_listen=args.robot_listen,
                        robot_hosts=args.robot_host, install_dir=args.install_dir,
                        force=args.force)
    print(f"CA: {written.ca_dir} ({'reused' if written.ca_reused else 'new'}; keep ca.key "
          "off the nodes)")
    for cn, (role, folder) in written.nodes.items():
        print(f"{role.value:8s} {cn:32s} {folder}/  -> --zenoh-config {folder / CONFIG_FILE}")
    return 0
