"""Security for a lab network: certificates for mutual TLS, Zenoh configs with access control.

``hoapstack certs`` (:mod:`hoapstack.commands.deployment.certs`) makes everything with one command;
docs/security.md says which file goes where.
"""

from hoapstack.deploy.security.certs import CertificateError, Identity, make_ca, make_node
from hoapstack.deploy.security.config import Lab, Role, secure_config, write_config

__all__ = ["CertificateError", "Identity", "Lab", "Role", "make_ca", "make_node",
           "secure_config", "write_config"]
