"""The recorder's working half: rows and payloads in, MCAP out (a child process or a thread).

:class:`RecordingWorker` owns the :class:`~.sink.McapSink`. It turns each tick row
(:mod:`.layout`) into the three tick messages with :class:`~.log_messages.FastEncoder`,
computes the link transforms every ``tf_every`` ticks, and writes the other channels'
payloads as given (the same CDR bytes as on Zenoh). An ``Event`` also goes to
``/rosout`` as ``rcl_interfaces/msg/Log``, which Foxglove's Log panel reads.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from hoapstack.deploy.messages import MESSAGE_TYPES, Event
from hoapstack.deploy.record import channels as ch
from hoapstack.deploy.record.layout import OFFSETS, indices
from hoapstack.deploy.record.log_messages import (
    TICK_TYPES,
    CommandReceipt,
    ControllerStart,
    FastEncoder,
)
from hoapstack.deploy.record.sink import McapSink, SinkConfig
from hoapstack.deploy.record.tf import TF_DEFINITION, TF_NAME, LinkTransforms, encode_tf
from hoapstack.deploy.schema import Message

_ALL: tuple[type[Message], ...] = (*MESSAGE_TYPES, *TICK_TYPES, CommandReceipt,
                                   ControllerStart)
KNOWN_TYPES: dict[str, type[Message]] = {t.NAME: t for t in _ALL}
"""Every hoapstack message type a recording may hold, by ``ros2msg`` name."""


@dataclass(frozen=True, slots=True)
class WorkerSetup:
    """Everything the worker needs, picklable (it crosses into the child process).

    Attributes:
        path: the MCAP file to write.
        robot_id: the robot id in every header.
        sink: compression and chunking.
        metadata: the metadata records (:func:`.metadata.collect`).
        urdf: the URDF text (attachment and ``/robot_description``).
        urdf_path: where the model is loaded from for the transforms.
        tf_every: ticks between transforms (10: 100 Hz), 0 for none.
    """

    path: str
    robot_id: str
    sink: SinkConfig
    metadata: dict[str, dict[str, str]]
    urdf: str
    urdf_path: str
    tf_every: int = 10


class RecordingWorker:
    """Encodes and writes; single-threaded (call from one thread only)."""

    def __init__(self, setup: WorkerSetup):
        from hoapstack.model import Hoap2Model

        self.setup = setup
        self.sink = McapSink(setup.path, setup.sink, setup.metadata,
                             [("robot_description.urdf", "application/xml",
                               setup.urdf.encode())])
        for topic, cls in zip(ch.TICK_TOPICS, TICK_TYPES, strict=True):
            self.sink.channel(topic, cls.NAME, cls.definition())
        self.sink.channel(ch.ROBOT_DESCRIPTION, ch.STRING_NAME, ch.STRING_DEFINITION)
        self.sink.channel(ch.ROSOUT, ch.LOG_NAME, ch.LOG_DEFINITION)
        if setup.tf_every:
            self.sink.channel(ch.TF, TF_NAME, TF_DEFINITION)
            self.tf: LinkTransforms | None = LinkTransforms(Hoap2Model(setup.urdf_path))
        else:
            self.tf = None
        self._encoders = [(topic, FastEncoder(cls, setup.robot_id), indices(cls))
                          for topic, cls in zip(ch.TICK_TOPICS, TICK_TYPES, strict=True)]
        self._q = slice(OFFSETS["position"][0], OFFSETS["position"][0] + 21)
        self._pose = slice(OFFSETS["base_pose"][0], OFFSETS["base_pose"][0] + 7)
        self._last_tick: int | None = None
        self.ticks = 0
        self.lost_ticks = 0
        self.busy_seconds = 0.0

    def rows(self, rows: np.ndarray) -> None:
        """Write the tick messages (and transforms) of ``rows`` (n, WIDTH)."""
        t0 = time.perf_counter()
        sink = self.sink
        for row in rows:
            tick = int(row[1])
            log_ns = int(round(row[0] * 1e9))
            sink.maybe_flush(log_ns)  # between ticks: a chunk holds whole ticks
            if self._last_tick is None:
                sink.write(ch.ROBOT_DESCRIPTION, log_ns, ch.encode_string(self.setup.urdf))
            elif tick != self._last_tick + 1:  # ticks the ring had no room for
                gap = tick - self._last_tick - 1
                self.lost_ticks += gap
                for topic, _, _ in self._encoders:
                    sink.skip(topic, gap)
            self._last_tick = tick
            for topic, enc, idx in self._encoders:
                sink.write(topic, log_ns, enc.encode(tick, row[0], row[idx].tolist()))
            if self.tf is not None and tick % self.setup.tf_every == 0:
                pose = row[self._pose] if row[3] else None
                sink.write(ch.TF, log_ns, encode_tf(log_ns, self.tf.compute(row[self._q], pose)))
            self.ticks += 1
        self.busy_seconds += time.perf_counter() - t0

    def payload(self, topic: str, type_name: str, log_ns: int, publish_ns: int,
                data: bytes) -> None:
        """Write one message of another channel as given."""
        t0 = time.perf_counter()
        cls = KNOWN_TYPES.get(type_name)
        definition = cls.definition() if cls is not None else None
        if definition is None:
            raise ValueError(f"unknown message type {type_name!r}")
        self.sink.channel(topic, type_name, definition)
        self.sink.write(topic, log_ns, data, publish_ns)
        if cls is Event:
            ev = Event.decode(data)
            self.sink.write(ch.ROSOUT, log_ns, ch.encode_log(log_ns, ev.level, ev.source,
                                                             ev.text))
        self.busy_seconds += time.perf_counter() - t0

    def idle(self) -> None:
        """Nothing arrived: close a chunk that has been open too long (wall clock)."""
        self.sink.maybe_flush()

    def close(self) -> dict:
        """Finish the file; returns the counts."""
        self.sink.close()
        s = self.sink.stats
        return {"messages": s.messages, "payload_bytes": s.payload_bytes, "chunks": s.chunks,
                "per_channel": dict(s.per_channel), "ticks": self.ticks,
                "lost_ticks": self.lost_ticks, "busy_seconds": self.busy_seconds}
