"""The key scheme: robot-scoped keys, ids that can never be wildcards."""

from __future__ import annotations

import pytest
import zenoh

from hoapstack.deploy.errors import DeployError, InvalidName, InvalidRobotId
from hoapstack.deploy.keys import Keys, check_robot_id


def test_the_keys():
    k = Keys("hoap2")
    assert (k.state, k.cmd_com_velocity, k.estop, k.status, k.events) == (
        "hoap/hoap2/state", "hoap/hoap2/cmd/com_velocity", "hoap/hoap2/estop",
        "hoap/hoap2/status", "hoap/hoap2/events")
    assert k.alive_robot == "hoap/hoap2/alive/robot"
    assert k.alive_policy("rbf-1") == "hoap/hoap2/alive/policy/rbf-1"


def test_every_key_is_a_valid_zenoh_key_of_its_robot_only():
    a, b = Keys("a"), Keys("b")
    for name in ("state", "cmd_com_velocity", "estop", "status", "events", "alive_robot"):
        key = zenoh.KeyExpr(getattr(a, name))  # canonical, else this raises
        assert zenoh.KeyExpr(a.prefix + "/**").intersects(key)
        assert not zenoh.KeyExpr(b.prefix + "/**").intersects(key)
    assert zenoh.KeyExpr(a.alive_policies).intersects(zenoh.KeyExpr(a.alive_policy("p")))
    assert zenoh.KeyExpr(a.alive_any).intersects(zenoh.KeyExpr(a.alive_robot))


@pytest.mark.parametrize("bad", ["", "*", "**", "a/b", "$*", "Hoap2", "a b", "x" * 33, "é",
                                 None, 2])
def test_bad_robot_ids(bad):
    with pytest.raises(InvalidRobotId):
        check_robot_id(bad)
    with pytest.raises(DeployError):
        Keys(bad)


@pytest.mark.parametrize("good", ["a", "hoap2", "lab_2-b", "x" * 32, "0"])
def test_good_robot_ids(good):
    assert check_robot_id(good) == good


@pytest.mark.parametrize("bad", ["", "*", "a/b", "$x", "p?q", "#"])
def test_bad_node_names(bad):
    with pytest.raises(InvalidName):
        Keys("hoap2").alive_policy(bad)
