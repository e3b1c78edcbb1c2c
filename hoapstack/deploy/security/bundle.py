"""The folder ``hoapstack certs`` writes: the CA, and one folder per node to copy to its host.

::

    OUT/ca/ca.pem, ca.key            the lab CA; ca.key stays here (offline), it signs nodes
    OUT/<cn>/ca.pem                   the CA certificate, to check the other side
    OUT/<cn>/node.pem, node.key       the node's certificate and key (0600)
    OUT/<cn>/zenoh.json5              its Zenoh config, for --zenoh-config

``<cn>`` is the node's certificate common name, e.g. ``robot.hoap2``, ``policy.hoap2.ppo``.
An existing CA is reused, so rerunning with another ``--policy-node`` (and ``--force``)
re-issues the node certificates under the same CA.
"""

from __future__ import annotations

import json
import os
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path

from hoapstack.deploy.security.certs import (
    CertificateError,
    Identity,
    load_ca,
    make_ca,
    make_node,
    write_private,
    write_public,
)
from hoapstack.deploy.security.config import (
    CA_FILE,
    CERT_FILE,
    CONFIG_FILE,
    KEY_FILE,
    Lab,
    Role,
    secure_config,
)


@dataclass(frozen=True)
class Written:
    """What :func:`write_lab` made.

    Attributes:
        ca_dir: the CA's folder (keep ``ca.key`` off the nodes).
        ca_reused: the CA existed and signed the new certificates.
        nodes: CN -> (role, that node's folder).
    """

    ca_dir: Path
    ca_reused: bool
    nodes: Mapping[str, tuple[Role, Path]]


def _ca(ca_dir: Path, force: bool) -> tuple[Identity, bool]:
    cert, key = ca_dir / CA_FILE, ca_dir / "ca.key"
    if cert.exists() or key.exists():
        return load_ca(cert, key), True
    ca_dir.mkdir(mode=0o700, parents=True, exist_ok=True)
    ca = make_ca()
    write_private(key, ca.key_pem(), force=force)
    write_public(cert, ca.cert_pem(), force=force)
    return ca, False


def write_lab(out: str | Path, lab: Lab, *, robot_listen: Iterable[str] = (),
              robot_hosts: Iterable[str] = (), install_dir: str | Path | None = None,
              force: bool = False) -> Written:
    """Make (or reuse) the CA, then a key, certificate and Zenoh config per node of ``lab``.

    Args:
        out: the output folder, made if missing.
        lab: the identities.
        robot_listen: the robot's TLS endpoints (default ``tls/127.0.0.1:7447``); the
            others connect to them. Their hosts go into the robot certificate's SANs.
        robot_hosts: further names or addresses of the robot in its certificate.
        install_dir: where each node's folder will be on its host (its ``zenoh.json5``
            names the files there); default the folder written here.
        force: overwrite existing node files (the CA is never overwritten).

    Raises:
        CertificateError: a file exists and ``force`` is off, or the CA cannot be read.
    """
    out = Path(out).absolute()
    listen = list(robot_listen) or None
    hosts = [*robot_hosts, *(_host(e) for e in listen or ())]
    node_dirs = {cn: out / cn for _, cn in lab.members()}
    if not force:  # all or nothing: check before writing anything
        files = (CERT_FILE, KEY_FILE, CA_FILE, CONFIG_FILE)
        existing = [str(p / f) for p in node_dirs.values() for f in files if (p / f).exists()]
        if existing:
            raise CertificateError(f"{existing[0]} exists; pass --force to overwrite it")
    ca, reused = _ca(out / "ca", force)
    nodes: dict[str, tuple[Role, Path]] = {}
    for role, cn in lab.members():
        folder = node_dirs[cn]
        folder.mkdir(mode=0o700, exist_ok=True)
        os.chmod(folder, 0o700)
        node = make_node(ca, cn, hosts if role is Role.ROBOT else ())
        write_private(folder / KEY_FILE, node.key_pem(), force=force)
        write_public(folder / CERT_FILE, node.cert_pem(), force=force)
        write_public(folder / CA_FILE, ca.cert_pem(), force=force)
        where = folder if install_dir is None else Path(install_dir)
        config = secure_config(role, where, lab=lab,
                               listen=listen if role is Role.ROBOT else None,
                               connect=None if role is Role.ROBOT or listen is None else listen)
        write_public(folder / CONFIG_FILE, (json.dumps(config, indent=2) + "\n").encode(),
                     force=force)
        nodes[cn] = (role, folder)
    return Written(out / "ca", reused, nodes)


def _host(endpoint: str) -> str:
    """``tls/10.0.0.2:7447`` -> ``10.0.0.2`` (brackets of an IPv6 address dropped)."""
    address = endpoint.partition("/")[2]
    return address.rpartition(":")[0].strip("[]")
