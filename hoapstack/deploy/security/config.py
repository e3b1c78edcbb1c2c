"""Zenoh configs for a lab network: mutual TLS on every link, access control on the robot.

Each node gets one JSON5 file that the bus reads through ``--zenoh-config FILE``
(:func:`hoapstack.deploy.bus.make_config`; ``--listen``/``--connect`` still apply on top).
The topology is a star: the robot node listens on ``tls/<host>:<port>`` and demands a client
certificate signed by the lab CA; the policy and operator nodes listen on nothing and connect
to it. Gossip and multicast scouting are off so no node links to a peer it was not told of.

The robot enforces the rules (a node cannot be trusted to filter its own output): Zenoh's
access control matches the common name (CN) of the certificate on each link. Default deny;

- ``put`` on ``hoap/<id>/cmd/**``: the policy nodes' CNs only;
- ``put`` on ``hoap/<id>/estop``: the policy nodes and the operators;
- ``declare_queryable`` and ``reply`` on ``hoap/<id>/cmd/joint_trajectory`` (exactly that
  key): the policy nodes only. In ``--mode joint-trajectory`` the robot's get on that key
  reaches only the queryables the robot was told of, and takes only the replies this rule
  lets in: a trajectory served by anyone else (an operator, an unlisted CN) never arrives;
- liveliness tokens under ``hoap/<id>/alive/policy/**``: the policy nodes only (nobody else
  can pose as a live policy);
- subscribing, querying the status and watching liveliness on ``hoap/<id>/**``: every
  authenticated peer, and the robot's own state, events, status replies and token go out
  to all of them.

A policy or operator node accepts traffic from the robot's CN only, so a peer it reaches by
mistake can neither feed it nor use it as a relay.
"""

from __future__ import annotations

import json
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from enum import StrEnum
from pathlib import Path
from typing import Any

from hoapstack.deploy.bus import check_endpoint
from hoapstack.deploy.errors import InvalidEndpoint, InvalidName
from hoapstack.deploy.keys import Keys, check_node_name
from hoapstack.deploy.trajectory import trajectory_key

DEFAULT_PORT = 7447
"""Zenoh's usual port, for the robot's TLS listener."""
CA_FILE, CERT_FILE, KEY_FILE, CONFIG_FILE = "ca.pem", "node.pem", "node.key", "zenoh.json5"
"""The files of one node's folder: the lab CA, its certificate and key, its Zenoh config."""


class Role(StrEnum):
    """What a node is allowed to do, and so which certificate CN it holds."""

    ROBOT = "robot"
    POLICY = "policy"
    OPERATOR = "operator"


@dataclass(frozen=True)
class Lab:
    """The identities of one robot's nodes; each becomes a certificate CN.

    A CN is ``<role>.<robot_id>[.<name>]``: a robot id holds no ``.``, so one CN cannot be
    read as another role's or another robot's.

    Attributes:
        robot_id: the robot.
        policy_nodes: names of the nodes allowed to command it.
        operators: names of the identities allowed to stop it (and only that).
    """

    robot_id: str
    policy_nodes: tuple[str, ...] = ("policy",)
    operators: tuple[str, ...] = ("operator",)

    def __post_init__(self) -> None:
        Keys(self.robot_id)  # checks the id
        for name in (*self.policy_nodes, *self.operators):
            check_node_name(name)
        names = [self.robot_cn, *self.policy_cns, *self.operator_cns]
        if len(set(names)) != len(names):
            raise InvalidName(f"node names repeat: {', '.join(names)}")
        if max(map(len, names)) > 64:  # X.509 caps a CN at 64 characters
            raise InvalidName(f"common name {max(names, key=len)!r} is over 64 characters")

    @property
    def robot_cn(self) -> str:
        return f"{Role.ROBOT}.{self.robot_id}"

    @property
    def policy_cns(self) -> tuple[str, ...]:
        return tuple(f"{Role.POLICY}.{self.robot_id}.{n}" for n in self.policy_nodes)

    @property
    def operator_cns(self) -> tuple[str, ...]:
        return tuple(f"{Role.OPERATOR}.{self.robot_id}.{n}" for n in self.operators)

    def members(self) -> list[tuple[Role, str]]:
        """Every (role, CN) of the lab, the robot first."""
        return [(Role.ROBOT, self.robot_cn), *[(Role.POLICY, c) for c in self.policy_cns],
                *[(Role.OPERATOR, c) for c in self.operator_cns]]


def _rule(rule_id: str, messages: Sequence[str], keys: Sequence[str],
          flows: Sequence[str] = ("ingress", "egress")) -> dict[str, Any]:
    return {"id": rule_id, "permission": "allow", "flows": list(flows),
            "messages": list(messages), "key_exprs": list(keys)}


_READ = ["declare_subscriber", "declare_liveliness_subscriber", "query", "liveliness_query"]


