"""Zenoh session and bus helpers: safe defaults, a refusal to expose the bus, typed pub/sub.

By default a node works with no configuration on one machine and is visible on loopback
only (:data:`~.zenoh_config.SAFE_DEFAULTS`): peer mode, listening on
``tcp/127.0.0.1:<port>``, connecting only to the endpoints given, multicast and gossip
scouting off with no autoconnect (nothing is announced to the LAN, and no node links to a
peer it was not told of). ``--listen`` and ``--connect`` override the endpoints;
``--zenoh-config FILE`` (JSON5, Zenoh's own format) is merged over these defaults, never
over Zenoh's own: whatever the file leaves out is the project's default, not Zenoh's (which
listens on every interface and scouts by multicast with autoconnect). ``--scouting`` asks
for multicast and gossip scouting.

Secure by default: :func:`make_config` (:mod:`.zenoh_config`) refuses
(:class:`~.errors.InsecureBus`) a config that reaches beyond loopback without TLS and
access control (:func:`~.zenoh_config.exposure`), unless
``insecure=True`` (``--insecure``), which logs a warning at every start. The configs that
``hoapstack certs`` writes pass (docs/security.md). Every :class:`Bus` logs its effective
config and keeps it, secrets redacted, in :attr:`Bus.description` for the recording.

Everything else is Zenoh's: liveliness tokens and subscribers for "is the peer there",
``RingChannel`` for latest-value subscribers, a queryable for the status.
"""

from __future__ import annotations

import argparse
import json
import logging
import threading
from collections.abc import Callable
from pathlib import Path
from typing import Any, TypeVar

import zenoh

from hoapstack.deploy.errors import BusConfigError, PayloadRejected
from hoapstack.deploy.keys import Keys
from hoapstack.deploy.messages import Status
from hoapstack.deploy.schema import Message
from hoapstack.deploy.validate import Limits, receive
from hoapstack.deploy.zenoh_config import DEFAULT_LISTEN as DEFAULT_LISTEN
from hoapstack.deploy.zenoh_config import check_endpoint as check_endpoint
from hoapstack.deploy.zenoh_config import exposure, redacted
from hoapstack.deploy.zenoh_config import make_config as make_config

