"""A message link over a byte port: framing, decoding, sequence numbers and health counters.

Both ends of the HOAP-2 wire use it: the host backend over pyserial
(:class:`SerialPort`, a device path or any pyserial URL) and the emulator over
the master side of a pseudo-terminal (:class:`FdPort`). A :class:`Link` never
raises for what arrives: bad bytes are counted in :class:`LinkCounters` and
skipped. It raises :class:`LinkLost` only when the port itself fails.
"""

from __future__ import annotations

import errno
import os
import select
from dataclasses import dataclass

from hoapstack.hal.exceptions import HalError
from hoapstack.hal.wire import protocol as P
from hoapstack.hal.wire.framing import FramingCounters, StreamDecoder


class LinkError(HalError):
    """Root of link errors (the port, the peer's answers)."""


class LinkLost(LinkError):
    """The port failed or the peer went silent past its deadline."""


@dataclass
class LinkCounters(FramingCounters):
    """Health of one link since it was made (kept across reconnects).

    The framing-level counts (inherited from
    :class:`~hoapstack.hal.wire.framing.FramingCounters`) are written by the link's
    :class:`~hoapstack.hal.wire.framing.StreamDecoder`;
    ``protocol_errors`` are frames with a good CRC but a wrong size or type,
    ``version_errors`` frames of another protocol version, ``seq_gaps`` frames
    the peer sent that never arrived, ``timeouts`` waits for an answer that
    ran out, ``retries`` commands sent again, ``duplicates`` answers to a
    command already answered, ``reconnects`` sessions opened after the first.
    """

    protocol_errors: int = 0
    version_errors: int = 0
    seq_gaps: int = 0
    timeouts: int = 0
    retries: int = 0
    duplicates: int = 0
    reconnects: int = 0
    watchdog_trips: int = 0

    def as_dict(self) -> dict[str, int]:
        """The counts by name, a copy (read on every tick: a shallow copy, not a deep asdict)."""
        return dict(self.__dict__)

    @property
    def errors(self) -> int:
        """Everything that indicates a sick link (a change means LINK_ERROR)."""
        return (self.crc_errors + self.framing_errors + self.overflows + self.protocol_errors
                + self.version_errors + self.timeouts)


class FdPort:
    """A byte port over a file descriptor (the emulator's pty master)."""

    def __init__(self, fd: int):
        self.fd = fd

    def write(self, data: bytes) -> None:
        view = memoryview(data)
        while view:
            try:
                n = os.write(self.fd, view)
            except BlockingIOError:
                select.select([], [self.fd], [], 0.01)
                continue
            except OSError as err:
                raise LinkLost(f"write failed: {err.strerror}") from err
            view = view[n:]

    def read_some(self, timeout: float) -> bytes:
        """Bytes available within ``timeout`` [s] (possibly none)."""
        ready, _, _ = select.select([self.fd], [], [], max(timeout, 0.0))
        if not ready:
            return b""
        try:
            return os.read(self.fd, 4096)
        except BlockingIOError:
            return b""
        except OSError as err:
            if err.errno == errno.EIO:  # the other side of the pty is closed: nobody listens
                return b""
            raise LinkLost(f"read failed: {err.strerror}") from err

    def close(self) -> None:
        pass


