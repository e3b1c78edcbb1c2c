"""Zenoh session and bus helpers: safe defaults, a refusal to expose the bus, typed pub/sub.

By default a node works with no configuration on one machine and is visible on loopback
only (:data:`SAFE_DEFAULTS`): peer mode, listening on ``tcp/127.0.0.1:<port>``, connecting
only to the endpoints given, multicast and gossip scouting off with no autoconnect (nothing
is announced to the LAN, and no node links to a peer it was not told of). ``--listen`` and
``--connect`` override the endpoints; ``--zenoh-config FILE`` (JSON5, Zenoh's own format) is
merged over these defaults, never over Zenoh's own: whatever the file leaves out is the
project's default, not Zenoh's (which listens on every interface and scouts by multicast
with autoconnect). ``--scouting`` asks for multicast and gossip scouting.

Secure by default: :func:`make_config` refuses (:class:`~.errors.InsecureBus`) a config that
reaches beyond loopback without TLS and access control (:func:`exposure`), unless
``insecure=True`` (``--insecure``), which logs a warning at every start. The configs that
``hoapstack certs`` writes pass (docs/security.md). Every :class:`Bus` logs its effective
config and keeps it, secrets redacted, in :attr:`Bus.description` for the recording.

Everything else is Zenoh's: liveliness tokens and subscribers for "is the peer there",
``RingChannel`` for latest-value subscribers, a queryable for the status.
"""

from __future__ import annotations

import argparse
import ipaddress
import json
import logging
import re
import threading
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any, TypeVar

import zenoh

from hoapstack.deploy.errors import BusConfigError, InsecureBus, InvalidEndpoint, PayloadRejected
from hoapstack.deploy.keys import Keys
from hoapstack.deploy.messages import Status
from hoapstack.deploy.schema import Message
from hoapstack.deploy.validate import Limits, receive

M = TypeVar("M", bound=Message)
log = logging.getLogger(__name__)

DEFAULT_LISTEN = "tcp/127.0.0.1:0"
"""Listen on loopback, on a port the OS picks."""
SAFE_DEFAULTS: dict[str, Any] = {
    "mode": "peer",
    "listen/endpoints": [DEFAULT_LISTEN],
    "connect/endpoints": [],
    # Off: multicast scouting would announce us to, and join, anything on the LAN; gossip
    # would link us to every peer that a linked peer knows (a fake node on the bus, too).
    "scouting/multicast/enabled": False,
    "scouting/multicast/autoconnect": [],
    "scouting/gossip/enabled": False,
    "scouting/gossip/autoconnect": [],
}
"""Zenoh config key -> the project's value, for every key a config file leaves unset."""
SCOUTING: dict[str, Any] = {
    "scouting/multicast/enabled": True,
    "scouting/multicast/autoconnect": {"router": [], "peer": ["router", "peer"]},
    "scouting/gossip/enabled": True,
    "scouting/gossip/autoconnect": {"router": [], "peer": ["router", "peer"]},
}
"""What ``--scouting`` sets (Zenoh's own peer behaviour), over the file."""
REDACTED = "<redacted>"
_SECRET_KEYS = ("password", "private_key_pem")

_IP_PROTOCOLS = ("tcp", "udp", "tls", "quic", "ws")
_TLS_PROTOCOLS = ("tls", "quic")
_LOCAL_PROTOCOLS = ("unixsock-stream", "unixpipe")
_LOOPBACK_INTERFACES = ("lo", "lo0", "127.0.0.1", "::1")
_HOST_PORT = re.compile(r"(\[[0-9A-Fa-f:.]+\]|[A-Za-z0-9.-]+):(\d{1,5})")


