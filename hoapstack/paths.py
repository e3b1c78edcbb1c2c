"""Where the robot description lives, and a hash that pins it.

The description (URDF + calibration) is looked up in this order:
``$HOAPSTACK_ROBOT_DIR``; the copy packed into an installed wheel
(``hoapstack/_robots/hoap2``); the source tree's ``robots/hoap2``.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

from hoapstack.exceptions import ModelError

_PACKAGE = Path(__file__).resolve().parent


def robot_dir() -> Path:
    """The folder that holds ``hoap2.urdf`` and ``calibration.toml``."""
    env = os.environ.get("HOAPSTACK_ROBOT_DIR")
    candidates = [Path(env)] if env else [_PACKAGE / "_robots" / "hoap2",
                                          _PACKAGE.parent / "robots" / "hoap2"]
    for folder in candidates:
        if (folder / "hoap2.urdf").is_file():
            return folder
    raise ModelError(f"no hoap2.urdf in {', '.join(str(c) for c in candidates)}")


def default_urdf() -> Path:
    return robot_dir() / "hoap2.urdf"


def default_calibration() -> Path:
    return robot_dir() / "calibration.toml"


def description_hash(*paths: Path) -> str:
    """SHA-256 over the bytes of the given files, in order (hex)."""
    digest = hashlib.sha256()
    for path in paths:
        digest.update(Path(path).read_bytes())
    return digest.hexdigest()
