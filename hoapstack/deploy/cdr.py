"""A small CDR codec: little-endian XCDR1 (plain CDR), as ROS 2 puts it on the wire.

Only what the hoapstack messages use: ``bool``, ``uint8``, ``uint16``, ``uint32``,
``uint64``, ``float64``, ``string`` and fixed or variable arrays of ``float64``.

Layout rules (OMG CDR, version 1 encapsulation):

- a payload starts with the encapsulation header ``00 01 00 00`` (CDR_LE, no options);
- each primitive is aligned to its own size (1, 2, 4 or 8 bytes), counted from the first
  byte *after* the header, with zero padding;
- a string is a ``uint32`` length that counts the terminating NUL, the UTF-8 bytes, the NUL;
- a sequence (``float64[]``) is a ``uint32`` element count then the elements;
- a fixed array (``float64[3]``) is the elements only, aligned as one element.

The reader raises :class:`~hoapstack.deploy.errors.PayloadRejected` for any malformed
input and nothing else, so a receiver needs to catch one error type.
"""

from __future__ import annotations

import math
import struct

from hoapstack.deploy.errors import PayloadRejected, Reject

ENCAPSULATION = b"\x00\x01\x00\x00"
"""CDR_LE encapsulation header with zero options."""

_FORMATS = {"bool": "?", "uint8": "B", "uint16": "H", "uint32": "I", "uint64": "Q",
            "float64": "d"}
_STRUCTS = {name: struct.Struct("<" + fmt) for name, fmt in _FORMATS.items()}
_U32 = _STRUCTS["uint32"]


class CdrWriter:
    """Builds one CDR payload, header included."""

    def __init__(self) -> None:
        self._buf = bytearray(ENCAPSULATION)

    def _align(self, size: int) -> None:
        # Alignment is relative to the payload after the 4-byte header.
        self._buf.extend(b"\x00" * (-(len(self._buf) - 4) % size))

    def primitive(self, kind: str, value: int | float | bool) -> None:
        """Append one ``bool``/``uintN``/``float64`` value."""
        st = _STRUCTS[kind]
        self._align(st.size)
        self._buf.extend(st.pack(value))

    def string(self, value: str) -> None:
        data = value.encode("utf-8")
        self.primitive("uint32", len(data) + 1)
        self._buf.extend(data + b"\x00")

    def float64_array(self, values: tuple[float, ...], *, with_count: bool) -> None:
        """Append a ``float64[N]`` (``with_count=False``) or a ``float64[]`` sequence."""
        if with_count:
            self.primitive("uint32", len(values))
        self._align(8)
        self._buf.extend(struct.pack(f"<{len(values)}d", *values))

    def getvalue(self) -> bytes:
        return bytes(self._buf)


class CdrReader:
    """Reads one CDR payload field by field; :meth:`finish` checks nothing is left over.

    Args:
        data: the whole payload, header included.
        max_string: the longest string accepted [bytes, without the NUL].
    """

    def __init__(self, data: bytes, *, max_string: int = 4096):
        if len(data) < 4 or data[:4] != ENCAPSULATION:
            raise PayloadRejected(Reject.ENCAPSULATION,
                                  f"encapsulation header {bytes(data[:4]).hex(' ')!r} "
                                  f"is not '00 01 00 00' (CDR little-endian)")
        self._data, self._pos, self._max_string = memoryview(data), 4, max_string

    def _take(self, size: int, align: int, what: str) -> int:
        self._pos += -(self._pos - 4) % align
        start = self._pos
        if start + size > len(self._data):
            raise PayloadRejected(Reject.TRUNCATED,
                                  f"{what} needs {size} bytes at offset {start}, "
                                  f"payload has {len(self._data)}")
        self._pos += size
        return start

    def primitive(self, kind: str, what: str) -> int | float:
        """Read one ``uintN``/``float64`` value (``bool``: see :meth:`boolean`)."""
        st = _STRUCTS[kind]
        value: int | float = st.unpack_from(self._data, self._take(st.size, st.size, what))[0]
        return value

    def boolean(self, what: str) -> bool:
        byte = self._data[self._take(1, 1, what)]
        if byte > 1:  # struct's "?" would take any non-zero byte as True
            raise PayloadRejected(Reject.BOOL, f"{what}: bool byte {byte} is not 0 or 1")
        return bool(byte)

    def string(self, what: str) -> str:
        n = _U32.unpack_from(self._data, self._take(4, 4, what))[0]
        if n == 0 or n - 1 > self._max_string:
            raise PayloadRejected(Reject.STRING, f"{what}: string length {n} (with NUL) is not "
                                                 f"in 1..{self._max_string + 1}")
        start = self._take(n, 1, what)
        raw = bytes(self._data[start:start + n])
        if raw[-1] != 0 or 0 in raw[:-1]:
            raise PayloadRejected(Reject.STRING, f"{what}: string is not NUL-terminated "
                                                 f"exactly once")
        try:
            return raw[:-1].decode("utf-8")
        except UnicodeDecodeError as e:
            raise PayloadRejected(Reject.STRING, f"{what}: not UTF-8 ({e.reason})") from None

    def float64_array(self, what: str, n: int | None, max_len: int = 1024) -> tuple[float, ...]:
        """Read ``float64[n]``, or a ``float64[]`` sequence (at most ``max_len``) if n is None."""
        if n is None:
            n = _U32.unpack_from(self._data, self._take(4, 4, what))[0]
            if n > max_len:
                raise PayloadRejected(Reject.SIZE, f"{what}: {n} elements, at most {max_len}")
        start = self._take(8 * n, 8, what)
        return struct.unpack_from(f"<{n}d", self._data, start)

    def finish(self) -> None:
        """Raise if any byte is left after the last field."""
        if self._pos != len(self._data):
            raise PayloadRejected(Reject.TRAILING, f"{len(self._data) - self._pos} bytes after "
                                                   f"the last field")


def check_finite(name: str, values: float | tuple[float, ...]) -> None:
    """Raise :class:`PayloadRejected` (``NOT_FINITE``) if any value is NaN or infinite."""
    for v in values if isinstance(values, tuple) else (values,):
        if not math.isfinite(v):
            raise PayloadRejected(Reject.NOT_FINITE, f"{name} is {v!r}, not finite")
