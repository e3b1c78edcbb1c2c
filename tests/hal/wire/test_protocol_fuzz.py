"""Fuzz: 100 000 random and mutated frames through the host's receive path."""

from __future__ import annotations

import random

from hoapstack.hal.wire import protocol as P
from hoapstack.hal.wire.link import Link

N_BAD = 100_000


class _NullPort:
    def write(self, data: bytes) -> None:
        pass

    def read_some(self, timeout: float) -> bytes:
        return b""

    def close(self) -> None:
        pass


def _good(rng: random.Random, seq: int) -> bytes:
    counts = tuple(rng.randrange(-300_000, 300_000) for _ in range(P.N_JOINTS))
    msg = P.StateReport(seq * 1000, 1, seq, counts, (900,) * 8, (0, 0, 0), (0, 0, 9810))
    return P.encode(msg, seq)


def _mutate(rng: random.Random, frame: bytes) -> bytes:
    """A damaged copy of an encoded frame (delimiter removed): flips, cuts, inserts, swaps."""
    buf = bytearray(frame[:-1])
    for _ in range(rng.randrange(1, 4)):
        op = rng.randrange(5)
        i = rng.randrange(len(buf)) if buf else 0
        if op == 0 and buf:
            buf[i] ^= 1 << rng.randrange(8)
        elif op == 1:
            del buf[i:i + rng.randrange(1, 20)]
        elif op == 2:
            buf[i:i] = bytes(rng.randrange(256) for _ in range(rng.randrange(1, 8)))
        elif op == 3 and len(buf) > 2:
            j = rng.randrange(len(buf))
            buf[i], buf[j] = buf[j], buf[i]
        else:
            buf = buf[:i]
    if bytes(buf) == frame[:-1]:  # a swap of equal bytes changed nothing: damage it for sure
        buf.append(rng.randrange(1, 256))
    return bytes(buf)


def _garbage(rng: random.Random) -> bytes:
    return rng.randbytes(rng.randrange(1, 300))


def test_fuzz_rejects_counts_and_resyncs():
    """No crash; every bad chunk is rejected and counted; each good frame after garbage decodes."""
    rng = random.Random(6)
    link = Link(_NullPort())
    expected_bad = 0
    good_seq, stream = 0, []
    received: list[int] = []
    for k in range(N_BAD):
        frame = _good(rng, good_seq)
        bad = _mutate(rng, frame) if k % 2 else _garbage(rng)
        # the bad bytes end at the next delimiter; zeros inside them cut more bad chunks
        pieces = [p for p in bad.split(b"\x00") if p]
        expected_bad += len(pieces)
        stream.append(bad + b"\x00")
        if k % 10 == 9:  # a good frame right after garbage: the decoder must be back in step
            stream.append(frame)
            good_seq += 1
        if len(stream) > 200:
            received += [m.ack for _, m in _feed(link, rng, b"".join(stream))]
            stream.clear()
    received += [m.ack for _, m in _feed(link, rng, b"".join(stream))]
    c = link.counters
    assert received == list(range(good_seq))
    rejected = c.crc_errors + c.framing_errors + c.overflows + c.protocol_errors
    # a mutated frame that still passes CRC-32 would be a 2^-32 event per chunk
    assert rejected + c.version_errors == expected_bad
    assert c.frames - c.protocol_errors - c.version_errors == good_seq
    assert c.resyncs == c.crc_errors + c.framing_errors + c.overflows
    assert c.crc_errors > 1000 and c.framing_errors > 1000


def _feed(link: Link, rng: random.Random, data: bytes):
    """Feed ``data`` in random-sized reads, as a serial port would deliver it."""
    out, i = [], 0
    while i < len(data):
        n = rng.randrange(1, 600)
        out += link.receive(data[i:i + n])
        i += n
    return out
