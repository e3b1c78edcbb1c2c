"""The HOAP-2 calibration file: wire order, encoder units, signs, offsets, gains, postures.

The wire speaks integer encoder counts; the rest of hoapstack speaks radians in
the model's joint order. For joint i (wire slot k):

.. math::

    c_k = s_i \\,\\mathrm{round}(\\tfrac{180}{\\pi} q_i \\, n) + o_i

with n = 209 counts per degree, s_i = +-1 the count direction and o_i the zero
offset in counts. The inverse is q_i = (c_k - o_i) s_i pi / (180 n).
"""

from __future__ import annotations

import math
import re
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from hoapstack.exceptions import CalibrationError
from hoapstack.paths import default_calibration

FORMAT_VERSION = 1


@dataclass(frozen=True)
class Calibration:
    """A validated calibration, arrays in the model's joint order.

    Attributes:
        joint_names: the model's joint order (the URDF's).
        wire_order: joint names in the order they travel on the wire.
        wire_index: for each wire slot, the model index of its joint, shape (n,).
        counts_per_degree: encoder resolution [counts/deg].
        sign: +-1 per joint, shape (n,).
        offset_counts: zero offset per joint [counts], shape (n,).
        kp, kd: servo gains per joint [N m/rad], [N m s/rad], shape (n,).
        postures: name -> joint angles [rad], shape (n,).
        path: the file it came from.
    """

    joint_names: tuple[str, ...]
    wire_order: tuple[str, ...]
    wire_index: np.ndarray
    counts_per_degree: float
    sign: np.ndarray
    offset_counts: np.ndarray
    kp: np.ndarray
    kd: np.ndarray
    postures: dict[str, np.ndarray]
    path: str | None = None

    def to_counts(self, q: np.ndarray) -> np.ndarray:
        """Joint angles [rad] in model order -> int32 counts in wire order."""
        q = np.asarray(q, dtype=float)[self.wire_index]
        scaled = np.rint(np.degrees(q) * self.counts_per_degree)
        sign, offset = self.sign[self.wire_index], self.offset_counts[self.wire_index]
        return (sign * scaled + offset).astype(np.int32)

    def from_counts(self, counts: np.ndarray) -> np.ndarray:
        """Counts in wire order -> joint angles [rad] in model order."""
        counts = np.asarray(counts, dtype=float)
        sign, offset = self.sign[self.wire_index], self.offset_counts[self.wire_index]
        q = np.empty(len(self.joint_names))
        q[self.wire_index] = np.radians((counts - offset) * sign / self.counts_per_degree)
        return q

    @property
    def resolution_rad(self) -> float:
        """One encoder count [rad]."""
        return math.radians(1.0 / self.counts_per_degree)

    def posture(self, name: str) -> np.ndarray:
        """A named posture [rad] in model order (a copy)."""
        if name not in self.postures:
            raise CalibrationError(f"unknown posture {name!r}; valid: {', '.join(self.postures)}",
                                   path=self.path)
        return self.postures[name].copy()


def load_calibration(joint_names: tuple[str, ...] | list[str], path: str | Path | None = None,
                     ) -> Calibration:
    """Read and validate a calibration file against the model's joints.

    Args:
        joint_names: the URDF's driven joints, in the model's order.
        path: the TOML file; the robot's default when None.

    Raises:
        CalibrationError: unreadable or malformed TOML (with its line), a joint
            missing on either side, a duplicate, or a value of the wrong type.
    """
    path = Path(path) if path is not None else default_calibration()
    try:
        data = tomllib.loads(path.read_text())
    except OSError as err:
        raise CalibrationError(f"cannot read calibration: {err.strerror}", path=str(path)) from err
    except tomllib.TOMLDecodeError as err:
        found = re.search(r"at line (\d+)", str(err))  # Python 3.11 has no err.lineno
        line = int(found.group(1)) if found else None
        raise CalibrationError(f"malformed TOML: {err}", path=str(path), line=line) from err
    return parse_calibration(data, tuple(joint_names), str(path))


