"""Write robots/hoap2/hoap2.urdf from the HOAP-2 figures in one table.

Usage::

    python tools/make_urdf.py            # rewrites robots/hoap2/hoap2.urdf
    python tools/make_urdf.py --check    # exits 1 if the committed URDF is stale

The committed URDF is the single source of truth for every other part of
hoapstack; this script only exists so that mirrored legs and arms and the box
inertias cannot drift apart by hand editing. Figures (origins, axes, limits,
masses, centres of mass) follow the project's HOAP-2 spec; geometry (the boxes)
is the project's own choice.
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import dataclass
from pathlib import Path

URDF_PATH = Path(__file__).resolve().parents[1] / "robots" / "hoap2" / "hoap2.urdf"

# Model choices, not data-sheet figures (the public 9 N m / 5 rad/s look like
# placeholders): a conservative per-joint torque limit and no-load speed.
EFFORT_NM = 4.0
VELOCITY_RADS = 5.0

# Sole: 0.094 m x 0.062 m, centred 0.011 m ahead of the ankle axis,
# 0.0405 m below it. The collision box is 5 mm thick, its bottom face the sole.
SOLE_LENGTH, SOLE_WIDTH, SOLE_THICK = 0.094, 0.062, 0.005
SOLE_X, SOLE_Z = 0.011, -0.0405
FIST_FROM_ELBOW = 0.146  # elbow -> wrist 0.100 m, wrist -> fist tip 0.046 m


@dataclass(frozen=True)
class Body:
    """A link: its mass [kg], CoM [m] and the uniform box [m] its inertia comes from."""

    name: str
    mass: float
    com: tuple[float, float, float]
    box: tuple[float, float, float]


@dataclass(frozen=True)
class Joint:
    name: str
    parent: str
    child: str
    origin: tuple[float, float, float]
    axis: tuple[int, int, int]
    lower: float
    upper: float


def box_inertia(mass: float, box: tuple[float, float, float]) -> tuple[float, float, float]:
    """Principal inertia of a uniform box: I_xx = m (b^2 + c^2) / 12, and cyclic."""
    a, b, c = box
    return (mass * (b * b + c * c) / 12, mass * (a * a + c * c) / 12, mass * (a * a + b * b) / 12)


def mirror(v: tuple[float, float, float]) -> tuple[float, float, float]:
    return (v[0], -v[1], v[2])


def leg(side: str) -> tuple[list[Body], list[Joint]]:
    s = 1.0 if side == "l" else -1.0
    bodies = [
        Body(f"{side}_hip_yaw_link", 0.04, (0, 0, 0), (0.02, 0.02, 0.02)),
        Body(f"{side}_hip_pitch_link", 0.44, (0, 0, 0), (0.05, 0.05, 0.05)),
        Body(f"{side}_thigh", 0.17, (0, 0, -0.050), (0.04, 0.04, 0.10)),
        Body(f"{side}_shank", 0.29, (0, 0, -0.043), (0.045, 0.045, 0.10)),
        Body(f"{side}_ankle_link", 0.17, (0, 0, 0), (0.04, 0.04, 0.04)),
        Body(f"{side}_foot", 0.16, (SOLE_X, 0, -0.030), (SOLE_LENGTH, SOLE_WIDTH, 0.02)),
    ]
    yaw = (-0.541, 1.588) if side == "l" else (-1.588, 0.541)
    roll = (-0.367, 0.541) if side == "l" else (-0.541, 0.367)
    n = [b.name for b in bodies]
    joints = [
        Joint(f"{side}_hip_yaw", "pelvis", n[0], (-0.034, s * 0.039, -0.055), (0, 0, 1), *yaw),
        Joint(f"{side}_hip_pitch", n[0], n[1], (0, 0, 0), (0, 1, 0), -1.431, 1.239),
        Joint(f"{side}_hip_roll", n[1], n[2], (0, 0, 0), (1, 0, 0), *roll),
        Joint(f"{side}_knee", n[2], n[3], (0, 0, -0.100), (0, 1, 0), -0.0175, 2.269),
        Joint(f"{side}_ankle_pitch", n[3], n[4], (0, 0, -0.100), (0, 1, 0), -1.065, 1.065),
        Joint(f"{side}_ankle_roll", n[4], n[5], (0, 0, 0), (1, 0, 0), -0.436, 0.436),
    ]
    return bodies, joints


def arm(side: str) -> tuple[list[Body], list[Joint]]:
    s = 1.0 if side == "l" else -1.0
    bodies = [
        Body(f"{side}_shoulder_pitch_link", 0.20, (0, 0, 0), (0.04, 0.04, 0.04)),
        Body(f"{side}_shoulder_roll_link", 0.20, (0.010, 0, 0), (0.04, 0.04, 0.04)),
        Body(f"{side}_upper_arm", 0.22, (0.068, 0, 0), (0.08, 0.04, 0.04)),
        Body(f"{side}_forearm", 0.21, (0.058, 0, 0), (0.116, 0.04, 0.04)),
    ]
    roll = (-0.0175, 1.676) if side == "l" else (-1.676, 0.0175)
    n = [b.name for b in bodies]
    joints = [
        Joint(f"{side}_shoulder_pitch", "torso", n[0], (-0.034, s * 0.0995, 0.090), (0, 1, 0),
              -1.588, 2.635),
        Joint(f"{side}_shoulder_roll", n[0], n[1], (0, 0, 0), (0, 0, 1), *roll),
        Joint(f"{side}_shoulder_yaw", n[1], n[2], (0, 0, 0), (1, 0, 0), -1.588, 1.588),
        Joint(f"{side}_elbow", n[2], n[3], (0.101, 0, 0), (0, 1, 0), -2.007, 0.0175),
    ]
    return bodies, joints


def frames() -> list[tuple[str, str, tuple[float, float, float], str]]:
    """Massless frames: (name, parent link, origin, comment)."""
    out = []
    hx, tx, hy = -0.036, 0.058, SOLE_WIDTH / 2  # heel and toe in the foot frame
    for side in ("l", "r"):
        foot = f"{side}_foot"
        out.append((f"{side}_sole", foot, (SOLE_X, 0.0, SOLE_Z), "sole centre, on the sole plane"))
        for tag, x, y in (("fl", tx, hy), ("fr", tx, -hy), ("rl", hx, hy), ("rr", hx, -hy)):
            out.append((f"{side}_fsr_{tag}", foot, (x, y, SOLE_Z),
                        "sole force sensor at a sole corner (model choice)"))
        out.append((f"{side}_fist", f"{side}_forearm", (FIST_FROM_ELBOW, 0.0, 0.0), "fist tip"))
    out.append(("imu", "torso", (-0.030, 0.0, 0.050), "torso IMU (model choice)"))
    return out


def robot() -> tuple[list[Body], list[Joint]]:
    bodies = [
        Body("torso", 2.46, (-0.030, 0, 0.070), (0.09, 0.15, 0.18)),
        Body("pelvis", 0.50, (-0.030, 0, -0.030), (0.08, 0.12, 0.05)),
    ]
    joints = [Joint("waist", "torso", "pelvis", (0, 0, 0), (0, -1, 0), -0.0175, 1.5708)]
    for part in (leg("l"), leg("r"), arm("l"), arm("r")):
        bodies += part[0]
        joints += part[1]
    return bodies, joints


def fmt(v) -> str:
    return " ".join(f"{x:.9g}" for x in v)


def link_xml(b: Body, foot_collision: bool) -> str:
    ixx, iyy, izz = box_inertia(b.mass, b.box)
    lines = [
        f'  <link name="{b.name}">',
        "    <inertial>",
        f'      <origin xyz="{fmt(b.com)}" rpy="0 0 0"/>',
        f'      <mass value="{b.mass:.9g}"/>',
        f'      <inertia ixx="{ixx:.9g}" ixy="0" ixz="0" iyy="{iyy:.9g}" iyz="0" izz="{izz:.9g}"/>',
        "    </inertial>",
        "    <visual>",
        f'      <origin xyz="{fmt(b.com)}" rpy="0 0 0"/>',
        f'      <geometry><box size="{fmt(b.box)}"/></geometry>',
        "    </visual>",
    ]
    if foot_collision:
        z = SOLE_Z + SOLE_THICK / 2
        lines += [
            "    <!-- the only collision geometry: the sole, exact size, bottom face on the"
            " sole plane -->",
            "    <collision>",
            f'      <origin xyz="{fmt((SOLE_X, 0, z))}" rpy="0 0 0"/>',
            f'      <geometry><box size="{fmt((SOLE_LENGTH, SOLE_WIDTH, SOLE_THICK))}"/>'
            "</geometry>",
            "    </collision>",
        ]
    lines.append("  </link>")
    return "\n".join(lines)


def joint_xml(j: Joint) -> str:
    return "\n".join([
        f'  <joint name="{j.name}" type="revolute">',
        f'    <parent link="{j.parent}"/>',
        f'    <child link="{j.child}"/>',
        f'    <origin xyz="{fmt(j.origin)}" rpy="0 0 0"/>',
        f'    <axis xyz="{fmt(j.axis)}"/>',
        f'    <limit lower="{j.lower:.9g}" upper="{j.upper:.9g}" effort="{EFFORT_NM:g}" '
        f'velocity="{VELOCITY_RADS:g}"/>',
        "  </joint>",
    ])


def frame_xml(name: str, parent: str, origin, comment: str) -> str:
    # A frame link carries no <inertial>: pinocchio folds it into a frame and
    # hoapstack's DART loader welds it away, so mass properties stay identical.
    return "\n".join([
        f"  <!-- {comment} -->",
        f'  <link name="{name}"/>',
        f'  <joint name="{name}_joint" type="fixed">',
        f'    <parent link="{parent}"/>',
        f'    <child link="{name}"/>',
        f'    <origin xyz="{fmt(origin)}" rpy="0 0 0"/>',
        "  </joint>",
    ])


HEADER = """<?xml version="1.0"?>
<!--
  Fujitsu HOAP-2, 21 driven joints: hoapstack's own model (generated by
  tools/make_urdf.py; edit the table there, then regenerate).

  Frames: x forward, y left, z up. At q = 0 the legs are straight and the arms
  point forward, horizontal. Root link: torso (the paper's base frame on the
  waist); the pelvis hangs from it through the waist pitch joint.
  Hip order: yaw -> pitch -> roll (the three hip axes meet in one point). The
  wire order of joints on the real robot is in calibration.toml, not here.

  Mass properties: segment masses and CoMs from the project's HOAP-2 spec
  (total 7.16 kg; the head, neck and battery are folded into the torso, the
  hands into the forearms). Inertias are those of uniform boxes of the visual
  size centred at each CoM (the public figures are not trustworthy).
  Collision: the two soles only (boxes of the exact sole size).
  Limits: effort {effort} N m and velocity {velocity} rad/s on every joint are
  model choices; no gear ratio, rotor inertia or friction is public.
-->
<robot name="hoap2">"""


def render() -> str:
    bodies, joints = robot()
    parts = [HEADER.format(effort=EFFORT_NM, velocity=VELOCITY_RADS)]
    parts += [link_xml(b, b.name.endswith("_foot")) for b in bodies]
    parts += [joint_xml(j) for j in joints]
    parts += [frame_xml(*f) for f in frames()]
    parts.append("</robot>\n")
    return "\n".join(parts)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="fail if the URDF is stale")
    args = parser.parse_args()
    text = render()
    if args.check:
        stale = not URDF_PATH.exists() or URDF_PATH.read_text() != text
        print("stale" if stale else "up to date")
        return 1 if stale else 0
    URDF_PATH.write_text(text)
    print(f"wrote {URDF_PATH}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
