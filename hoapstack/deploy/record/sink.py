"""The MCAP file itself: channels, schemas, sequence numbers, chunks of at most ~1 s.

:class:`McapSink` is single-threaded and knows nothing of ticks: it is handed encoded
payloads. It writes, at the start (outside any chunk, so they survive a crash):
the header, the URDF as an attachment and the metadata records; then chunks, each
closed (compressed, written, its message index after it, the stream flushed) when it
spans more than ``chunk_seconds`` of log time or was opened that long ago by the wall
clock, so a killed recorder loses at most about that much.

Every channel has a ``ros2msg`` schema and ``cdr`` messages; the MCAP ``sequence`` of
each message is its channel's own counter (+1 per message, from 0) so a reader sees any
loss as a gap (:mod:`.info`).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import BinaryIO

from mcap.writer import CompressionType, Writer

from hoapstack.deploy.errors import DeployError

PROFILE = "ros2"
RECORDING_VERSION = "1"
"""Version of the recording's layout (channels, metadata names); in the ``recording`` record."""


class RecordingError(DeployError):
    """A recording that cannot be written or read: names the file and the problem."""


@dataclass(frozen=True, slots=True)
class SinkConfig:
    """How the file is written.

    Attributes:
        compression: "zstd", "lz4" or "none".
        chunk_seconds: longest span of a chunk [s] (log time, and wall time since opened).
        chunk_bytes: a chunk is also closed past this uncompressed size [bytes].
    """

    compression: str = "zstd"
    chunk_seconds: float = 1.0
    chunk_bytes: int = 8 * 1024 * 1024

    def __post_init__(self) -> None:
        if self.compression not in ("zstd", "lz4", "none"):
            raise RecordingError(f"compression must be zstd, lz4 or none, "
                                 f"got {self.compression!r}")
        if not 0.01 <= self.chunk_seconds <= 60:
            raise RecordingError(f"chunk_seconds must be in 0.01..60, got {self.chunk_seconds}")


@dataclass
class _Channel:
    id: int
    seq: int = 0


@dataclass
class SinkStats:
    """Counts of what was written."""

    messages: int = 0
    payload_bytes: int = 0
    chunks: int = 0
    per_channel: dict[str, int] = field(default_factory=dict)


class McapSink:
    """Writes one MCAP file.

    Args:
        path: the output file.
        config: compression and chunking.
        metadata: name -> {key: value} records written at the start.
        attachments: (name, media type, bytes) written at the start (the URDF).
    """

    def __init__(self, path: str | Path, config: SinkConfig,
                 metadata: dict[str, dict[str, str]],
                 attachments: list[tuple[str, str, bytes]]):
        self.path, self.config = Path(path), config
        try:
            self._stream: BinaryIO = open(self.path, "wb")  # noqa: SIM115 - closed in close()
        except OSError as err:
            raise RecordingError(f"cannot write {self.path}: {err.strerror}") from None
        compression = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4,
                       "none": CompressionType.NONE}[config.compression]
        # chunk_size is only the fallback bound: chunks are closed by span in maybe_flush
        self._writer = Writer(self._stream, chunk_size=config.chunk_bytes,
                              compression=compression)
        self._writer.start(profile=PROFILE, library=f"hoapstack recorder {RECORDING_VERSION}")
        now = time.time_ns()
        for name, media_type, data in attachments:
            self._writer.add_attachment(now, now, name, media_type, data)
        for name, values in metadata.items():
            self._writer.add_metadata(name, values)
        self._stream.flush()
        self._schemas: dict[str, int] = {}
        self._channels: dict[str, _Channel] = {}
        self._chunk_start_log: int | None = None
        self._chunk_start_wall = time.monotonic()
        self.stats = SinkStats()
        self._closed = False

    def channel(self, topic: str, type_name: str, definition: str) -> str:
        """Register ``topic`` carrying ``type_name`` (its ``ros2msg`` text); returns the topic."""
        if topic in self._channels:
            return topic
        if type_name not in self._schemas:
            self._schemas[type_name] = self._writer.register_schema(
                type_name, "ros2msg", definition.encode())
        cid = self._writer.register_channel(topic, "cdr", self._schemas[type_name])
        self._channels[topic] = _Channel(cid)
        self.stats.per_channel[topic] = 0
        return topic

    def write(self, topic: str, log_time_ns: int, data: bytes,
              publish_time_ns: int | None = None) -> None:
        """Add one message to the open chunk; it gets the channel's next sequence number."""
        ch = self._channels[topic]
        self._writer.add_message(ch.id, log_time_ns, data,
                                 publish_time_ns if publish_time_ns is not None else log_time_ns,
                                 sequence=ch.seq & 0xFFFFFFFF)
        ch.seq += 1
        if self._chunk_start_log is None:
            self._chunk_start_log = log_time_ns
            self._chunk_start_wall = time.monotonic()
        s = self.stats
        s.messages += 1
        s.payload_bytes += len(data)
        s.per_channel[topic] += 1

    def skip(self, topic: str, n: int = 1) -> None:
        """Count ``n`` messages of ``topic`` as lost: the next one shows the gap."""
        self._channels[topic].seq += n

    def maybe_flush(self, log_time_ns: int | None = None) -> None:
        """Close the chunk if it spans more than ``chunk_seconds`` up to ``log_time_ns``, or
        was opened longer ago than that by the wall clock.

        The writer calls this between ticks only, so a chunk holds whole ticks: a crash
        loses the last ticks on every channel alike, never part of one.
        """
        start = self._chunk_start_log
        if start is None:
            return
        span = self.config.chunk_seconds
        if (log_time_ns is not None and log_time_ns - start > span * 1e9) \
                or time.monotonic() - self._chunk_start_wall > span:
            self.flush()

    def flush(self) -> None:
        """Close the open chunk: compressed, indexed, written and flushed to the OS."""
        if self._chunk_start_log is None:
            return
        self._writer.flush()
        self._chunk_start_log = None
        self.stats.chunks += 1

    def close(self) -> None:
        """The last chunk, the summary and footer; the file is then a complete indexed MCAP."""
        if self._closed:
            return
        self._closed = True
        if self._chunk_start_log is not None:
            self.stats.chunks += 1
        self._writer.finish()
        self._stream.close()
