"""Certificates for mutual TLS between the nodes: one CA, one key and certificate per node.

Made with the ``cryptography`` package (never by shelling out to openssl): ECDSA P-256 keys
in PKCS#8 PEM, X.509 v3 certificates signed by the lab's own CA. Each node certificate
carries both extended key usages, server and client, because a Zenoh peer may be either
side of a link; its subject common name (CN) is the identity the robot's access control
matches (:func:`hoapstack.deploy.security.config.robot_acl`). Its subject alternative names are
``localhost``, ``127.0.0.1`` and the hostnames/addresses given, so a peer that connects to
``tls/<host>:<port>`` can check it reached the right machine.
"""

from __future__ import annotations

import datetime as dt
import ipaddress
import os
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path

from cryptography import x509
from cryptography.hazmat.primitives import hashes, serialization
from cryptography.hazmat.primitives.asymmetric import ec
from cryptography.x509.oid import ExtendedKeyUsageOID, NameOID

from hoapstack.deploy.errors import DeployError

CA_DAYS = 3650
"""Lifetime of the CA [days]: it outlives the node certificates it signs."""
NODE_DAYS = 397
"""Lifetime of a node certificate [days]: about a year, renewed by rerunning the command."""
LOCAL_NAMES = ("localhost", "127.0.0.1")
"""In every node certificate's SANs, so the nodes of one machine can always reach it."""


class CertificateError(DeployError):
    """Certificates that cannot be made or written (e.g. they exist and ``force`` is off)."""


@dataclass(frozen=True)
class Identity:
    """A key and its certificate, in memory.

    Attributes:
        name: the certificate's subject common name.
        key: the private key.
        cert: the certificate.
    """

    name: str
    key: ec.EllipticCurvePrivateKey = field(repr=False)
    cert: x509.Certificate

    def key_pem(self) -> bytes:
        """The private key as unencrypted PKCS#8 PEM (Zenoh reads no encrypted key)."""
        return self.key.private_bytes(serialization.Encoding.PEM,
                                      serialization.PrivateFormat.PKCS8,
                                      serialization.NoEncryption())

    def cert_pem(self) -> bytes:
        return self.cert.public_bytes(serialization.Encoding.PEM)


def _name(common_name: str, organisation: str) -> x509.Name:
    return x509.Name([x509.NameAttribute(NameOID.ORGANIZATION_NAME, organisation),
                      x509.NameAttribute(NameOID.COMMON_NAME, common_name)])


def _san(hosts: Iterable[str]) -> x509.SubjectAlternativeName:
    """DNS names and IP addresses, in order, without repeats."""
    entries: list[x509.GeneralName] = []
    for host in dict.fromkeys([*LOCAL_NAMES, *hosts]):
        try:
            entries.append(x509.IPAddress(ipaddress.ip_address(host)))
        except ValueError:
            entries.append(x509.DNSName(host))
    return x509.SubjectAlternativeName(entries)


def make_ca(common_name: str = "hoapstack lab CA", *, days: int = CA_DAYS,
            now: dt.datetime | None = None) -> Identity:
    """A self-signed CA that may sign node certificates only (path length 0).

    Args:
        common_name: the CA's subject CN.
        days: lifetime [days] from ``now``.
        now: the start of validity (default: now, UTC).
    """
    now = now or dt.datetime.now(dt.UTC)
    key = ec.generate_private_key(ec.SECP256R1())
    subject = _name(common_name, "hoapstack")
    cert = (x509.CertificateBuilder()
            .subject_name(subject).issuer_name(subject)
            .public_key(key.public_key())
            .serial_number(x509.random_serial_number())
            .not_valid_before(now - dt.timedelta(minutes=5))  # tolerate a little clock skew
            .not_valid_after(now + dt.timedelta(days=days))
            .add_extension(x509.BasicConstraints(ca=True, path_length=0), critical=True)
            .add_extension(x509.KeyUsage(digital_signature=True, key_cert_sign=True,
                                         crl_sign=True, content_commitment=False,
                                         key_encipherment=False, data_encipherment=False,
                                         key_agreement=False, encipher_only=False,
                                         decipher_only=False), critical=True)
            .add_extension(x509.SubjectKeyIdentifier.from_public_key(key.public_key()),
                           critical=False)
            .sign(key, hashes.SHA256()))
    return Identity(common_name, key, cert)