def robot_acl(lab: Lab) -> dict[str, Any]:
    """The robot node's ``access_control`` section (see the module docstring)."""
    k = Keys(lab.robot_id)
    rules = [
        _rule("command", ["put"], [f"{k.prefix}/cmd/**"], ["ingress"]),
        _rule("estop", ["put"], [k.estop], ["ingress"]),
        _rule("trajectory", ["declare_queryable", "reply"], [trajectory_key(k.prefix)],
              ["ingress"]),
        _rule("policy-token", ["liveliness_token"], [f"{k.prefix}/alive/policy/**"],
              ["ingress"]),
        _rule("read", _READ, [f"{k.prefix}/**"]),
        # What the robot itself declares and sends: state, events, status, its token.
        _rule("robot-out", ["put", "reply", "declare_queryable", "liveliness_token"],
              [f"{k.prefix}/**"], ["egress"]),
    ]
    subjects: list[dict[str, Any]] = [
        {"id": "policy", "cert_common_names": list(lab.policy_cns)},
        {"id": "operator", "cert_common_names": list(lab.operator_cns)},
        # No CN listed: any peer, and with mTLS every peer holds a lab certificate.
        {"id": "authenticated"}]
    if not lab.operator_cns:
        subjects = [s for s in subjects if s["id"] != "operator"]
    policies = [{"rules": ["command", "estop", "trajectory", "policy-token"],
                 "subjects": ["policy"]},
                {"rules": ["read", "robot-out"], "subjects": ["authenticated"]}]
    if lab.operator_cns:
        policies.insert(1, {"rules": ["estop"], "subjects": ["operator"]})
    return {"enabled": True, "default_permission": "deny", "rules": rules,
            "subjects": subjects, "policies": policies}


def client_acl(lab: Lab) -> dict[str, Any]:
    """A policy or operator node's ``access_control``: it talks to the robot's CN only."""
    k = Keys(lab.robot_id)
    every = ["put", "delete", "declare_subscriber", "query", "declare_queryable", "reply",
             "liveliness_token", "declare_liveliness_subscriber", "liveliness_query"]
    return {"enabled": True, "default_permission": "deny",
            "rules": [_rule("robot", every, [f"{k.prefix}/**"])],
            "subjects": [{"id": "robot", "cert_common_names": [lab.robot_cn]}],
            "policies": [{"rules": ["robot"], "subjects": ["robot"]}]}


def secure_config(role: Role | str, cert_dir: str | Path, *, lab: Lab,
                  listen: Iterable[str] | None = None,
                  connect: Iterable[str] | None = None) -> dict[str, Any]:
    """The Zenoh config of one node, as a dict (write it with :func:`write_config`).

    Args:
        role: the node's role; its certificate in ``cert_dir`` must carry that role's CN.
        cert_dir: folder with ``ca.pem``, ``node.pem`` and ``node.key`` on the node's host;
            made absolute, since Zenoh resolves paths against its working directory.
        lab: the identities, for the robot's access control.
        listen: endpoints (default: the robot ``tls/127.0.0.1:7447``, the others none).
        connect: endpoints (default: the robot none, the others ``tls/127.0.0.1:7447``).

    Raises:
        InvalidEndpoint: for a malformed endpoint, or one that is not ``tls/``.
    """
    role = Role(role)
    local = f"tls/127.0.0.1:{DEFAULT_PORT}"
    robot = role is Role.ROBOT
    listen = list(listen) if listen is not None else ([local] if robot else [])
    connect = list(connect) if connect is not None else ([] if robot else [local])
    for endpoint in (*listen, *connect):
        if check_endpoint(endpoint).partition("/")[0] != "tls":
            raise InvalidEndpoint(endpoint, "a secure node links over tls/ only")
    d = Path(cert_dir).absolute()
    cert, key = str(d / CERT_FILE), str(d / KEY_FILE)
    return {
        "mode": "peer",
        "listen": {"endpoints": listen},
        "connect": {"endpoints": connect},
        "scouting": {"multicast": {"enabled": False}, "gossip": {"enabled": False}},
        "transport": {"link": {
            # Only TLS: a plain tcp/ endpoint added by --listen would bypass the certificates.
            "protocols": ["tls"],
            "tls": {"root_ca_certificate": str(d / CA_FILE),
                    "listen_certificate": cert, "listen_private_key": key,
                    "connect_certificate": cert, "connect_private_key": key,
                    "enable_mtls": True, "verify_name_on_connect": True,
                    "close_link_on_expiration": True}}},
        "access_control": robot_acl(lab) if robot else client_acl(lab),
    }


def write_config(config: dict[str, Any], path: str | Path) -> Path:
    """Write ``config`` as a JSON5 file (plain JSON is JSON5) for ``--zenoh-config``."""
    path = Path(path)
    path.write_text(json.dumps(config, indent=2) + "\n")
    return path
