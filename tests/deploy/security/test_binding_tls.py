"""Under the mutual TLS configs of ``hoapstack certs`` the robot's binding names the policy's
certificate, and a lab peer that is not the policy cannot take the binding over.

Real Zenoh sessions on loopback TLS (this process); no robot loop: the robot's side is its
Inbox and gate on a session opened with the robot's config, as the robot node wires them.
"""

from __future__ import annotations

import socket
import time

import pytest
import zenoh

from hoapstack.deploy.bus import Bus
from hoapstack.deploy.command_gate import CommandGate, link_names, source_info
from hoapstack.deploy.messages import ComVelocityCommand
from hoapstack.deploy.nodes.inbox import Inbox

ROBOT = "test"


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture
def lab(tmp_path):
    from hoapstack.deploy.security.bundle import write_lab
    from hoapstack.deploy.security.config import Lab

    write_lab(tmp_path, Lab(ROBOT), robot_listen=[f"tls/127.0.0.1:{free_port()}"])
    return tmp_path


def _open(lab, folder: str) -> Bus:
    return Bus(zenoh.Config.from_file(str(lab / folder / "zenoh.json5")), ROBOT)


def _wait(predicate, timeout: float = 10.0) -> bool:
    deadline = time.monotonic() + timeout
    while not predicate() and time.monotonic() < deadline:
        time.sleep(0.01)
    return predicate()


def test_the_binding_names_the_policy_certificate(lab):
    with _open(lab, f"robot.{ROBOT}") as robot, _open(lab, f"policy.{ROBOT}.policy") as policy, \
            _open(lab, f"operator.{ROBOT}.operator") as operator:
        inbox = Inbox(CommandGate(peers=lambda: link_names(robot.session)))
        rejected: list[str] = []
        robot.subscribe_from(robot.keys.cmd_com_velocity, ComVelocityCommand,
                             inbox.on_command_from, lambda e: rejected.append(str(e.code)))
        inbox.gate.published(500)
        pubs = [b.publisher(b.keys.cmd_com_velocity, ComVelocityCommand)
                for b in (policy, operator)]
        assert _wait(lambda: pubs[0].matching_status.matching)
        for seq in (1, 2, 3):
            for pub in pubs:  # the operator's are dropped by the ACL before the gate
                cmd = ComVelocityCommand(ROBOT, seq, time.time(), 0.05, 0.001, 500, 0.5)
                pub.put(cmd.encode(), source_info=source_info(pub, seq))
        assert _wait(lambda: inbox.received == 3), (inbox.received, rejected)
        bound = inbox.gate.bound
        assert bound is not None and bound.zid == str(policy.session.zid())
        assert bound.name == f"policy.{ROBOT}.policy"  # the link's certificate CN
        # the same policy session, a replay: refused by seq
        pubs[0].put(ComVelocityCommand(ROBOT, 3, time.time(), 0.05, 0.001, 500, 0.5).encode(),
                    source_info=source_info(pubs[0], 3))
        assert _wait(lambda: rejected == ["seq"]), rejected
        assert inbox.received == 3