M = TypeVar("M", bound=Message)
log = logging.getLogger(__name__)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add ``--listen``, ``--connect`` (each repeatable), ``--zenoh-config``, ``--scouting``
    and ``--insecure`` to a parser."""
    parser.add_argument("--listen", action="append", metavar="ENDPOINT",
                        help=f"endpoint to listen on (default {DEFAULT_LISTEN})")
    parser.add_argument("--connect", action="append", default=[], metavar="ENDPOINT",
                        help="endpoint of a peer to connect to, e.g. tcp/127.0.0.1:7447")
    parser.add_argument("--zenoh-config", type=Path, metavar="FILE",
                        help="Zenoh JSON5 config file, merged over the loopback defaults "
                             "(e.g. a node's zenoh.json5 from `hoapstack certs`)")
    parser.add_argument("--scouting", action="store_true",
                        help="multicast and gossip scouting on (off by default): find and "
                             "link to peers nobody named")
    parser.add_argument("--insecure", action="store_true",
                        help="allow endpoints beyond loopback without TLS and access "
                             "control (anyone on the network can command the robot)")


def config_from_args(args: argparse.Namespace) -> zenoh.Config:
    """The checked config for arguments added by :func:`add_arguments`."""
    return make_config(listen=args.listen, connect=args.connect, config_file=args.zenoh_config,
                       scouting=args.scouting, insecure=args.insecure)


class Bus:
    """One Zenoh session of one node, with helpers for the keys of one robot.

    Use as a context manager: leaving closes the session (and so undeclares its tokens).

    Args:
        config: from :func:`make_config`.
        robot_id: the robot whose keys this bus uses and whose messages it accepts.
        limits: bounds applied to received commands (default :class:`Limits`).
    """

    def __init__(self, config: zenoh.Config, robot_id: str, limits: Limits | None = None):
        self.keys, self.limits = Keys(robot_id), limits or Limits()
        exposed = exposure(config)
        self.description: dict[str, Any] = {
            "insecure": bool(exposed), "exposed": exposed,
            "zenoh_config": redacted(json.loads(str(config)))}
        """What the recording keeps of this bus: ``insecure`` (reaches beyond loopback
        without TLS and access control), how (``exposed``), and the effective config."""
        try:
            self.session = zenoh.open(config)
        except zenoh.ZError as e:  # e.g. the listen port is taken
            raise BusConfigError(f"cannot open a zenoh session: {e}") from None
        log.info("zenoh session %s, effective config: %s", self.session.zid(),
                 json.dumps(self.description["zenoh_config"], sort_keys=True))

    def __enter__(self) -> Bus:
        return self

    def __exit__(self, *_: object) -> None:
        self.close()

    def close(self) -> None:
        if not self.session.is_closed():
            self.session.close()

    def publisher(self, key: str, kind: type[Message]) -> zenoh.Publisher:
        """A publisher on ``key`` whose samples say they are CDR of ``kind``'s schema."""
        encoding = zenoh.Encoding.APPLICATION_CDR.with_schema(kind.NAME)
        return self.session.declare_publisher(key, encoding=encoding)

    def subscribe(self, key: str, kind: type[M], on_message: Callable[[M], Any],
                  on_reject: Callable[[PayloadRejected], Any] | None = None) -> zenoh.Subscriber:
        """Call ``on_message`` with each valid ``kind`` on ``key``, ``on_reject`` otherwise.

        The callbacks run on a Zenoh thread: keep them short (count, store, hand over).
        """
        robot_id, limits = self.keys.robot_id, self.limits

        def handle(sample: zenoh.Sample) -> None:
            data = sample.payload.to_bytes()
            try:
                msg = receive(kind, data, robot_id=robot_id, limits=limits)
            except PayloadRejected as e:
                if on_reject is not None:
                    e.size = len(data)  # for the receiver's log (the recording's event)
                    on_reject(e)
                return
            on_message(msg)

        return self.session.declare_subscriber(key, handle)

    def latest(self, key: str, capacity: int = 1) -> zenoh.Subscriber:
        """A subscriber that keeps only the newest ``capacity`` samples (a ``RingChannel``).

        Poll it with ``try_recv()`` and pass ``sample.payload.to_bytes()`` to
        :func:`~hoapstack.deploy.validate.receive`.
        """
        return self.session.declare_subscriber(key, zenoh.handlers.RingChannel(capacity))

    def token(self, key: str) -> zenoh.LivelinessToken:
        """Declare a liveliness token: it disappears for the others when this session ends.

        Keep the returned token for as long as the node is alive: Zenoh undeclares a token
        as soon as its Python object is dropped.
        """
        return self.session.liveliness().declare_token(key)

    def watch(self, key_expr: str,
              on_change: Callable[[str, bool], Any] | None = None) -> Liveliness:
        """Follow the liveliness tokens matching ``key_expr`` (present ones included)."""
        return Liveliness(self.session, key_expr, on_change)

    def serve_status(self, status: Callable[[], Status]) -> zenoh.Queryable:
        """Answer ``get`` on the status key with ``status()``, encoded."""
        key = self.keys.status

        def reply(query: zenoh.Query) -> None:
            query.reply(key, status().encode(),
                        encoding=zenoh.Encoding.APPLICATION_CDR.with_schema(Status.NAME))

        return self.session.declare_queryable(key, reply)

    def query_status(self, timeout: float = 1.0) -> Status | None:
        """Ask the robot for its status; None if no valid answer within ``timeout`` [s]."""
        for reply in self.session.get(self.keys.status, timeout=timeout):
            if reply.ok is not None:
                try:
                    return receive(Status, reply.ok.payload.to_bytes(),
                                   robot_id=self.keys.robot_id)
                except PayloadRejected:
                    continue
        return None


class Liveliness:
    """The set of live tokens matching a key expression, kept by a liveliness subscriber.

    Args:
        session: an open session.
        key_expr: e.g. ``Keys(id).alive_policies``.
        on_change: optional ``f(key, alive)``, called on a Zenoh thread for each change.
    """

    def __init__(self, session: zenoh.Session, key_expr: str,
                 on_change: Callable[[str, bool], Any] | None = None):
        self._alive: set[str] = set()
        self._changed = threading.Condition()
        self.lost = 0
        """Tokens that disappeared since the start."""
        self._on_change = on_change
        self.subscriber = session.liveliness().declare_subscriber(key_expr, self._handle,
                                                                 history=True)

    def _handle(self, sample: zenoh.Sample) -> None:
        key, alive = str(sample.key_expr), sample.kind == zenoh.SampleKind.PUT
        with self._changed:
            if alive:
                self._alive.add(key)
            elif key in self._alive:
                self._alive.discard(key)
                self.lost += 1
            self._changed.notify_all()
        if self._on_change is not None:
            self._on_change(key, alive)

    @property
    def alive(self) -> frozenset[str]:
        with self._changed:
            return frozenset(self._alive)

    def wait(self, predicate: Callable[[frozenset[str]], bool], timeout: float) -> bool:
        """Block until ``predicate(alive)`` holds or ``timeout`` [s] passes; return it."""
        with self._changed:
            return self._changed.wait_for(lambda: predicate(frozenset(self._alive)), timeout)
