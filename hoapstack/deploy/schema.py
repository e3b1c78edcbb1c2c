"""Message base class: a frozen dataclass whose fields say their ROS 2 type.

Each message type lists its fields once, with :func:`wire`; from that one list come the
CDR encoder and decoder (:mod:`.cdr`), the ``ros2msg`` definition text that goes into the
MCAP schema record, and the payload size bounds. So the definition Foxglove reads and the
bytes we send cannot drift apart.

Every message starts with the common header (written by this class, not by the types):

- ``string robot_id``: the robot the message is from or for;
- ``uint64 seq``: the sender's counter on this key, +1 per message;
- ``float64 stamp``: the sender's clock when it sent the message [s];
- ``uint16 schema_version``: the type's :attr:`Message.SCHEMA_VERSION`.

The header is flat (four fields, not a nested ``Header`` type): the CDR bytes are the same
either way and the definition needs no dependent type.
"""

from __future__ import annotations

import dataclasses
import functools
import re
from typing import Any, ClassVar, Self

from hoapstack.deploy.cdr import CdrReader, CdrWriter, check_finite
from hoapstack.deploy.errors import InvalidRobotId, PayloadRejected, Reject
from hoapstack.deploy.keys import check_robot_id

_UINT_BITS = {"uint8": 8, "uint16": 16, "uint32": 32, "uint64": 64}
_ARRAY = re.compile(r"float64\[(\d*)\]")
_HEADER = (("string", "robot_id", "robot this message is from or for, [a-z0-9_-]{1,32}"),
           ("uint64", "seq", "sender's counter on this key, +1 per message"),
           ("float64", "stamp", "[s] sender's clock when sent"),
           ("uint16", "schema_version", "version of this definition"))
MAX_ROBOT_ID = 32


def wire(ros_type: str, doc: str) -> Any:
    """Declare a message field of ROS 2 type ``ros_type``, documented by ``doc`` (with units).

    Types: ``bool``, ``uint8``..``uint64``, ``float64``, ``string``, ``float64[N]``,
    ``float64[]``.
    """
    if ros_type not in _UINT_BITS and ros_type not in ("bool", "float64", "string") \
            and not _ARRAY.fullmatch(ros_type):
        raise TypeError(f"unsupported field type {ros_type!r}")
    return dataclasses.field(metadata={"ros": ros_type, "doc": doc})


