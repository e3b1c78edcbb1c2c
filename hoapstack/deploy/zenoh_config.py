"""The Zenoh config of a hoapstack node: the project's safe defaults, and exposure checks.

:func:`effective_config` builds it: a ``--zenoh-config`` file merged over
:data:`SAFE_DEFAULTS` (never over Zenoh's own defaults), then ``--listen``, ``--connect``,
``--scouting`` and the lease on top. :func:`make_config` also checks it: a config that
reaches beyond loopback without TLS and access control (:func:`exposure`) is refused with
:class:`~.errors.InsecureBus` unless ``insecure``, which logs a warning each time.
:mod:`hoapstack.deploy.bus` opens sessions with it (and re-exports :func:`make_config`).
"""

from __future__ import annotations

import ipaddress
import json
import logging
import re
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import zenoh

from hoapstack.deploy.errors import BusConfigError, InsecureBus, InvalidEndpoint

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
