"""One-shot bus clients: send an estop (and wait for its acknowledgement), ask for the live
nodes and a robot's status."""

from __future__ import annotations

import dataclasses
import json
import threading
import time
from collections.abc import Iterable
from typing import Any

import zenoh

from hoapstack.deploy.bus import Bus
from hoapstack.deploy.messages import LIFECYCLE, MODES, EStop, EStopAck

ACK_TIMEOUT = 0.5
"""How long ``hoapstack estop`` waits for the robot's acknowledgement by default [s]."""


@dataclasses.dataclass(frozen=True)
class EStopResult:
    """What became of one stop sent by :func:`send_estop`.

    Attributes:
        seq: the stop's seq (the acknowledgement names it).
        matched: a robot subscriber matched before it was sent.
        ack: the robot's acknowledgement, or None if none came within the timeout.
        round_trip: put -> acknowledgement received [s, wall]; None without one.
    """

    seq: int
    matched: bool
    ack: EStopAck | None
    round_trip: float | None


def send_estop(config: zenoh.Config, robot_id: str, source: str, reason: str,
               wait: float = 3.0, timeout: float = ACK_TIMEOUT) -> EStopResult:
    """Publish one EStop for ``robot_id`` and wait up to ``timeout`` [s] for its
    acknowledgement (an :class:`EStopAck` with this stop's seq and source).

    The seq is the wall clock in microseconds: it increases from one call to the next, as
    a robot that checks per-sender seq wants. The stop is sent even when no subscriber
    matched within ``wait`` [s] (a robot that appears late may still get it from a router).
    """
    seq = time.time_ns() // 1000
    got = threading.Event()
    acks: list[tuple[EStopAck, float]] = []

    def on_ack(ack: EStopAck) -> None:
        if ack.estop_seq == seq and ack.estop_source == source and not got.is_set():
            acks.append((ack, time.monotonic()))
            got.set()

    with Bus(config, robot_id) as bus:
        sub = bus.subscribe(bus.keys.estop_ack, EStopAck, on_ack)
        pub = bus.publisher(bus.keys.estop, EStop)
        deadline = time.monotonic() + wait
        while not _matching(pub) and time.monotonic() < deadline:
            time.sleep(0.01)
        matched = _matching(pub)
        sent = time.monotonic()
        pub.put(EStop(robot_id, seq, time.time(), source=source, reason=reason).encode())
        if not got.wait(timeout):
            time.sleep(0.1)  # let the sample leave before the session closes
        sub.undeclare()
    ack = acks[0] if acks else None
    return EStopResult(seq, matched, ack[0] if ack else None,
                       ack[1] - sent if ack else None)


def _matching(pub: zenoh.Publisher) -> bool:
    """Whether a subscriber matches ``pub``. (zenoh's stub types ``matching_status`` as a
    bool; it is a ``MatchingStatus``, always truthy, whose ``matching`` is the answer.)"""
    return bool(pub.matching_status.matching)  # type: ignore[attr-defined]


def _connects(config: zenoh.Config) -> list[str]:
    """The endpoints ``config`` connects to (a ``--zenoh-config`` file's, when no
    ``--connect`` was given), as a list; [] when the file gives them per mode."""
    endpoints = json.loads(config.get_json("connect/endpoints") or "[]")
    return [str(e) for e in endpoints] if isinstance(endpoints, list) else []


def robot_status(config: zenoh.Config, robot_id: str, wait: float = 1.0,
                 connect: Iterable[str] = (), robot_session: str | None = None
                 ) -> dict[str, Any]:
    """The live node tokens of ``robot_id`` and its robot node's status.

    Only a reply from the robot's own session is taken: ``robot_session`` (a Zenoh id) if
    given, else the peer this session linked to at one of the ``connect`` endpoints (the
    config's own when none are given, e.g. a node's zenoh.json5 from ``hoapstack certs``;
    the transport's fact, see :meth:`Bus.peer_at`). A reply from any other session is never
    shown as the status; its id is listed under ``other_repliers``. ``status`` is None when
    the robot did not answer or its session is not known (``robot_session`` None).
    """
    with Bus(config, robot_id) as bus:
        alive = bus.watch(bus.keys.alive_any)
        time.sleep(min(wait, 0.5))  # tokens of peers arrive once the link is up
        robot_session = robot_session or bus.peer_at(list(connect) or _connects(config))
        replies = bus.status_replies(timeout=wait)
        nodes = sorted(k.removeprefix(bus.keys.prefix + "/alive/") for k in alive.alive)
    ours = [s for zid, s in replies if zid is not None and zid == robot_session]
    status = next((s for s in ours if s is not None), None)
    others = sorted({zid or "unknown" for zid, _ in replies if zid != robot_session})
    out: dict[str, Any] = {"robot_id": robot_id, "nodes": nodes, "status": None,
                           "robot_session": robot_session, "other_repliers": others}
    if status is not None:
        d = dataclasses.asdict(status)
        d["lifecycle"] = LIFECYCLE[status.lifecycle].lower()
        d["mode"] = MODES[status.mode].lower()
        out["status"] = d
    return out