def parse_calibration(data: dict[str, Any], joint_names: tuple[str, ...],
                      path: str | None = None) -> Calibration:
    """Validate the parsed TOML of a calibration file (see :func:`load_calibration`)."""
    def fail(message: str, joint: str | None = None) -> CalibrationError:
        return CalibrationError(message, path=path, joint=joint)

    if data.get("format_version") != FORMAT_VERSION:
        raise fail(f"format_version must be {FORMAT_VERSION}, got {data.get('format_version')!r}")
    cpd = _number(data.get("counts_per_degree"), "counts_per_degree", fail)
    if cpd <= 0:
        raise fail(f"counts_per_degree must be positive, got {cpd}")
    index = {name: i for i, name in enumerate(joint_names)}
    wire = _wire_order(data.get("wire_order"), index, fail)
    joints = data.get("joints")
    if not isinstance(joints, dict):
        raise fail("missing [joints] table")
    _same_joints(set(joints), index, "[joints]", fail)
    servo = data.get("servo", {})
    n = len(joint_names)
    sign, offset, kp, kd = np.empty(n), np.empty(n), np.empty(n), np.empty(n)
    for name, entry in joints.items():
        i = index[name]
        if not isinstance(entry, dict):
            raise fail(f"joint {name!r}: expected a table, got {entry!r}", name)
        s = entry.get("sign")
        if s not in (1, -1) or isinstance(s, bool):
            raise fail(f"joint {name!r}: sign must be 1 or -1, got {s!r}", name)
        sign[i] = s
        offset[i] = _integer(entry.get("offset_counts", 0), f"joint {name!r}: offset_counts", fail,
                             name)
        kp[i] = _number(entry.get("kp", servo.get("kp")), f"joint {name!r}: kp", fail, name)
        kd[i] = _number(entry.get("kd", servo.get("kd")), f"joint {name!r}: kd", fail, name)
    postures = _postures(data.get("postures", {}), index, fail)
    for arr in (sign, offset, kp, kd, *postures.values()):
        arr.setflags(write=False)
    wire_index = np.array([index[name] for name in wire], dtype=np.intp)
    wire_index.setflags(write=False)
    return Calibration(joint_names, tuple(wire), wire_index, cpd, sign, offset, kp, kd,
                       postures, path)


def _number(value: Any, what: str, fail, joint: str | None = None) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise fail(f"{what} must be a finite number, got {value!r}", joint)
    return float(value)


def _integer(value: Any, what: str, fail, joint: str | None = None) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        raise fail(f"{what} must be an integer, got {value!r}", joint)
    return value


def _same_joints(names: set[str], index: dict[str, int], where: str, fail) -> None:
    for name in sorted(names - set(index)):
        raise fail(f"joint {name!r} in {where} is not in the URDF", name)
    for name in index:
        if name not in names:
            raise fail(f"joint {name!r} of the URDF is missing from {where}", name)


def _wire_order(wire: Any, index: dict[str, int], fail) -> list[str]:
    if not isinstance(wire, list) or not all(isinstance(w, str) for w in wire):
        raise fail("wire_order must be a list of joint names")
    seen: set[str] = set()
    for name in wire:
        if name in seen:
            raise fail(f"joint {name!r} appears twice in wire_order", name)
        seen.add(name)
    _same_joints(seen, index, "wire_order", fail)
    return wire


def _postures(table: Any, index: dict[str, int], fail) -> dict[str, np.ndarray]:
    if not isinstance(table, dict):
        raise fail("[postures] must be a table of tables")
    out = {}
    for pname, angles in table.items():
        if not isinstance(angles, dict):
            raise fail(f"posture {pname!r} must be a table of joint angles")
        q = np.zeros(len(index))
        for name, value in angles.items():
            if name not in index:
                raise fail(f"posture {pname!r}: joint {name!r} is not in the URDF", name)
            q[index[name]] = _number(value, f"posture {pname!r}: joint {name!r}", fail, name)
        out[pname] = q
    return out