def make_node(ca: Identity, common_name: str, hosts: Iterable[str] = (), *,
              days: int = NODE_DAYS, now: dt.datetime | None = None) -> Identity:
    """A node key and certificate signed by ``ca``, usable as TLS server and client.

    Args:
        ca: the signing CA.
        common_name: the node's identity, matched by the access control.
        hosts: hostnames or IP addresses the node is reached at (beyond ``localhost``,
            ``127.0.0.1``).
        days: lifetime [days] from ``now``.
        now: the start of validity (default: now, UTC).
    """
    now = now or dt.datetime.now(dt.UTC)
    key = ec.generate_private_key(ec.SECP256R1())
    ca_ski = ca.cert.extensions.get_extension_for_class(x509.SubjectKeyIdentifier).value
    cert = (x509.CertificateBuilder()
            .subject_name(_name(common_name, "hoapstack"))
            .issuer_name(ca.cert.subject)
            .public_key(key.public_key())
            .serial_number(x509.random_serial_number())
            .not_valid_before(now - dt.timedelta(minutes=5))
            .not_valid_after(now + dt.timedelta(days=days))
            .add_extension(x509.BasicConstraints(ca=False, path_length=None), critical=True)
            .add_extension(x509.KeyUsage(digital_signature=True, key_cert_sign=False,
                                         crl_sign=False, content_commitment=False,
                                         key_encipherment=False, data_encipherment=False,
                                         key_agreement=False, encipher_only=False,
                                         decipher_only=False), critical=True)
            .add_extension(x509.ExtendedKeyUsage([ExtendedKeyUsageOID.SERVER_AUTH,
                                                  ExtendedKeyUsageOID.CLIENT_AUTH]),
                           critical=False)
            .add_extension(_san(hosts), critical=False)
            .add_extension(x509.AuthorityKeyIdentifier.from_issuer_subject_key_identifier(ca_ski),
                           critical=False)
            .sign(ca.key, hashes.SHA256()))
    return Identity(common_name, key, cert)


def write_private(path: Path, data: bytes, *, force: bool) -> None:
    """Write ``data`` readable by the owner only (0600), created so from the start."""
    flags = os.O_WRONLY | os.O_CREAT | os.O_TRUNC | (0 if force else os.O_EXCL)
    try:
        fd = os.open(path, flags, 0o600)
    except FileExistsError:
        raise CertificateError(f"{path} exists; pass --force to overwrite it") from None
    with os.fdopen(fd, "wb") as f:
        f.write(data)
    os.chmod(path, 0o600)  # an overwritten file keeps its old mode otherwise


def write_public(path: Path, data: bytes, *, force: bool) -> None:
    """Write a certificate or config (0644), refusing to overwrite unless ``force``."""
    if path.exists() and not force:
        raise CertificateError(f"{path} exists; pass --force to overwrite it")
    path.write_bytes(data)
    os.chmod(path, 0o644)


def load_ca(cert_path: Path, key_path: Path) -> Identity:
    """Read a CA written by :func:`write_private`/:func:`write_public` back, to sign more."""
    try:
        cert = x509.load_pem_x509_certificate(cert_path.read_bytes())
        key = serialization.load_pem_private_key(key_path.read_bytes(), password=None)
    except (OSError, ValueError) as e:
        raise CertificateError(f"cannot read the CA {cert_path}, {key_path}: {e}") from None
    if not isinstance(key, ec.EllipticCurvePrivateKey):
        raise CertificateError(f"{key_path} is not an EC private key")
    cn = cert.subject.get_attributes_for_oid(NameOID.COMMON_NAME)
    return Identity(str(cn[0].value) if cn else "", key, cert)
