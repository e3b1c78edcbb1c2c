"""Link transforms for Foxglove's 3D panel: ``tf2_msgs/msg/TFMessage`` from joint angles.

Foxglove draws the URDF (the ``/robot_description`` channel) and places each link by the
transforms it finds, keyed by the URDF link names. :class:`LinkTransforms` computes, with
the model's pinocchio kinematics, every link's pose relative to its URDF parent link, and
the torso in ``world`` (the simulator's true torso pose when there is one, else the torso
placed with both feet flat on z = 0). Run off the control thread, at 100 Hz.

The definitions are ROS 2's, with the dependent types appended after ``===`` separator
lines as ``ros2 bag`` writes them, so any ``ros2msg`` reader decodes them.
"""

from __future__ import annotations

import struct

import numpy as np
import pinocchio as pin

from hoapstack.model import Hoap2Model

TF_NAME = "tf2_msgs/msg/TFMessage"
_SEP = "=" * 80
TF_DEFINITION = "\n".join([
    "geometry_msgs/TransformStamped[] transforms",
    _SEP, "MSG: geometry_msgs/TransformStamped",
    "std_msgs/Header header", "string child_frame_id", "geometry_msgs/Transform transform",
    _SEP, "MSG: std_msgs/Header",
    "builtin_interfaces/Time stamp", "string frame_id",
    _SEP, "MSG: builtin_interfaces/Time",
    "int32 sec", "uint32 nanosec",
    _SEP, "MSG: geometry_msgs/Transform",
    "geometry_msgs/Vector3 translation", "geometry_msgs/Quaternion rotation",
    _SEP, "MSG: geometry_msgs/Vector3",
    "float64 x", "float64 y", "float64 z",
    _SEP, "MSG: geometry_msgs/Quaternion",
    "float64 x 0", "float64 y 0", "float64 z 0", "float64 w 1",
]) + "\n"
WORLD = "world"


def _string(buf: bytearray, s: bytes) -> None:
    buf.extend(b"\x00" * (-(len(buf) - 4) % 4))
    buf.extend(struct.pack("<I", len(s) + 1) + s + b"\x00")


def encode_tf(stamp_ns: int, transforms: list[tuple[bytes, bytes, np.ndarray]]) -> bytes:
    """CDR bytes of a TFMessage.

    Args:
        stamp_ns: header stamp of every transform [ns].
        transforms: (parent frame, child frame, xyz + quaternion xyzw (7,)) each.
    """
    buf = bytearray(b"\x00\x01\x00\x00")
    buf.extend(struct.pack("<I", len(transforms)))
    sec, nsec = divmod(int(stamp_ns), 1_000_000_000)
    for parent, child, pose in transforms:
        buf.extend(b"\x00" * (-(len(buf) - 4) % 4))
        buf.extend(struct.pack("<iI", sec, nsec))
        _string(buf, parent)
        _string(buf, child)
        buf.extend(b"\x00" * (-(len(buf) - 4) % 8))
        buf.extend(struct.pack("<7d", *pose))
    return bytes(buf)


class LinkTransforms:
    """Link poses from joint angles, each relative to its URDF parent link.

    Args:
        model: the robot model whose URDF is recorded.
    """

    def __init__(self, model: Hoap2Model):
        self.model = model
        pm = model.pin_model
        bodies = [i for i, f in enumerate(pm.frames) if f.type == pin.FrameType.BODY]
        self._links: list[tuple[int, int | None]] = []  # (frame id, parent body frame id)
        for fid in bodies:
            parent = pm.frames[fid].parentFrame
            while parent > 0 and pm.frames[parent].type != pin.FrameType.BODY:
                parent = pm.frames[parent].parentFrame
            self._links.append((fid, parent if parent > 0 else None))
        self._names = {fid: pm.frames[fid].name.encode() for fid in bodies}
        self._root = next(fid for fid, parent in self._links if parent is None)

    @property
    def root(self) -> str:
        """The URDF's root link (the torso), placed in ``world``."""
        return self._names[self._root].decode()

    def compute(self, q: np.ndarray, base_pose: np.ndarray | None
                ) -> list[tuple[bytes, bytes, np.ndarray]]:
        """(parent, child, pose) of every link; ``base_pose`` the torso xyz+quat or None."""
        m = self.model
        base = pin.XYZQUATToSE3(np.asarray(base_pose)) if base_pose is not None \
            else m.standing_base(q)
        pin.framesForwardKinematics(m.pin_model, m.data, m.full_configuration(q, base))
        oMf = m.data.oMf
        out = []
        for fid, parent in self._links:
            if parent is None:
                out.append((WORLD.encode(), self._names[fid], pin.SE3ToXYZQUAT(oMf[fid])))
            else:
                rel = oMf[parent].actInv(oMf[fid])
                out.append((self._names[parent], self._names[fid], pin.SE3ToXYZQUAT(rel)))
        return out
