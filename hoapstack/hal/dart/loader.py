"""Load the HOAP-2 URDF into DART with the same mass properties as pinocchio.

DART gives a link without ``<inertial>`` a mass of 1 kg, so the URDF's
massless frame links (sole centres, force sensors, IMU, fists) would add
13 kg. They are removed after parsing; their placements stay available from
the pinocchio model (:class:`hoapstack.model.Hoap2Model`), which is where the
DART backend takes the sensor offsets from.
"""

from __future__ import annotations

from pathlib import Path

import dartpy as dart

from hoapstack.exceptions import ModelError


def frame_links(skeleton) -> list[str]:
    """Names of welded leaf bodies that come from massless URDF frames."""
    names = []
    for i in range(skeleton.getNumBodyNodes()):
        body = skeleton.getBodyNode(i)
        if body.getParentJoint().getType() == "WeldJoint" and body.getNumChildBodyNodes() == 0:
            names.append(body.getName())
    return names


def load_skeleton(urdf: str | Path, frames_to_drop: tuple[str, ...] | None = None):
    """Parse the URDF (absolute path: DART reads a relative one as a URI) and drop frame links.

    Args:
        urdf: path to the URDF.
        frames_to_drop: names of the massless frame links; all welded leaves when None.

    Returns:
        The dartpy Skeleton (free-floating root), its DOFs named after the URDF joints.
    """
    path = Path(urdf).resolve()
    skeleton = dart.utils.DartLoader().parseSkeleton(str(path))
    if skeleton is None:
        raise ModelError(f"DART could not parse {path}")
    for name in frames_to_drop if frames_to_drop is not None else frame_links(skeleton):
        body = skeleton.getBodyNode(name)
        if body is None:
            raise ModelError(f"DART skeleton has no body {name!r} to drop")
        body.remove()
    return skeleton
