"""Wire protocol: COBS framing, CRC, message layouts, counts <-> radians (property-based)."""

from __future__ import annotations

import math
import struct
import zlib

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hoapstack.hal.wire import protocol as P
from hoapstack.hal.wire.framing import (
    CrcError,
    FramingError,
    StreamDecoder,
    cobs_decode,
    cobs_encode,
    decode_chunk,
    encode_frame,
)

i32 = st.integers(-(2**31), 2**31 - 1)
u16 = st.integers(0, 0xFFFF)
i16 = st.integers(-32768, 32767)
seqs = st.integers(0, 0xFFFF)

messages = st.one_of(
    st.builds(P.Hello, st.integers(0, 0xFFFF), st.integers(0, 255)),
    st.builds(P.Servo, st.booleans(), u16, st.sampled_from(list(P.OnLoss))),
    st.builds(P.Target, st.tuples(*[i32] * P.N_JOINTS)),
    st.just(P.Heartbeat()),
    st.builds(P.Estop, st.booleans()),
    st.builds(P.Version, u16, st.integers(0, 255), st.binary(min_size=8, max_size=8),
              st.binary(min_size=8, max_size=8),
              st.text(st.characters(min_codepoint=33, max_codepoint=126), max_size=16)),
    st.builds(P.StateReport, st.integers(0, 2**32 - 1), u16, u16, st.tuples(*[i32] * P.N_JOINTS),
              st.tuples(*[u16] * P.N_SOLE), st.tuples(i16, i16, i16), st.tuples(i16, i16, i16)),
    st.builds(P.Fault, u16, u16, i32),
)


@settings(max_examples=300, deadline=None)
@given(st.binary(max_size=800))
def test_cobs_round_trip_has_no_zero(data):
    """COBS decodes back to the input and its output never contains the delimiter."""
    encoded = cobs_encode(data)
    assert 0 not in encoded
    assert len(encoded) <= len(data) + len(data) // 254 + 1
    assert cobs_decode(encoded) == data


@settings(max_examples=300, deadline=None)
@given(messages, seqs)
def test_message_round_trip(msg, seq):
    """Every message type encodes to one zero-terminated frame that decodes to itself."""
    wire = P.encode(msg, seq)
    assert wire.endswith(b"\x00") and wire.count(0) == 1
    bodies = StreamDecoder().feed(wire)
    assert len(bodies) == 1
    assert P.decode_body(bodies[0]) == (seq, msg)


@settings(max_examples=100, deadline=None)
@given(st.lists(st.tuples(messages, seqs), min_size=1, max_size=20), st.data())
def test_stream_split_anywhere(pairs, data):
    """A stream cut into arbitrary pieces yields the same frames in order."""
    wire = b"".join(P.encode(m, s) for m, s in pairs)
    cuts = sorted(data.draw(st.lists(st.integers(0, len(wire)), max_size=10)))
    decoder, out = StreamDecoder(), []
    for a, b in zip([0, *cuts], [*cuts, len(wire)], strict=True):
        out += decoder.feed(wire[a:b])
    assert [P.decode_body(b) for b in out] == [(s, m) for m, s in pairs]
    assert decoder.counters.rejected == 0


def test_state_layout_is_little_endian_fixed():
    """A STATE body is header + 120 bytes, fields little-endian at fixed offsets."""
    s = P.StateReport(0x01020304, 1, 7, tuple(range(21)), (5,) * 8, (1, -1, 2), (0, 0, 9810))
    body = P.encode_body(s, 0x0A0B)
    assert body[:4] == bytes([P.PROTOCOL_VERSION, P.MsgType.STATE, 0x0B, 0x0A])
    assert len(body) == 4 + 120
    assert body[4:8] == bytes([4, 3, 2, 1])
    assert struct.unpack_from("<i", body, 4 + 8 + 4 * 20)[0] == 20


def test_crc_detects_flipped_bit():
    """Flipping any single bit of a frame body is caught by the CRC or the framing."""
    body = P.encode_body(P.Target(tuple(range(21))), 3)
    raw = bytearray(body + struct.pack("<I", zlib.crc32(body)))
    for i in range(len(raw)):
        for bit in range(8):
            bad = bytearray(raw)
            bad[i] ^= 1 << bit
            with pytest.raises(FramingError):
                decode_chunk(cobs_encode(bytes(bad)))


