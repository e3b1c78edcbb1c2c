"""The CDR codec: exact bytes, round trips of every message type, definitions."""

from __future__ import annotations

import struct

import pytest
from hypothesis import given, settings

from hoapstack.deploy.cdr import ENCAPSULATION
from hoapstack.deploy.messages import MESSAGE_TYPES, N_JOINTS, ComVelocityCommand, RobotState


def test_command_bytes_by_hand():
    """Header, string with NUL, padding to each primitive's size counted after the header."""
    data = ComVelocityCommand("hoap2", 7, 2.0, 0.1, 0.001, 42, 1.5).encode()
    expected = (ENCAPSULATION
                + struct.pack("<I", 6) + b"hoap2\x00" + b"\x00" * 6   # string, pad to 16
                + struct.pack("<Q", 7) + struct.pack("<d", 2.0)       # seq @16, stamp @24
                + struct.pack("<H", 2) + b"\x00" * 6                  # version @32, pad to 40
                + struct.pack("<d", 0.1) + struct.pack("<d", 0.001)   # @40, @48
                + struct.pack("<Q", 42) + struct.pack("<d", 1.5))     # @56, @64
    assert data == expected


@pytest.mark.parametrize("kind", MESSAGE_TYPES, ids=lambda k: k.__name__)
def test_round_trip(kind, strategies):
    @settings(deadline=None)  # a shared, loaded machine: no per-example time limit
    @given(strategies[kind])
    def check(msg):
        data = msg.encode()
        assert data[:4] == ENCAPSULATION
        lo, hi = kind.size_bounds()
        assert lo <= len(data) <= hi
        assert kind.decode(data) == msg
        assert kind.decode(data).encode() == data

    check()


def test_every_type_has_a_strategy_and_a_name(strategies):
    assert set(strategies) == set(MESSAGE_TYPES)
    for kind in MESSAGE_TYPES:
        assert kind.NAME == f"hoapstack_msgs/msg/{kind.__name__}"
        # ComVelocityCommand 2 added observed_tick / observed_t
        assert kind.SCHEMA_VERSION == (2 if kind is ComVelocityCommand else 1)
        lines = kind.definition().splitlines()
        assert lines[-len(kind.body()) - 4].startswith("string robot_id")


def test_arrays_are_tuples_of_float_and_checked(command):
    import numpy as np

    s = RobotState("hoap2", 0, 0.0, 0.0, 0, np.zeros(3), [0, 0, 0], (0, 0), np.arange(21), 0, 0, 0)
    assert s.q == tuple(float(i) for i in range(N_JOINTS)) and isinstance(s.com, tuple)
    with pytest.raises(ValueError, match="q must have 21"):
        RobotState("hoap2", 0, 0.0, 0.0, 0, (0,) * 3, (0,) * 3, (0,) * 2, (0,) * 20, 0, 0, 0)
    with pytest.raises(ValueError, match="seq"):
        ComVelocityCommand("hoap2", -1, 0.0, 0.0, 0.0, 0, 0.0)
    with pytest.raises(ValueError, match="robot id"):
        command(robot_id="Hoap*")


def test_n_joints_matches_the_model():
    from hoapstack.model import N_JOINTS as MODEL_N_JOINTS

    assert N_JOINTS == MODEL_N_JOINTS


def test_strings_are_checked_on_construction():
    from hoapstack.deploy.messages import Event

    with pytest.raises(ValueError, match="without NUL"):
        Event("hoap2", 0, 0.0, 20, "me", "a\x00b")
    with pytest.raises(ValueError, match="1024 UTF-8 bytes"):
        Event("hoap2", 0, 0.0, 20, "me", "é" * 513)
    assert Event("hoap2", 0, 0.0, 20, "me", "é" * 512).text == "é" * 512
