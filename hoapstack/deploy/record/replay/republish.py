"""Publishing a recording on Zenoh at its recorded timing (``hoapstack replay --mode republish``).

Every recorded ``hoapstack_msgs`` message (the tick channels, state, commands and their
receipts, events, status, the controller start) is put, as the same CDR bytes, on
``hoapstack/<robot id>/replay/<topic>`` (e.g. ``.../replay/joints``,
``.../replay/cmd/com_velocity``): under ``replay/``, never the live keys, so a policy node
or an estop tool on the same network cannot take a replayed state for the robot's. The
ROS-standard channels (``/tf``, ``/rosout``, ``/robot_description``) are left out (derived).

Timing: message i goes out at ``(log_time_i - log_time_0) / speed`` of wall clock after
the first; ``speed=None`` (``--speed max``) as fast as the publishers take them. The
publishers block on congestion rather than drop, so a subscriber sees every message.
"""

from __future__ import annotations

import time
from collections import Counter
from pathlib import Path
from typing import Any

import zenoh
from mcap.records import Channel, Schema

from hoapstack.deploy.bus import Bus
from hoapstack.deploy.record.logs.reader import scan
from hoapstack.deploy.record.worker import KNOWN_TYPES


def replay_key(robot_id: str, topic: str) -> str:
    """The Zenoh key a recorded ``topic`` is republished on."""
    return f"hoapstack/{robot_id}/replay/{topic.strip('/')}"


def load_messages(path: str | Path) -> tuple[str, list[tuple[int, str, str, bytes]]]:
    """(robot id, [(log_time [ns], topic, type name, CDR bytes)] in log-time order)."""
    out: list[tuple[int, str, str, bytes]] = []
    schemas: dict[int, str] = {}
    channels: dict[int, tuple[str, str]] = {}

    def on_record(r) -> None:  # schemas come before their channels in the file
        if isinstance(r, Schema):
            schemas[r.id] = r.name
        elif isinstance(r, Channel) and schemas.get(r.schema_id) in KNOWN_TYPES:
            channels[r.id] = (r.topic, schemas[r.schema_id])

    def take(m) -> None:
        if m.channel_id in channels:
            topic, name = channels[m.channel_id]
            out.append((m.log_time, topic, name, bytes(m.data)))

    contents = scan(path, take, on_record=on_record)
    robot_id = contents.metadata.get("recording", {}).get("robot_id", "hoap2")
    out.sort(key=lambda m: m[0])  # stable: file order within a log time
    return robot_id, out


def republish(path: str | Path, bus: Bus, speed: float | None = 1.0) -> dict[str, Any]:
    """Put every recorded message on ``bus`` (module docstring); the counts.

    Args:
        path: a complete recording.
        bus: an open bus (its robot id is used for the keys, so a recording can be
            republished under another id).
        speed: playback speed (2: twice as fast), None: as fast as possible.

    Returns:
        ``published`` (total), ``per_topic``, ``recorded_seconds``, ``wall_seconds``,
        ``speed``.
    """
    _, messages = load_messages(path)
    robot_id = bus.keys.robot_id
    publishers: dict[str, Any] = {}
    counts: Counter[str] = Counter()
    t_first = messages[0][0] if messages else 0
    start = time.monotonic()
    for log_ns, topic, name, data in messages:
        pub = publishers.get(topic)
        if pub is None:
            pub = publishers[topic] = bus.session.declare_publisher(
                replay_key(robot_id, topic),
                encoding=zenoh.Encoding.APPLICATION_CDR.with_schema(name),
                congestion_control=zenoh.CongestionControl.BLOCK)
        if speed is not None:
            due = start + (log_ns - t_first) * 1e-9 / speed
            wait = due - time.monotonic()
            if wait > 0:
                time.sleep(wait)
        pub.put(data)
        counts[topic] += 1
    wall = time.monotonic() - start
    for pub in publishers.values():
        pub.undeclare()
    recorded = (messages[-1][0] - t_first) * 1e-9 if messages else 0.0
    return {"file": str(path), "mode": "republish", "published": sum(counts.values()),
            "per_topic": dict(counts), "recorded_seconds": recorded, "wall_seconds": wall,
            "speed": "max" if speed is None else speed}
