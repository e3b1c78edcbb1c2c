"""Reading a recording back, with a one-line error for every kind of bad file.

:func:`scan` streams the records of a file in order (the ``mcap`` library's
:class:`~mcap.stream_reader.StreamReader`, chunk CRCs checked), hands each message to a
callback and returns what else the file holds. It raises a :class:`RecordingError`
subclass naming the file and the problem:

- :class:`NotMcap`: missing, empty, or no MCAP magic;
- :class:`TruncatedRecording`: the file ends inside a record or without its footer (a
  recorder killed mid-run); ``hoapstack log recover`` saves what is complete;
- :class:`CorruptRecording`: a chunk whose CRC or compression does not check out, or a
  record that does not parse;
- :class:`UnknownSchemaVersion`: a ``hoapstack_msgs`` type, or the recording layout, in
  a version this build does not know;
- :class:`ModelMismatch` (from :func:`check_model`): recorded with another URDF.
"""

from __future__ import annotations

import re
import struct
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from mcap.exceptions import EndOfFile, McapError
from mcap.records import Attachment, Channel, Chunk, Footer, Header, Message, Metadata, Schema
from mcap.stream_reader import StreamReader, breakup_chunk

from hoapstack.deploy.record.sink import RECORDING_VERSION, RecordingError
from hoapstack.deploy.record.worker import KNOWN_TYPES
from hoapstack.paths import default_urdf, description_hash

_VERSION = re.compile(r"# (\S+), schema version (\d+)")
_MAGIC = b"\x89MCAP0\r\n"


class NotMcap(RecordingError):
    """Not an MCAP file at all."""


class TruncatedRecording(RecordingError):
    """The file stops early: its end was never written."""


class CorruptRecording(RecordingError):
    """Bytes that do not check out: a bad CRC, bad compression, an unparsable record."""


class UnknownSchemaVersion(RecordingError):
    """A message type or recording layout version this build cannot read."""


class ModelMismatch(RecordingError):
    """Recorded with another robot model (the URDF's SHA-256 differs)."""


@dataclass
class Contents:
    """What a scan found besides the messages.

    Attributes:
        header: the MCAP header (profile, library).
        schemas, channels: by id.
        metadata: name -> record.
        attachments: the attachment records.
        complete: the footer was read.
        chunks: chunks read intact.
    """

    header: Header | None = None
    schemas: dict[int, Schema] = field(default_factory=dict)
    channels: dict[int, Channel] = field(default_factory=dict)
    metadata: dict[str, dict[str, str]] = field(default_factory=dict)
    attachments: list[Attachment] = field(default_factory=list)
    complete: bool = False
    chunks: int = 0


OnRecord = Callable[[object], None]


def scan(path: str | Path, on_message: Callable[[Message], None] | None = None, *,
         allow_truncated: bool = False, on_record: OnRecord | None = None) -> Contents:
    """Read every record of ``path`` in order; see the module docstring for the errors.

    Args:
        path: the recording.
        on_message: called with each message record, in file order.
        allow_truncated: stop quietly at a truncated end (recovery) instead of raising.
        on_record: called with each schema, channel, metadata and attachment record too.
    """
    p = check_magic(path)
    with open(p, "rb") as f:
        out = Contents()
        records = StreamReader(f, emit_chunks=True, validate_crcs=True).records
        size = p.stat().st_size
        try:
            for record in records:
                _take(record, out, on_message, on_record, p)
        except (EndOfFile, McapError, struct.error, UnicodeDecodeError) as err:
            # a record cut by the end of the file is a truncation, whatever the reader
            # raised on its short read; bad bytes before the end are corruption
            truncated = isinstance(err, EndOfFile) or f.tell() >= size
            if truncated and not allow_truncated:
                raise TruncatedRecording(f"{p}: truncated after {out.chunks} complete chunks "
                                         "(the recorder did not finish it; "
                                         "try hoapstack log recover)") from None
            if not truncated and not allow_truncated:
                raise CorruptRecording(f"{p}: corrupt at byte {f.tell()}: {err}") from None
    if not out.complete and not allow_truncated:
        raise TruncatedRecording(f"{p}: no footer (the recorder did not finish it; "
                                 "try hoapstack log recover)")
    return out


def check_magic(path: str | Path) -> Path:
    """``path`` as a Path; raises :class:`NotMcap` unless it starts with the MCAP magic."""
    p = Path(path)
    if not p.is_file():
        raise NotMcap(f"{p}: no such file")
    with open(p, "rb") as f:
        if f.read(len(_MAGIC)) != _MAGIC:
            raise NotMcap(f"{p}: not an MCAP file (no MCAP magic at the start)")
    return p


def _take(record, out: Contents, on_message, on_record, p: Path) -> None:
    if isinstance(record, Chunk):
        try:  # all or nothing: a chunk's records are used only when it is intact
            inner = breakup_chunk(record, validate_crc=True)
        except Exception as err:  # CRC, zstd, lz4 or a record inside: all mean corrupt
            raise McapError(f"chunk {out.chunks + 1}: {err}") from None
        out.chunks += 1
        for r in inner:
            _take(r, out, on_message, on_record, p)
    elif isinstance(record, Message):
        if record.channel_id not in out.channels:
            raise CorruptRecording(f"{p}: message on unknown channel {record.channel_id}")
        if on_message is not None:
            on_message(record)
    elif isinstance(record, Schema):
        _check_schema(record, p)
        out.schemas[record.id] = record
    elif isinstance(record, Channel):
        out.channels[record.id] = record
    elif isinstance(record, Metadata):
        out.metadata[record.name] = dict(record.metadata)
        if record.name == "recording":
            version = record.metadata.get("recording_version")
            if version != RECORDING_VERSION:
                raise UnknownSchemaVersion(f"{p}: recording layout version {version!r}, "
                                           f"this build reads {RECORDING_VERSION!r}")
    elif isinstance(record, Attachment):
        out.attachments.append(record)
    elif isinstance(record, Header):
        out.header = record
    elif isinstance(record, Footer):
        out.complete = True
    if on_record is not None and isinstance(record, (Schema, Channel, Metadata, Attachment)):
        on_record(record)


def _check_schema(schema: Schema, p: Path) -> None:
    """A hoapstack type must be one this build knows, in the same version."""
    if not schema.name.startswith("hoapstack_msgs/"):
        return
    cls = KNOWN_TYPES.get(schema.name)
    m = _VERSION.match(schema.data.decode("utf-8", "replace"))
    if cls is None or m is None:
        raise UnknownSchemaVersion(f"{p}: unknown message type {schema.name}")
    if int(m.group(2)) != cls.SCHEMA_VERSION:
        raise UnknownSchemaVersion(f"{p}: {schema.name} schema version {m.group(2)}, "
                                   f"this build reads {cls.SCHEMA_VERSION}")


def check_model(contents: Contents, p: str | Path, urdf: Path | None = None) -> None:
    """Raise :class:`ModelMismatch` unless the recording's URDF hash is ``urdf``'s."""
    recorded = contents.metadata.get("recording", {}).get("urdf_sha256")
    here = description_hash(urdf or default_urdf())
    if recorded != here:
        raise ModelMismatch(f"{p}: recorded with another robot model (URDF sha256 "
                            f"{str(recorded)[:12]}..., this one {here[:12]}...)")
