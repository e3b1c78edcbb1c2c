"""Rejections on receipt: each malformed or out-of-bounds payload names its reason."""

from __future__ import annotations

import struct

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hoapstack.deploy.errors import DeployError, PayloadRejected, Reject
from hoapstack.deploy.messages import MESSAGE_TYPES, ComVelocityCommand, EStop, Event
from hoapstack.deploy.validate import Limits, receive
from hoapstack.exceptions import HoapError

# Offsets in a "hoap2" command payload, counted from byte 0 (header included).
VERSION_AT, VELOCITY_AT = 4 + 32, 4 + 40


def rejected(payload: bytes, kind=ComVelocityCommand, **kw) -> PayloadRejected:
    with pytest.raises(PayloadRejected) as info:
        receive(kind, payload, robot_id=kw.pop("robot_id", "hoap2"), **kw)
    return info.value


def test_a_valid_command_is_received(command):
    assert receive(ComVelocityCommand, command().encode(), robot_id="hoap2") == command()


def test_the_error_is_a_hoap_error():
    assert issubclass(PayloadRejected, DeployError) and issubclass(DeployError, HoapError)


def test_another_robots_command(command):
    e = rejected(command(robot_id="other").encode())
    assert e.code is Reject.ROBOT_ID and e.reason == "robot id 'other' is not 'hoap2'"
    assert str(e) == e.reason


def test_a_robot_id_that_is_no_robot_id(command):
    data = command(robot_id="hoap2").encode().replace(b"hoap2", b"HOAP*")
    assert rejected(data).code is Reject.ROBOT_ID


@pytest.mark.parametrize("velocity", [0.2000001, -0.3, 5.0])
def test_too_fast(command, velocity):
    e = rejected(command(velocity).encode())
    assert e.code is Reject.BOUNDS and "exceeds 0.2 m/s" in e.reason


def test_the_bound_is_configurable(command):
    assert receive(ComVelocityCommand, command(0.2).encode(), robot_id="hoap2").velocity == 0.2
    e = rejected(command(0.15).encode(), limits=Limits(max_com_velocity=0.1))
    assert "exceeds 0.1 m/s" in e.reason
    with pytest.raises(ValueError):
        Limits(max_com_velocity=0.0)


def test_a_negative_decision_time():
    msg = ComVelocityCommand("hoap2", 1, 0.0, 0.0, -0.001, 0, 0.0)
    assert rejected(msg.encode()).code is Reject.BOUNDS


@pytest.mark.parametrize("value", [float("nan"), float("inf"), -float("inf")])
def test_not_finite(command, value):
    data = bytearray(command().encode())
    data[VELOCITY_AT:VELOCITY_AT + 8] = struct.pack("<d", value)
    e = rejected(bytes(data))
    assert e.code is Reject.NOT_FINITE and e.reason.startswith("velocity is ")


def test_unknown_schema_version(command):
    data = bytearray(command().encode())
    data[VERSION_AT:VERSION_AT + 2] = struct.pack("<H", 3)
    e = rejected(bytes(data))
    assert e.code is Reject.VERSION and "schema version 3" in e.reason


@pytest.mark.parametrize("header", [b"\x00\x00\x00\x00", b"\x00\x01\x00\x01", b"\x01\x00\x00\x00"])
def test_other_encapsulations(command, header):
    assert rejected(header + command().encode()[4:]).code is Reject.ENCAPSULATION


def test_trailing_bytes(command):
    # A short robot id leaves room under the size bound, so the codec sees the extra bytes.
    e = rejected(command(robot_id="a").encode() + b"\x00" * 8, robot_id="a")
    assert e.code is Reject.TRAILING and e.reason == "8 bytes after the last field"


def test_size_bounds(command):
    assert rejected(command().encode() + b"\x00" * 64).code is Reject.SIZE
    assert rejected(b"\x00\x01\x00\x00").code is Reject.SIZE


def test_a_string_without_its_nul():
    data = bytearray(EStop("hoap2", 1, 0.0, "me", "why").encode())
    assert data[-1] == 0
    data[-1] = ord("!")
    e = rejected(bytes(data), EStop)
    assert e.code is Reject.STRING


def test_a_string_longer_than_the_payload():
    data = bytearray(EStop("hoap2", 1, 0.0, "me", "why").encode())
    data[-8:-4] = struct.pack("<I", 200)  # the reason's length field, under MAX_STRING
    assert rejected(bytes(data), EStop).code is Reject.TRUNCATED


def test_an_unknown_event_level():
    e = rejected(Event("hoap2", 1, 0.0, 21, "me", "x").encode(), Event)
    assert e.code is Reject.BOUNDS and "level 21" in e.reason


# --- fuzz: whatever arrives, the only exception is PayloadRejected --------------------------

def _only_rejected(kind, payload: bytes) -> None:
    try:
        receive(kind, payload, robot_id="hoap2")
    except PayloadRejected:
        pass


@settings(max_examples=400, deadline=None)
@given(st.sampled_from(MESSAGE_TYPES), st.binary(max_size=400))
def test_random_bytes_are_rejected(kind, payload):
    _only_rejected(kind, payload)


@settings(max_examples=200, deadline=None)
@given(st.sampled_from(MESSAGE_TYPES), st.binary(min_size=4, max_size=400))
def test_random_bytes_behind_a_valid_header_are_rejected(kind, payload):
    _only_rejected(kind, b"\x00\x01\x00\x00" + payload[4:])


@pytest.mark.parametrize("kind", MESSAGE_TYPES, ids=lambda k: k.__name__)
def test_truncated_and_extended_payloads_are_rejected(kind, strategies):
    @settings(max_examples=40, deadline=None)
    @given(strategies[kind], st.data())
    def check(msg, data):
        payload = msg.encode()
        cut = data.draw(st.integers(0, len(payload) - 1))
        extra = data.draw(st.binary(min_size=1, max_size=16))
        for bad in (payload[:cut], payload + extra):
            with pytest.raises(PayloadRejected):
                receive(kind, bad, robot_id=msg.robot_id)

    check()


@pytest.mark.parametrize("kind", MESSAGE_TYPES, ids=lambda k: k.__name__)
def test_flipped_bytes_never_raise_anything_else(kind, strategies):
    @settings(max_examples=60, deadline=None)
    @given(strategies[kind], st.data())
    def check(msg, data):
        payload = bytearray(msg.encode())
        for _ in range(data.draw(st.integers(1, 4))):
            payload[data.draw(st.integers(0, len(payload) - 1))] = data.draw(st.integers(0, 255))
        _only_rejected(kind, bytes(payload))

    check()


def test_an_estop_ack_naming_no_known_actor():
    from hoapstack.deploy.messages import EStopAck

    ack = EStopAck("hoap2", 1, 0.0, 7, "estop@host", 10, 11, 0.011, 3)
    e = rejected(ack.encode(), EStopAck)
    assert e.code is Reject.BOUNDS and "held_by 3" in e.reason