def test_crc_error_is_counted_as_such():
    """A frame with a wrong CRC is rejected and counted as a CRC error and a resync."""
    body = P.encode_body(P.Heartbeat(), 1)
    bad = cobs_encode(body + struct.pack("<I", zlib.crc32(body) ^ 1)) + b"\x00"
    decoder = StreamDecoder()
    assert decoder.feed(bad + P.encode(P.Heartbeat(), 2)) != []
    c = decoder.counters
    assert (c.crc_errors, c.resyncs, c.frames) == (1, 1, 1)
    with pytest.raises(CrcError):
        decode_chunk(bad[:-1])


def test_overflow_without_delimiter_is_bounded():
    """Zero-free garbage longer than any frame is dropped once, and the next frame decodes."""
    decoder = StreamDecoder()
    for _ in range(50):
        assert decoder.feed(b"\x55" * 100) == []
    assert len(decoder._buffer) <= 400
    out = decoder.feed(b"\x00" + P.encode(P.Heartbeat(), 9))
    assert [P.decode_body(b) for b in out] == [(9, P.Heartbeat())]
    assert decoder.counters.overflows == 1


def test_wrong_version_and_size_are_refused():
    """A frame of another protocol version or with a wrong payload size raises clearly."""
    with pytest.raises(P.VersionError, match="protocol version 2; this host speaks version 1"):
        P.decode_body(P.encode_body(P.Heartbeat(), 0, version=2))
    body = P.encode_body(P.Target((0,) * 21), 0)
    with pytest.raises(P.ProtocolError, match="TARGET payload of 83 bytes; expected 84"):
        P.decode_body(body[:-1])
    with pytest.raises(P.ProtocolError, match="unknown message type 0x7f"):
        P.decode_body(bytes([1, 0x7F, 0, 0]))


def test_encode_frame_refuses_oversized_body():
    """A body longer than the protocol allows is refused on the sending side."""
    with pytest.raises(FramingError, match="exceeds"):
        encode_frame(bytes(400))


@pytest.mark.parametrize("prev, seq, gap", [(None, 5, 0), (4, 5, 0), (4, 7, 2),
                                            (0xFFFF, 0, 0), (0xFFFE, 1, 2), (5, 5, 0), (5, 3, 0)])
def test_seq_gap(prev, seq, gap):
    """Sequence gaps count the missing frames across the 16-bit wrap, never duplicates."""
    assert P.seq_gap(prev, seq) == gap


@settings(max_examples=200, deadline=None)
@given(st.data())
def test_counts_round_trip(calibration, model, data):
    """Radians -> counts -> radians is exact to half a count; counts -> radians -> counts exact."""
    q = np.array([data.draw(st.floats(lo, hi)) for lo, hi in zip(model.lower, model.upper,
                                                                   strict=True)])
    counts = calibration.to_counts(q)
    assert counts.dtype == np.int32
    back = calibration.from_counts(counts)
    assert np.all(np.abs(back - q) <= 0.5 * calibration.resolution_rad + 1e-12)
    c = np.array(data.draw(st.lists(st.integers(-400_000, 400_000), min_size=21, max_size=21)))
    assert np.array_equal(calibration.to_counts(calibration.from_counts(c)), c)


def test_counts_follow_wire_order_and_sign(calibration, model):
    """A joint's angle lands in its wire slot with its sign: 1 degree is 209 counts."""
    q = np.zeros(21)
    q[model.joint_index("l_hip_roll")] = math.radians(1.0)
    counts = calibration.to_counts(q)
    slot = calibration.wire_order.index("l_hip_roll")
    assert counts[slot] == -209  # the left hip roll counts backwards on this robot
    assert np.count_nonzero(counts) == 1


def test_calibration_hash_sees_offsets(calibration):
    """The calibration hash changes with a zero offset and ignores servo gains."""
    import dataclasses

    offset = np.array(calibration.offset_counts)
    offset[3] += 1
    moved = dataclasses.replace(calibration, offset_counts=offset)
    regained = dataclasses.replace(calibration, kp=calibration.kp * 2)
    assert P.calibration_hash(moved) != P.calibration_hash(calibration)
    assert P.calibration_hash(regained) == P.calibration_hash(calibration)
