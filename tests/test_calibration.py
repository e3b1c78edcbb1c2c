"""The calibration file: encoder units, and rejection of files that do not match the URDF."""

from __future__ import annotations

import math
import re
import tomllib

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hoapstack.calibration import load_calibration, parse_calibration
from hoapstack.exceptions import CalibrationError
from hoapstack.paths import default_calibration

TEXT = default_calibration().read_text()


def write(tmp_path, text: str):
    path = tmp_path / "calibration.toml"
    path.write_text(text)
    return path


def test_default_file_matches_the_urdf(model, calibration):
    """The shipped calibration covers each URDF joint once, at 209 counts per degree."""
    assert calibration.counts_per_degree == 209.0
    assert sorted(calibration.wire_order) == sorted(model.joint_names)
    assert set(calibration.sign) <= {-1.0, 1.0}


def test_one_degree_is_209_counts(calibration, model):
    """A joint at +1 degree reads sign * 209 counts (+ offset) in its wire slot."""
    q = np.zeros(21)
    j = model.joint_index("l_hip_roll")
    q[j] = math.radians(1.0)
    counts = calibration.to_counts(q)
    slot = calibration.wire_order.index("l_hip_roll")
    assert counts[slot] == calibration.sign[j] * 209 + calibration.offset_counts[j]
    assert np.count_nonzero(counts) == 1


@settings(max_examples=200, deadline=None)
@given(st.lists(st.floats(-2.6, 2.6), min_size=21, max_size=21),
       st.lists(st.sampled_from([-1, 1]), min_size=21, max_size=21),
       st.lists(st.integers(-50_000, 50_000), min_size=21, max_size=21))
def test_radians_counts_radians_round_trip(model, q, signs, offsets):
    """radians -> counts -> radians is exact to half a count, for any signs and offsets."""
    data = tomllib.loads(TEXT)
    for name, s, o in zip(model.joint_names, signs, offsets, strict=True):
        data["joints"][name] = {"sign": s, "offset_counts": o}
    cal = parse_calibration(data, model.joint_names)
    q = np.array(q)
    counts = cal.to_counts(q)
    assert counts.dtype == np.int32
    back = cal.from_counts(counts)
    assert np.max(np.abs(back - q)) <= 0.5 * cal.resolution_rad + 1e-12
    np.testing.assert_array_equal(cal.to_counts(back), counts)


def test_posture_lookup(calibration, model):
    """Named postures come back in model order; unknown names list the valid ones."""
    q = calibration.posture("crouched")
    assert q[model.joint_index("l_knee")] == pytest.approx(0.698)
    assert q[model.joint_index("waist")] == 0.0
    with pytest.raises(CalibrationError, match="valid: zero, crouched"):
        calibration.posture("sitting")


@pytest.mark.parametrize("edit, joint, message", [
    (lambda t: t.replace('"waist",\n]', "]"), "waist", "missing from wire_order"),
    (lambda t: t.replace('  "waist",\n', '  "waist", "l_knee",\n'), "l_knee",
     "appears twice in wire_order"),
    (lambda t: t.replace("l_knee = { sign = 1, offset_counts = 0 }\n", ""), "l_knee",
     "missing from [joints]"),
    (lambda t: t.replace("waist = { sign", "l_wrist = { sign = 1 }\nwaist = { sign"), "l_wrist",
     "not in the URDF"),
    (lambda t: t.replace("r_knee = { sign = 1, offset_counts = 0 }",
                         'r_knee = { sign = 1, offset_counts = "zero" }'), "r_knee",
     "offset_counts must be an integer"),
    (lambda t: t.replace("r_elbow = { sign = 1,", "r_elbow = { sign = 2,"), "r_elbow",
     "sign must be 1 or -1"),
    (lambda t: t.replace("l_knee = 0.698", 'l_knee = "bent"'), "l_knee", "finite number"),
])
def test_mismatch_is_rejected_naming_the_joint(tmp_path, model, edit, joint, message):
    """A calibration that does not match the URDF is rejected, naming the joint."""
    text = edit(TEXT)
    assert text != TEXT
    with pytest.raises(CalibrationError, match=re.escape(message)) as info:
        load_calibration(model.joint_names, write(tmp_path, text))
    assert info.value.joint == joint
    assert repr(joint) in str(info.value)


def test_malformed_file_names_its_line(tmp_path, model):
    """A syntax error is reported with its line number and the file."""
    text = TEXT.replace("counts_per_degree = 209.0", "counts_per_degree = = 209.0")
    path = write(tmp_path, text)
    line = text.splitlines().index("counts_per_degree = = 209.0") + 1
    with pytest.raises(CalibrationError, match=f"line {line}") as info:
        load_calibration(model.joint_names, path)
    assert info.value.line == line
    assert str(path) in str(info.value)


def test_wrong_version_and_missing_file(tmp_path, model):
    """An unknown format version and a missing file are clear errors."""
    with pytest.raises(CalibrationError, match="format_version must be 1"):
        load_calibration(model.joint_names, write(tmp_path, TEXT.replace("format_version = 1",
                                                                         "format_version = 7")))
    with pytest.raises(CalibrationError, match="cannot read"):
        load_calibration(model.joint_names, tmp_path / "missing.toml")
