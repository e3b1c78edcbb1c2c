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
import socket
import threading
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any, TypeVar

import zenoh

from hoapstack.deploy.command_gate import Sender, sender_of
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
        return self.subscribe_from(key, kind, lambda msg, _sender: on_message(msg), on_reject)

    def subscribe_from(self, key: str, kind: type[M],
                       on_message: Callable[[M, Sender | None], Any],
                       on_reject: Callable[[PayloadRejected], Any] | None = None,
                       screen: Callable[[Sender | None], Any] | None = None
                       ) -> zenoh.Subscriber:
        """As :meth:`subscribe`, with the sample's :class:`~.command_gate.Sender` (None
        without source info); ``on_message`` may reject it in turn by raising
        :class:`PayloadRejected`, which goes to ``on_reject`` as a decoding failure does.
        ``screen(sender)``, if given, runs before the payload is decoded and may reject the
        same way: a flood from a sender already refused costs no decoding."""
        robot_id, limits = self.keys.robot_id, self.limits

        def handle(sample: zenoh.Sample) -> None:
            data = sample.payload.to_bytes()
            try:
                sender = sender_of(sample)
                if screen is not None:
                    screen(sender)
                on_message(receive(kind, data, robot_id=robot_id, limits=limits), sender)
            except PayloadRejected as e:
                if on_reject is not None:
                    e.size = len(data)  # for the receiver's log (the recording's event)
                    on_reject(e)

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
        """Ask the robot for its status; None if no valid answer within ``timeout`` [s].

        Takes the first valid answer of any session: :meth:`status_replies` says who answered.
        """
        for _, status in self.status_replies(timeout):
            if status is not None:
                return status
        return None

    def status_replies(self, timeout: float = 1.0) -> list[tuple[str | None, Status | None]]:
        """Every answer to a status ``get`` within ``timeout`` [s]: (the replying session's
        Zenoh id, or None if unknown; the Status, or None if it was rejected).

        Not consolidated: Zenoh's default keeps one reply per key, so a second session
        answering on the status key would hide the robot's in some runs and not in others.
        The replier id is set by the replying Zenoh session, not taken from the payload.
        """
        out: list[tuple[str | None, Status | None]] = []
        for reply in self.session.get(self.keys.status, timeout=timeout,
                                      consolidation=zenoh.ConsolidationMode.NONE):
            replier = reply.replier_id
            zid = None if replier is None else str(replier.zid)
            if reply.ok is None:
                out.append((zid, None))
                continue
            try:
                out.append((zid, receive(Status, reply.ok.payload.to_bytes(),
                                         robot_id=self.keys.robot_id)))
            except PayloadRejected:
                out.append((zid, None))
        return out

    def peer_at(self, endpoints: Iterable[str]) -> str | None:
        """The Zenoh id of the peer this session is linked to at one of ``endpoints``
        (``tcp/<host>:<port>`` as given to ``--connect``), or None.

        The link's far end is what the transport connected to, so this names the session
        that listens at the address the user gave (the robot), whatever its payloads say.
        """
        wanted = {_locator(e) for e in endpoints}
        for link in self.session.info.links():
            if _locator(str(link.dst)) in wanted:
                return str(link.zid)
        return None


def _locator(endpoint: str) -> str:
    """``proto/host:port`` with the host resolved to an address (endpoint options dropped),
    so that ``tcp/localhost:7447`` and a link's ``tcp/127.0.0.1:7447`` compare equal."""
    endpoint = endpoint.split("#", 1)[0].split("?", 1)[0]
    proto, _, address = endpoint.partition("/")
    host, sep, port = address.rpartition(":")
    if not sep:
        return endpoint
    try:
        host = socket.gethostbyname(host.strip("[]")) if not host.startswith("[") else host
    except OSError:
        pass  # unresolvable: compared as written
    return f"{proto}/{host}:{port}"


MAX_TOKENS = 256
"""Live tokens a :class:`Liveliness` keeps; more (a peer declaring tokens by the thousand)
are counted in ``overflow`` and not kept, so its memory is bounded."""


class Liveliness:
    """The set of live tokens matching a key expression, kept by a liveliness subscriber.

    At most :data:`MAX_TOKENS` are kept (the network feeds the set).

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
        self.overflow = 0
        """Tokens not kept because :data:`MAX_TOKENS` were live."""
        self._on_change = on_change
        self.subscriber = session.liveliness().declare_subscriber(key_expr, self._handle,
                                                                 history=True)

    def _handle(self, sample: zenoh.Sample) -> None:
        key, alive = str(sample.key_expr), sample.kind == zenoh.SampleKind.PUT
        with self._changed:
            if alive and (key in self._alive or len(self._alive) < MAX_TOKENS):
                self._alive.add(key)
            elif alive:
                self.overflow += 1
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