def check_endpoint(endpoint: str) -> str:
    """Return ``endpoint`` if it is ``<proto>/<host>:<port>`` (or ``unixsock-stream/<path>``).

    Zenoh itself accepts e.g. ``tcp/127.0.0.1:abc`` in a config and fails only later, so
    endpoints from the command line are checked here, with a message that says what is wrong.

    Raises:
        InvalidEndpoint: naming the endpoint and the problem.
    """
    proto, sep, address = endpoint.partition("/")
    if not sep or not address:
        raise InvalidEndpoint(endpoint, "no '<protocol>/' prefix")
    if proto == "unixsock-stream":
        return endpoint
    if proto not in _IP_PROTOCOLS:
        raise InvalidEndpoint(endpoint, f"protocol {proto!r} is not one of "
                                        f"{', '.join(_IP_PROTOCOLS)}, unixsock-stream")
    m = _HOST_PORT.fullmatch(address)
    if m is None:
        raise InvalidEndpoint(endpoint, "address is not <host>:<port>")
    if not 0 <= int(m.group(2)) <= 65535:
        raise InvalidEndpoint(endpoint, f"port {m.group(2)} is not in 0..65535")
    return endpoint


def _zenoh_value(config: zenoh.Config, key: str) -> Any:
    """The value at ``key`` (``a/b/c``) of ``config``, None where unset or unknown."""
    try:
        return json.loads(config.get_json(key))
    except zenoh.ZError:
        return None


def _merge_safe_defaults(config: zenoh.Config) -> None:
    """Set each of :data:`SAFE_DEFAULTS` that ``config`` leaves at Zenoh's own default.

    A fresh ``zenoh.Config()`` holds null for what is unset (``listen/endpoints``: Zenoh's
    per-mode defaults), so "unset" is "equal to a fresh config's value". A file that writes
    out Zenoh's own default listen endpoints (every interface) gets loopback instead.
    """
    zenoh_defaults = zenoh.Config()
    for key, value in SAFE_DEFAULTS.items():
        if config.get_json(key) == zenoh_defaults.get_json(key):
            config.insert_json5(key, json.dumps(value))


def effective_config(*, listen: Iterable[str] | None = None, connect: Iterable[str] = (),
                     config_file: str | Path | None = None, lease: float | None = None,
                     scouting: bool = False) -> zenoh.Config:
    """The Zenoh config of a hoapstack node, unchecked (:func:`make_config` checks it).

    ``config_file`` over :data:`SAFE_DEFAULTS`, then the arguments over both.

    Args:
        listen: endpoints to listen on (None: the file's, else ``tcp/127.0.0.1:0``).
        connect: endpoints of peers to connect to (none: the file's, if any).
        config_file: a Zenoh JSON5 config merged over the project's defaults.
        lease: transport lease [s]; how long a silent (not closed) link is kept.
        scouting: turn multicast and gossip scouting on (:data:`SCOUTING`).

    Raises:
        InvalidEndpoint: for a malformed endpoint.
        BusConfigError: if the file cannot be read or Zenoh refuses a setting.
    """
    listen = None if listen is None else [check_endpoint(e) for e in listen]
    connect = [check_endpoint(e) for e in connect]
    try:
        config = zenoh.Config() if config_file is None else zenoh.Config.from_file(
            str(config_file))
        _merge_safe_defaults(config)
        for key, value in (SCOUTING if scouting else {}).items():
            config.insert_json5(key, json.dumps(value))
        if listen is not None:
            config.insert_json5("listen/endpoints", json.dumps(listen))
        if connect:
            config.insert_json5("connect/endpoints", json.dumps(connect))
        if lease is not None:
            config.insert_json5("transport/link/tx/lease", str(round(lease * 1000)))
    except zenoh.ZError as e:
        raise BusConfigError(f"zenoh config: {e}") from None
    return config


def make_config(*, listen: Iterable[str] | None = None, connect: Iterable[str] = (),
                config_file: str | Path | None = None, lease: float | None = None,
                scouting: bool = False, insecure: bool = False) -> zenoh.Config:
    """The checked Zenoh config of a hoapstack node (:func:`effective_config`'s arguments).

    Args:
        insecure: allow a config that reaches beyond loopback without TLS and access
            control; a warning is logged each time.

    Raises:
        InsecureBus: the config is exposed (:func:`exposure`) and ``insecure`` is off.
        InvalidEndpoint, BusConfigError: as :func:`effective_config`.
    """
    config = effective_config(listen=listen, connect=connect, config_file=config_file,
                              lease=lease, scouting=scouting)
    exposed = check_exposure(config, insecure)
    if insecure:
        log.warning("INSECURE (--insecure): %s: anyone who reaches the bus can read the "
                    "robot's state and command it; use the configs of `hoapstack certs` "
                    "(docs/security.md)", "; ".join(exposed) or "nothing beyond loopback")
    return config


