"""The metadata records at the start of a recording: what made it and with what.

Two records:

- ``recording``: ``recording_version``, ``robot_id``, ``software_version``,
  ``git_revision`` (or ``unknown``), ``host``, ``command_line``, ``started_utc``,
  ``urdf_sha256``, ``calibration_sha256``, ``policy_sha256`` and ``policy_file``
  (``none`` without a policy: the hash of the file as this process read it), and
  ``schema.<type name>`` = the schema version of every type written;
- ``configuration``: the caller's full configuration, one key per top-level entry, each
  value as JSON (MCAP metadata values are strings).
"""

from __future__ import annotations

import datetime
import json
import socket
import subprocess
import sys
from pathlib import Path
from typing import Any

from hoapstack.paths import description_hash

GIT_TIMEOUT = 2.0  # [s] a hung git must not hold up a recording


def git_revision(where: Path) -> str:
    """The checkout's commit (``+dirty`` when modified), or ``unknown``."""
    try:
        out = subprocess.run(["git", "describe", "--always", "--dirty", "--abbrev=40"],
                             cwd=where, capture_output=True, text=True, timeout=GIT_TIMEOUT)
    except (OSError, subprocess.TimeoutExpired):
        return "unknown"
    return out.stdout.strip() if out.returncode == 0 and out.stdout.strip() else "unknown"


def collect(robot_id: str, urdf: Path, calibration: Path | None, policy: Path | None,
            configuration: dict[str, Any] | None, schemas: dict[str, int],
            command_line: list[str] | None = None) -> dict[str, dict[str, str]]:
    """The two metadata records (see the module docstring)."""
    from hoapstack import __version__
    from hoapstack.deploy.record.sink import RECORDING_VERSION

    recording = {
        "recording_version": RECORDING_VERSION,
        "robot_id": robot_id,
        "software_version": __version__,
        "git_revision": git_revision(Path(__file__).resolve().parent),
        "host": socket.gethostname(),
        "command_line": json.dumps(command_line if command_line is not None else sys.argv),
        "started_utc": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
        "urdf_sha256": description_hash(urdf),
        "calibration_sha256": description_hash(calibration) if calibration else "none",
        "policy_sha256": description_hash(policy) if policy else "none",
        "policy_file": str(policy) if policy else "none",
    }
    recording.update({f"schema.{name}": str(v) for name, v in sorted(schemas.items())})
    config = {str(k): json.dumps(v, default=str, sort_keys=True)
              for k, v in (configuration or {}).items()}
    return {"recording": recording, "configuration": config}