@dataclasses.dataclass(frozen=True)
class Message:
    """Base of the hoapstack messages: the header fields and the codec.

    Subclasses set :attr:`NAME` (``hoapstack_msgs/msg/<Type>``), :attr:`SCHEMA_VERSION`,
    optionally :attr:`CONSTANTS` (``ros2msg`` constant lines) and :attr:`MAX_STRING`, and
    declare their fields with :func:`wire`.
    """

    NAME: ClassVar[str] = ""
    SCHEMA_VERSION: ClassVar[int] = 1
    CONSTANTS: ClassVar[tuple[str, ...]] = ()
    MAX_STRING: ClassVar[int] = 256
    """Longest string field accepted on receipt [UTF-8 bytes]."""
    MAX_SEQUENCE: ClassVar[int] = 64
    """Most elements in a ``float64[]`` field."""

    robot_id: str
    seq: int
    stamp: float

    def __post_init__(self) -> None:
        # Normalise and check once here, so encode() never fails half-way.
        check_robot_id(self.robot_id)
        for name, kind, n in self._plan(header=True):
            value = getattr(self, name)
            if kind == "string":
                # CDR strings end at the first NUL; a longer one the receiver would reject.
                if not isinstance(value, str) or "\x00" in value \
                        or len(value.encode("utf-8")) > self.MAX_STRING:
                    raise ValueError(f"{name} must be a str without NUL of at most "
                                     f"{self.MAX_STRING} UTF-8 bytes")
                continue
            if kind in _UINT_BITS:
                if isinstance(value, bool) or int(value) != value \
                        or not 0 <= value < 2 ** _UINT_BITS[kind]:
                    raise ValueError(f"{name}={value!r} is not a {kind}")
                object.__setattr__(self, name, int(value))
            elif kind in ("bool", "float64"):
                object.__setattr__(self, name, bool(value) if kind == "bool" else float(value))
            else:
                values = tuple(map(float, value))
                if n and len(values) != n:
                    raise ValueError(f"{name} must have {n} elements, got {len(values)}")
                object.__setattr__(self, name, values)

    @classmethod
    @functools.cache
    def _plan(cls, header: bool = False) -> tuple[tuple[str, str, int | None], ...]:
        """The fields in wire order as (name, ROS type, array length): None for a scalar,
        0 for a ``float64[]`` sequence, N for ``float64[N]``; with ``header``, ``seq`` and
        ``stamp`` first. Built once per type: constructing and encoding a message at 1 kHz
        should not re-read the dataclass fields and re-match the array types each time."""
        out: list[tuple[str, str, int | None]] = \
            [("seq", "uint64", None), ("stamp", "float64", None)] if header else []
        for name, kind, _ in cls.body():
            m = _ARRAY.fullmatch(kind)
            out.append((name, kind, int(m.group(1) or 0) if m else None))
        return tuple(out)

    @classmethod
    @functools.cache
    def body(cls) -> tuple[tuple[str, str, str], ...]:
        """The type's own fields after the header: (name, ROS type, doc) in wire order."""
        return tuple((f.name, f.metadata["ros"], f.metadata["doc"])
                     for f in dataclasses.fields(cls) if "ros" in f.metadata)

    @classmethod
    def definition(cls) -> str:
        """The ``ros2msg`` definition text (MCAP schema encoding ``ros2msg``)."""
        lines = [f"# {cls.NAME}, schema version {cls.SCHEMA_VERSION}",
                 f"# {(cls.__doc__ or '').strip().splitlines()[0]}"]
        lines += list(cls.CONSTANTS)
        for kind, name, doc in _HEADER + tuple((k, n, d) for n, k, d in cls.body()):
            lines.append(f"{kind} {name}  # {doc}")
        return "\n".join(lines) + "\n"

    def encode(self) -> bytes:
        """The CDR payload (encapsulation header included): the bytes for Zenoh and MCAP."""
        w = CdrWriter()
        w.string(self.robot_id)
        w.primitive("uint64", self.seq)
        w.primitive("float64", self.stamp)
        w.primitive("uint16", self.SCHEMA_VERSION)
        for name, kind, n in self._plan():
            value = getattr(self, name)
            if kind == "string":
                w.string(value)
            elif n is not None:
                w.float64_array(value, with_count=n == 0)
            else:
                w.primitive(kind, value)
        return w.getvalue()

    @classmethod
    def decode(cls, data: bytes) -> Self:
        """Parse a payload of this type; raise :class:`PayloadRejected` if it is malformed.

        Checks the size bounds, the encapsulation header, the schema version, that no byte
        is left over and that every float is finite. The robot id and value bounds are the
        receiver's to check (:func:`hoapstack.deploy.validate.validate`).
        """
        lo, hi = cls.size_bounds()
        if not lo <= len(data) <= hi:
            raise PayloadRejected(Reject.SIZE, f"{cls.NAME}: {len(data)} bytes, "
                                               f"expected {lo}..{hi}")
        r = CdrReader(data, max_string=max(cls.MAX_STRING, MAX_ROBOT_ID))
        values: dict[str, Any] = {"robot_id": r.string("robot_id"),
                                  "seq": r.primitive("uint64", "seq"),
                                  "stamp": r.primitive("float64", "stamp")}
        version = r.primitive("uint16", "schema_version")
        if version != cls.SCHEMA_VERSION:
            raise PayloadRejected(Reject.VERSION, f"{cls.NAME}: schema version {version}, "
                                                  f"this build knows {cls.SCHEMA_VERSION}")
        for name, kind, n in cls._plan():
            if kind == "string":
                values[name] = r.string(name)
            elif kind == "bool":
                values[name] = r.boolean(name)
            elif n is not None:
                values[name] = r.float64_array(name, n or None, cls.MAX_SEQUENCE)
            else:
                values[name] = r.primitive(kind, name)
        r.finish()
        for name, kind, _ in cls._plan(header=True):
            if kind.startswith("float64"):
                check_finite(name, values[name])
        try:
            return cls(**values)
        except InvalidRobotId as e:  # well-formed string, but no robot id
            raise PayloadRejected(Reject.ROBOT_ID, str(e)) from None
        except ValueError as e:  # the reader's checks should leave none; never leak one
            raise PayloadRejected(Reject.BOUNDS, str(e)) from None

    @classmethod
    @functools.cache
    def size_bounds(cls) -> tuple[int, int]:
        """Smallest and largest valid payload of this type [bytes]."""
        return len(cls._extreme(False).encode()), len(cls._extreme(True).encode())

    @classmethod
    def _extreme(cls, big: bool) -> Self:
        values: dict[str, Any] = {"robot_id": "x" * (MAX_ROBOT_ID if big else 1),
                                  "seq": 0, "stamp": 0.0}
        for name, kind, _ in cls.body():
            n = _ARRAY.fullmatch(kind)
            if kind == "string":
                values[name] = "x" * (cls.MAX_STRING if big else 0)
            elif n:
                values[name] = (0.0,) * int(n.group(1) or (cls.MAX_SEQUENCE if big else 0))
            else:
                values[name] = 0
        return cls(**values)