def check_exposure(config: zenoh.Config, insecure: bool = False) -> list[str]:
    """:func:`exposure` of ``config``; raises :class:`InsecureBus` for any unless ``insecure``."""
    exposed = exposure(config)
    if exposed and not insecure:
        raise InsecureBus(exposed)
    return exposed


def is_loopback(endpoint: str) -> bool:
    """Whether ``endpoint`` can be reached from this host only.

    Unix sockets and pipes are; an IP endpoint is when its host is ``localhost`` or a
    loopback address (127.0.0.0/8, ::1). Any other name, ``0.0.0.0`` and ``[::]`` (every
    interface), and protocols that are neither, are not.
    """
    proto, _, address = endpoint.partition("/")
    if proto in _LOCAL_PROTOCOLS:
        return True
    if proto not in _IP_PROTOCOLS:
        return False
    host = re.split(r"[?#]", address, maxsplit=1)[0].rpartition(":")[0].strip("[]")
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def _endpoints(value: Any) -> list[str]:
    """Endpoints of a ``listen``/``connect`` value: a list, or a per-mode dict of lists."""
    if isinstance(value, dict):
        return [e for v in value.values() for e in (v or [])]
    return list(value or [])


def _missing_security(config: zenoh.Config) -> list[str]:
    """What ``config`` lacks of mutual TLS with a CA and a default-deny access control."""
    tls = "transport/link/tls/"
    missing = []
    ca = _zenoh_value(config, tls + "root_ca_certificate") or _zenoh_value(
        config, tls + "root_ca_certificate_base64")
    if _zenoh_value(config, tls + "enable_mtls") is not True or not ca:
        missing.append("no mutual TLS")
    if (_zenoh_value(config, "access_control/enabled") is not True
            or _zenoh_value(config, "access_control/default_permission") != "deny"):
        missing.append("no access control")
    return missing


def exposure(config: zenoh.Config) -> list[str]:
    """How ``config`` reaches beyond loopback without TLS and access control, one line each.

    An endpoint (listen or connect) that is not :func:`is_loopback` must be ``tls/`` (or
    ``quic/``) with mutual TLS (a root CA, ``enable_mtls``) and access control enabled with
    ``default_permission: deny``, as in the configs ``hoapstack certs`` writes. Multicast
    scouting on an interface other than loopback must have both, and links limited to
    ``tls``/``quic`` (``transport/link/protocols``). Empty: nothing is exposed.
    """
    missing = _missing_security(config)
    out = []
    for side in ("listen", "connect"):
        for endpoint in _endpoints(_zenoh_value(config, f"{side}/endpoints")):
            if is_loopback(endpoint):
                continue
            proto = endpoint.partition("/")[0]
            why = missing if proto in _TLS_PROTOCOLS else [f"plain {proto}"]
            if why:
                out.append(f"{side} {endpoint} ({', '.join(why)})")
    interface = _zenoh_value(config, "scouting/multicast/interface") or "auto"
    if (_zenoh_value(config, "scouting/multicast/enabled") is not False
            and interface not in _LOOPBACK_INTERFACES):
        protocols = _zenoh_value(config, "transport/link/protocols") or []
        why = missing + ([] if protocols and set(protocols) <= set(_TLS_PROTOCOLS)
                         else ["links not limited to tls"])
        if why:
            out.append(f"multicast scouting on {interface} ({', '.join(why)})")
    return out


def redacted(value: Any) -> Any:
    """``value`` (a config as JSON data) with passwords and inline private keys replaced."""
    if isinstance(value, dict):
        return {k: REDACTED if v is not None and (k in _SECRET_KEYS or k.endswith("_base64"))
                else redacted(v) for k, v in value.items()}
    if isinstance(value, list):
        return [redacted(v) for v in value]
    return value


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