class SerialPort:
    """A byte port through pyserial: a device path (``/dev/ttyUSB0``) or a URL (``socket://``).

    Args:
        url: what :func:`serial.serial_for_url` opens.
        baud: line rate [bit/s] (a pseudo-terminal ignores it).
    """

    def __init__(self, url: str, baud: int):
        import serial  # pyserial; imported here so the protocol works without it

        self._serial_error = serial.SerialException
        try:
            # exclusive: a second host on the same robot is refused, not interleaved
            self.ser = serial.serial_for_url(url, baudrate=baud, timeout=0, write_timeout=0.1,
                                             exclusive=True)
        except (serial.SerialException, OSError, ValueError) as err:
            raise LinkLost(f"cannot open {url}: {err}") from err
        try:
            self.fd: int | None = self.ser.fileno()
        except (AttributeError, NotImplementedError, OSError, ValueError,
                serial.SerialException):  # io.UnsupportedOperation is OSError + ValueError
            self.fd = None  # a URL handler without a descriptor: use pyserial's timeouts
        self._timeout: float | None = 0.0

    def write(self, data: bytes) -> None:
        try:
            self.ser.write(data)
        except (self._serial_error, OSError) as err:
            raise LinkLost(f"write failed: {err}") from err

    def read_some(self, timeout: float) -> bytes:
        """Bytes available within ``timeout`` [s] (possibly none)."""
        timeout = max(timeout, 0.0)
        try:
            if self.fd is not None:
                ready, _, _ = select.select([self.fd], [], [], timeout)
                if not ready:
                    return b""
                data = os.read(self.fd, 4096)
                if not data:
                    raise LinkLost("the device closed the line")
                return data
            if self._timeout != timeout:  # pyserial reconfigures the port on every change
                self.ser.timeout = self._timeout = timeout
            data = self.ser.read(1)
            return data + self.ser.read(self.ser.in_waiting) if data else data
        except (self._serial_error, OSError) as err:
            raise LinkLost(f"read failed: {err}") from err

    def flush_input(self) -> None:
        try:
            self.ser.reset_input_buffer()
        except (self._serial_error, OSError):
            pass

    def close(self) -> None:
        try:
            self.ser.close()
        except (self._serial_error, OSError):
            pass


class Link:
    """Send and receive protocol messages over a port.

    Args:
        port: a :class:`SerialPort` or :class:`FdPort`.
        version: protocol version written in sent headers (tests use another to
            play a mismatched peer).
        counters: counters to continue (after a reconnect), or new ones.
    """

    def __init__(self, port: SerialPort | FdPort, version: int = P.PROTOCOL_VERSION,
                 counters: LinkCounters | None = None):
        self.port = port
        self.version = version
        self.counters = counters if counters is not None else LinkCounters()
        self.decoder = StreamDecoder()
        self._framing_base = self._framing_snapshot()
        self.tx_seq = 0
        self.rx_seq: int | None = None
        self.foreign_versions: set[int] = set()

    def send(self, msg: P.Message, seq: int | None = None) -> int:
        """Send ``msg`` with the next seq (or the given one, for a retry); returns the seq."""
        if seq is None:
            seq = self.tx_seq
            self.tx_seq = (self.tx_seq + 1) & 0xFFFF
        self.port.write(P.encode(msg, seq, self.version))
        return seq

    def poll(self, timeout: float) -> list[tuple[int, P.Message]]:
        """Messages that arrive within ``timeout`` [s] (returns as soon as some did)."""
        data = self.port.read_some(timeout)
        return self.receive(data) if data else []

    def receive(self, data: bytes) -> list[tuple[int, P.Message]]:
        """Decode received bytes; bad frames are counted and skipped."""
        out = []
        for body in self.decoder.feed(data):
            try:
                seq, msg = P.decode_body(body)
            except P.VersionError as err:
                self.counters.version_errors += 1
                self.foreign_versions.add(err.version)
                continue
            except P.ProtocolError:
                self.counters.protocol_errors += 1
                continue
            self.counters.seq_gaps += P.seq_gap(self.rx_seq, seq)
            self.rx_seq = seq
            out.append((seq, msg))
        self._sync_framing()
        return out

    def _framing_snapshot(self) -> tuple[int, ...]:
        f = self.decoder.counters
        return (f.frames, f.crc_errors, f.framing_errors, f.overflows, f.resyncs,
                f.bytes_discarded)

    def _sync_framing(self) -> None:
        now = self._framing_snapshot()
        c = self.counters
        deltas = [a - b for a, b in zip(now, self._framing_base, strict=True)]
        c.frames += deltas[0]
        c.crc_errors += deltas[1]
        c.framing_errors += deltas[2]
        c.overflows += deltas[3]
        c.resyncs += deltas[4]
        c.bytes_discarded += deltas[5]
        self._framing_base = now

    def close(self) -> None:
        self.port.close()
