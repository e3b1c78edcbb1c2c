"""Byte framing of the HOAP-2 wire: COBS with a 0x00 delimiter and a CRC-32 trailer.

Every frame travels as ``COBS(body + crc32(body)) + b"\\x00"``. COBS
(Consistent Overhead Byte Stuffing, Cheshire & Baker 1999) removes every zero
byte from the encoded frame at a cost of at most one byte per 254, so a zero
on the wire always ends a frame. A receiver that lost its place, because of
line noise, a dropped byte or a late start, throws away the bytes up to the
next zero and is back in step on the next frame: resynchronisation needs no
timing and no search.

:class:`StreamDecoder` turns an arbitrary byte stream into checked frame bodies
and counts everything it rejects; :mod:`hoapstack.hal.wire.protocol` gives the
bodies their meaning.
"""

from __future__ import annotations

import struct
import zlib
from dataclasses import dataclass

from hoapstack.hal.exceptions import HalError

DELIMITER = b"\x00"
CRC = struct.Struct("<I")
MAX_BODY = 250  # the largest message body of the protocol, with room to spare [bytes]
MAX_ENCODED = MAX_BODY + CRC.size + (MAX_BODY + CRC.size) // 254 + 2


class FramingError(HalError):
    """A chunk between delimiters that is not a valid COBS frame."""


def cobs_encode(data: bytes) -> bytes:
    """COBS-encode ``data``: the output has no zero byte.

    Each zero-free run of up to 254 bytes is prefixed by a code byte, one more
    than its length; a code of 0xFF means "254 bytes and no zero follows".
    """
    out = bytearray()
    for block in data.split(b"\x00"):
        # a zero-free block longer than 254 bytes is cut into 254-byte runs with code 0xFF
        while len(block) >= 254:
            out.append(0xFF)
            out += block[:254]
            block = block[254:]
        out.append(len(block) + 1)
        out += block
    return bytes(out)


def cobs_decode(data: bytes) -> bytes:
    """Invert :func:`cobs_encode`; raises :class:`FramingError` on a malformed chunk."""
    if data.find(0) >= 0:
        raise FramingError("zero byte inside a COBS frame")
    out = bytearray()
    i, n = 0, len(data)
    while i < n:
        code = data[i]
        end = i + code
        if end > n:
            raise FramingError(f"COBS code {code} at {i} runs past the end ({n} bytes)")
        out += data[i + 1:end]
        if code != 0xFF and end < n:
            out.append(0)
        i = end
    return bytes(out)


def encode_frame(body: bytes) -> bytes:
    """Wire bytes of one frame: ``COBS(body + crc32(body)) + 0x00``."""
    if len(body) > MAX_BODY:
        raise FramingError(f"frame body of {len(body)} bytes exceeds {MAX_BODY}")
    return cobs_encode(body + CRC.pack(zlib.crc32(body))) + DELIMITER


def decode_chunk(chunk: bytes) -> bytes:
    """Check one delimiter-free chunk and return its body.

    Raises:
        FramingError: malformed COBS, too short or too long.
        CrcError: the CRC-32 does not match.
    """
    if len(chunk) > MAX_ENCODED:
        raise FramingError(f"chunk of {len(chunk)} bytes exceeds {MAX_ENCODED}")
    raw = cobs_decode(chunk)
    if len(raw) < CRC.size + 1:
        raise FramingError(f"frame of {len(raw)} bytes is too short")
    body, (crc,) = raw[:-CRC.size], CRC.unpack_from(raw, len(raw) - CRC.size)
    if zlib.crc32(body) != crc:
        raise CrcError(f"CRC mismatch: frame says {crc:08x}, body gives {zlib.crc32(body):08x}")
    return body


class CrcError(FramingError):
    """A well-formed frame whose CRC-32 does not match its body."""


@dataclass
class FramingCounters:
    """What a :class:`StreamDecoder` accepted and rejected since it was made.

    Attributes:
        frames: chunks that decoded to a checked body.
        crc_errors: chunks with a bad CRC-32.
        framing_errors: chunks with malformed COBS or a wrong size.
        overflows: runs of more than ``MAX_ENCODED`` bytes without a delimiter.
        resyncs: times the decoder threw bytes away and restarted at the next
            delimiter (one per rejected chunk or overflow).
        bytes_discarded: bytes thrown away.
    """

    frames: int = 0
    crc_errors: int = 0
    framing_errors: int = 0
    overflows: int = 0
    resyncs: int = 0
    bytes_discarded: int = 0

    @property
    def rejected(self) -> int:
        return self.crc_errors + self.framing_errors + self.overflows


class StreamDecoder:
    """Split a byte stream at zero bytes and check each chunk.

    Empty chunks (delimiters in a row, as a sender may use to flush the line)
    are idle, not errors. A chunk that grows past ``MAX_ENCODED`` bytes without
    a delimiter is dropped at once and counted as an overflow, so garbage
    without zeros cannot grow the buffer.
    """

    def __init__(self):
        self.counters = FramingCounters()
        self._buffer = bytearray()
        self._overflowing = False

    def feed(self, data: bytes) -> list[bytes]:
        """Add received bytes; returns the checked bodies of the frames they completed."""
        bodies: list[bytes] = []
        buf = self._buffer
        buf += data
        start = 0
        while True:
            end = buf.find(0, start)
            if end < 0:
                break
            if self._overflowing:
                self.counters.bytes_discarded += end - start
                self._overflowing = False
            elif end > start:
                self._take(bytes(buf[start:end]), bodies)
            start = end + 1
        del buf[:start]
        if len(buf) > MAX_ENCODED:
            c = self.counters
            c.bytes_discarded += len(buf)
            if not self._overflowing:
                c.overflows += 1
                c.resyncs += 1
            self._overflowing = True
            buf.clear()
        return bodies

    def _take(self, chunk: bytes, bodies: list[bytes]) -> None:
        c = self.counters
        try:
            bodies.append(decode_chunk(chunk))
            c.frames += 1
        except CrcError:
            c.crc_errors += 1
            c.resyncs += 1
            c.bytes_discarded += len(chunk) + 1
        except FramingError:
            c.framing_errors += 1
            c.resyncs += 1
            c.bytes_discarded += len(chunk) + 1

    def reset(self) -> None:
        """Forget buffered bytes (after a reconnect); the counters stay."""
        self._buffer.clear()
        self._overflowing = False
