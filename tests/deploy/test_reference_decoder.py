"""Our CDR bytes against an independent implementation: mcap_ros2 (mcap-ros2-support).

It reads our ``ros2msg`` definition text (as Foxglove would from the MCAP schema record),
decodes our bytes to the same values, and encodes the same values to the same bytes.
"""

from __future__ import annotations

import dataclasses
import io

import pytest
from hypothesis import given, settings

from hoapstack.deploy.messages import MESSAGE_TYPES

mcap_ros2 = pytest.importorskip("mcap_ros2")
from mcap.reader import make_reader  # noqa: E402
from mcap.writer import Writer  # noqa: E402
from mcap_ros2._dynamic import serialize_dynamic  # noqa: E402
from mcap_ros2.decoder import DecoderFactory  # noqa: E402


def _as_dict(msg) -> dict:
    d = dataclasses.asdict(msg)
    d["schema_version"] = msg.SCHEMA_VERSION
    return {k: list(v) if isinstance(v, tuple) else v for k, v in d.items()}


def _through_mcap(msgs) -> list:
    """Write ``msgs`` to an in-memory MCAP file (one schema+channel each), read them back."""
    buf = io.BytesIO()
    w = Writer(buf)
    w.start()
    for i, m in enumerate(msgs):
        schema = w.register_schema(m.NAME, "ros2msg", m.definition().encode())
        channel = w.register_channel(f"/hoap/test/{i}", "cdr", schema)
        w.add_message(channel, log_time=i, data=m.encode(), publish_time=i)
    w.finish()
    buf.seek(0)
    reader = make_reader(buf, decoder_factories=[DecoderFactory()])
    return [decoded for _, _, _, decoded in reader.iter_decoded_messages()]


@pytest.mark.parametrize("kind", MESSAGE_TYPES, ids=lambda k: k.__name__)
def test_mcap_ros2_decodes_our_bytes(kind, strategies):
    @settings(max_examples=30, deadline=None)
    @given(strategies[kind])
    def check(msg):
        (decoded,) = _through_mcap([msg])
        for name, value in _as_dict(msg).items():
            assert getattr(decoded, name) == value, name

    check()


@pytest.mark.parametrize("kind", MESSAGE_TYPES, ids=lambda k: k.__name__)
def test_mcap_ros2_encodes_our_bytes(kind, strategies):
    encode = serialize_dynamic(kind.NAME, kind.definition())[kind.NAME]

    @settings(max_examples=50, deadline=None)
    @given(strategies[kind])
    def check(msg):
        assert encode(_as_dict(msg)) == msg.encode()

    check()


@pytest.mark.parametrize("kind", MESSAGE_TYPES, ids=lambda k: k.__name__)
def test_the_ros_parser_reads_our_definitions(kind):
    """The rosidl parser (vendored in mcap_ros2) sees our fields and constants, in order."""
    from mcap_ros2._vendor.rosidl_adapter.parser import parse_message_string

    package, _, name = kind.NAME.split("/")
    spec = parse_message_string(package, name, kind.definition())
    header = ["robot_id", "seq", "stamp", "schema_version"]
    assert [f.name for f in spec.fields] == header + [n for n, _, _ in kind.body()]
    assert [f"{c.type} {c.name}={c.value}" for c in spec.constants] == list(kind.CONSTANTS)
