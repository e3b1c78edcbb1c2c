"""Save what a killed recorder left (``hoapstack log recover FILE -o OUT``).

A recorder killed mid-run leaves the header, the attachment and metadata records and
every chunk it closed (each one written whole and flushed, :mod:`.sink`), then perhaps
part of a chunk. :func:`recover` reads the records in order up to the first one that is
incomplete or does not check out and writes them to a new, finished and indexed file:
nothing before the last complete chunk is lost. The messages keep their log times and
sequence numbers, so ``log info`` on the copy shows any gap the original had.
"""

from __future__ import annotations

from pathlib import Path

from mcap.records import Attachment, Channel, Message, Metadata, Schema
from mcap.writer import CompressionType, Writer

from hoapstack.deploy.record.logs.reader import check_magic, scan
from hoapstack.deploy.record.sink import RecordingError


def recover(path: str | Path, out: str | Path) -> dict:
    """Copy the intact part of ``path`` to ``out``; returns what was saved.

    Raises:
        NotMcap: ``path`` is not an MCAP file.
        RecordingError: ``out`` is ``path``, or cannot be written.
    """
    src, dst = check_magic(path), Path(out)
    if dst.exists() and src.exists() and dst.resolve() == src.resolve():
        raise RecordingError(f"{dst}: recover writes a new file, not over its input")
    try:
        stream = open(dst, "wb")  # noqa: SIM115 - closed below
    except OSError as err:
        raise RecordingError(f"cannot write {dst}: {err.strerror}") from None
    writer = Writer(stream, compression=CompressionType.ZSTD)
    schema_ids: dict[int, int] = {}
    channel_ids: dict[int, int] = {}
    pending: dict[int, Channel] = {}
    counts = {"messages": 0}
    started = False

    def start(library: str = "hoapstack log recover") -> None:
        nonlocal started
        if not started:
            writer.start(profile="ros2", library=library)
            started = True

    def on_record(r: object) -> None:
        start()
        if isinstance(r, Schema):
            schema_ids[r.id] = writer.register_schema(r.name, r.encoding, r.data)
        elif isinstance(r, Channel):
            pending[r.id] = r
        elif isinstance(r, Metadata):
            writer.add_metadata(r.name, dict(r.metadata))
        elif isinstance(r, Attachment):
            writer.add_attachment(r.create_time, r.log_time, r.name, r.media_type, r.data)

    def on_message(m: Message) -> None:
        cid = channel_ids.get(m.channel_id)
        if cid is None:
            ch = pending[m.channel_id]
            cid = channel_ids[m.channel_id] = writer.register_channel(
                ch.topic, ch.message_encoding, schema_ids.get(ch.schema_id, 0),
                dict(ch.metadata))
        writer.add_message(cid, m.log_time, m.data, m.publish_time, m.sequence)
        counts["messages"] += 1

    try:
        contents = scan(src, on_message, allow_truncated=True, on_record=on_record)
        start()
        # channels that never carried a message still belong in the copy
        for rid, ch in pending.items():
            if rid not in channel_ids:
                writer.register_channel(ch.topic, ch.message_encoding,
                                        schema_ids.get(ch.schema_id, 0), dict(ch.metadata))
        writer.finish()
    finally:
        stream.close()
    return {"input": str(src), "output": str(dst), "messages": counts["messages"],
            "chunks": contents.chunks, "was_complete": contents.complete,
            "input_bytes": src.stat().st_size, "output_bytes": dst.stat().st_size}
